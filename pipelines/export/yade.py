"""Yade export: one Python script with the materials, the clump templates and two benches.

The contact law is Yade's Hertz-Mindlin (``Ip2_FrictMat_FrictMat_MindlinPhys`` +
``Law2_ScGeom_MindlinPhys_Mindlin``), the normal and tangential restitution given per material
pair with ``MatchMaker``, the plate a Hertzian wall (R* = r). Yade 2023 has no CDT rolling
friction on that law (``includeMoment`` is an elastic-plastic spring with one stiffness for all
contacts; ``ViscElMat.mR`` is CDT on a linear contact): the script runs without rolling
resistance. Yade's law also forbids a tensile normal force and maps ``en`` to its damping by
Thornton et al. (2013); docs/export.md gives what both change (``bench/export_check.py --yade``).

Clumps: ``O.bodies.appendClumped`` puts the clump at the centroid of its spheres, with its axes
on the spheres' principal axes; the script sets the real solid's mass and principal inertia
(kgsim.shapes) in that frame, and gives each member sphere the body's mass, because Yade damps a
contact with the member's mass where kgsim and LIGGGHTS use the body's. For the medium
filling the spheres' centroid is the solid's centre of mass; the offset of the others is
written into the script.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from . import facts
from .calset import CalibratedSet
from .header import commented, fmt, header_lines


def _template_py(b: facts.Body) -> str:
    sph = ",\n    ".join(f"({fmt(x)}, {fmt(y)}, {fmt(z)}, {fmt(r)})"
                         for (x, y, z), r in zip(b.centers, b.radii))
    # the union's centroid is approximated by the sphere-volume-weighted mean (overlaps ignored)
    w = b.radii ** 3
    c = (b.centers * w[:, None]).sum(0) / w.sum()
    Ixx, Iyy, Izz = b.inertia
    return (f"# {b.name}: {len(b.radii)} spheres (x, y, z, r) [m], principal frame of the real solid\n"
            f"# mass {b.mass:.6e} kg, principal inertia {Ixx:.6e} {Iyy:.6e} {Izz:.6e} kg m^2;\n"
            f"# volume-weighted sphere centroid offset from the solid's centre of mass: "
            f"{1000 * float(np.linalg.norm(c)):.3f} mm\n"
            f"TEMPLATES[{b.name!r}] = dict(mass={fmt(b.mass)}, inertia=({fmt(Ixx)}, {fmt(Iyy)}, "
            f"{fmt(Izz)}), spheres=[\n    {sph}])\n")


def script(cs: CalibratedSet) -> str:
    stalk, steel = facts.materials()
    v = cs.values()
    bodies = facts.bodies()
    tpl = "\n".join(_template_py(b) for b in bodies.values())
    dt = facts.bench_dt("bounce")
    dt_pile = facts.bench_dt("pile")
    from kgsim.experiments.pile import PileConfig
    pc = PileConfig()
    return f'''# Yade (2023.02a, Debian package "yade") script of the calibrated King Grass stalk model.
#
#   yade -n -x kgcal_yade.py bounce [TILT_DEG [OUT [DT]]]  one medium stalk dropped from 350 mm on
#                                   steel; OUT: its trajectory (t x y z qw qx qy qz) at 5 kHz
#   yade -n -x kgcal_yade.py stacking [N [SECONDS]]   N stalks poured through the funnel onto steel
#
# Materials and contact: Hertz-Mindlin (Ip2_FrictMat_FrictMat_MindlinPhys,
# Law2_ScGeom_MindlinPhys_Mindlin); restitution en = es and friction angle atan(mu) per material
# pair (MatchMaker).  Rolling friction: Yade's Hertz-Mindlin law has none (kgsim:
# {cs.rolling_model}).  Measured for kg demo's set against kgsim (kgcal docs/export.md): the tilted bounces follow
# kgsim without rolling friction to 1-3 %, not the calibrated {cs.rolling_model}; the flat bounce
# rebounds 14 % higher, because Yade forbids a tensile normal force (one contact rebounds with en
# in both codes, a stalk landing on several spheres at once does not).
import math, random, sys
from yade import utils

CAL = dict(
    stalk_steel_cr={fmt(v["stalk_steel_cr"])}, stalk_stalk_cr={fmt(v["stalk_stalk_cr"])},
    stalk_steel_csf={fmt(v["stalk_steel_csf"])}, stalk_stalk_csf={fmt(v["stalk_stalk_csf"])},
    # not used by Yade's Hertz-Mindlin law (no rolling resistance), kept for reference:
    stalk_steel_crf={fmt(v["stalk_steel_crf"])}, stalk_stalk_crf={fmt(v["stalk_stalk_crf"])},
)
# Young's modulus E = 2 G (1 + nu) [Pa], Poisson's ratio [-], density [kg/m^3] (kgsim.materials)
stalk = O.materials.append(FrictMat(young={fmt(stalk.youngs_modulus)}, poisson={fmt(stalk.poisson)},
                                    density={fmt(stalk.density)},
                                    frictionAngle=math.atan(CAL["stalk_stalk_csf"]), label="stalk"))
steel = O.materials.append(FrictMat(young={fmt(steel.youngs_modulus)}, poisson={fmt(steel.poisson)},
                                    density={fmt(steel.density)},
                                    frictionAngle=math.atan(CAL["stalk_steel_csf"]), label="steel"))

# the mass that damps a contact of a clump's sphere: "body" (kgsim, LIGGGHTS) or "sphere"
# (Yade's own: the member sphere's 4/3 pi r^3 rho)
DAMPING_MASS = "body"

TEMPLATES = {{}}
{tpl}

_WARNED = set()


def add_stalk(name, pos, quat=None):
    """One clump of template `name` with its centre at `pos`, the template's frame turned by
    `quat`; returns (clump id, q_c), where state.ori * q_c is the template frame's orientation.

    Yade puts a clump's axes on the principal axes of its spheres' own inertia (sorted, and
    arbitrary within a degenerate plane; Clump::updateProperties), so the real solid's
    principal inertia is expressed in that frame before it is set."""
    t = TEMPLATES[name]
    q = quat or Quaternion((1, 0, 0), 0)
    sph = [utils.sphere(Vector3(*pos) + q * Vector3(x, y, z), r, material=stalk)
           for x, y, z, r in t["spheres"]]
    cid, members = O.bodies.appendClumped(sph)
    s = O.bodies[cid].state
    qc = s.ori.conjugate() * q                      # template frame -> clump frame
    R = qc.toRotationMatrix()
    Ix, Iy, Iz = t["inertia"]
    I = R * Matrix3(Ix, 0, 0, 0, Iy, 0, 0, 0, Iz) * R.transpose()
    off = max(abs(I[i, j]) for i in range(3) for j in range(3) if i != j)
    if off > 1e-6 * (Ix + Iy + Iz) and name not in _WARNED:
        _WARNED.add(name)
        print("warning: %s: the spheres' principal axes are not the solid's (off-diagonal "
              "%.3g of %.3g kg m^2); the diagonal is used" % (name, off, Ix + Iy + Iz))
    s.mass = t["mass"]
    s.inertia = Vector3(I[0, 0], I[1, 1], I[2, 2])
    if DAMPING_MASS == "body":
        # Law2_ScGeom_MindlinPhys_Mindlin damps with the mass of the member sphere in contact
        # (its own 4/3 pi r^3 rho); kgsim and LIGGGHTS use the whole body's. A member's mass
        # enters nothing else (NewtonIntegrator moves members with their clump).
        for i in members:
            O.bodies[i].state.mass = t["mass"]
    return cid, qc


def engines(dt):
    mm = lambda ss, sw: MatchMaker(matches=((stalk, stalk, ss), (stalk, steel, sw), (steel, steel, sw)))
    O.engines = [
        ForceResetter(),
        InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb(), Bo1_Facet_Aabb()]),
        InteractionLoop(
            # hertzian=True: the wall's radius is 1e8 that of the sphere, so R* = r (a plane)
            [Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom(hertzian=True), Ig2_Facet_Sphere_ScGeom()],
            [Ip2_FrictMat_FrictMat_MindlinPhys(
                en=mm(CAL["stalk_stalk_cr"], CAL["stalk_steel_cr"]),
                es=mm(CAL["stalk_stalk_cr"], CAL["stalk_steel_cr"]),
                frictAngle=mm(math.atan(CAL["stalk_stalk_csf"]), math.atan(CAL["stalk_steel_csf"])))],
            [Law2_ScGeom_MindlinPhys_Mindlin()]),
        NewtonIntegrator(damping=0.0, gravity=(0, 0, -9.81)),
    ]
    O.dt = dt


_REC = []


def _record(cid, qc):
    s = O.bodies[cid].state
    o = s.ori * qc                                  # minieigen: o[0..3] = x, y, z, w
    _REC.append((O.time, s.pos[0], s.pos[1], s.pos[2], o[3], o[0], o[1], o[2]))


def bounce(tilt_deg=0.0, out=None, H0=0.35, dt={fmt(dt)}):
    """kgsim BounceConfig(H0_mm=350, orientation=(tilt, 0)): lowest point H0 above the plate.
    `out`: write t, centre of mass x y z [m] and the template frame's quaternion (w x y z) at
    5 kHz (kgsim's sampling), the LIGGGHTS deck's columns, for the lab's analysis
    (kgsim.experiments.bounce.lab_analysis, bench/export_check.py --yade)."""
    O.bodies.append(utils.wall(0.0, axis=2, sense=1, material=steel))
    q = Quaternion((0, 1, 0), -math.radians(tilt_deg))
    lowest = min((q * Vector3(x, y, z))[2] - r for x, y, z, r in TEMPLATES["medium"]["spheres"])
    cid, qc = add_stalk("medium", (0.0, 0.0, H0 - lowest), q)
    engines(dt)          # default: kgsim's bounce step, 0.02 of the Rayleigh time
    del _REC[:]
    _record(cid, qc)
    O.engines = O.engines + [PyRunner(iterPeriod=max(1, round(2e-4 / dt)),
                                      command="_record(%d, Quaternion(%r, %r, %r, %r))"
                                      % (cid, qc[3], qc[0], qc[1], qc[2]))]
    t_fall = math.sqrt(2 * H0 / 9.81)
    O.run(int(math.ceil((t_fall + 0.40) / dt)), True)
    if out:
        with open(out, "w") as f:
            f.write("# t_s x_m y_m z_m qw qx qy qz (body centre of mass, quaternion body to world)\\n")
            for row in _REC:
                f.write(" ".join("%.10g" % v for v in row) + "\\n")
    zc = min(_REC, key=lambda p: p[3])
    apex = max(p[3] for p in _REC if p[0] > zc[0])
    print("bounce tilt %g deg: centroid apex after the first contact %.2f mm above the lowest "
          "centroid (the lab's H1 needs its analysis: bench/export_check.py --yade)"
          % (tilt_deg, 1000 * (apex - zc[3])))


def stacking(n={pc.n_stalks}, seconds=6.0):
    """A pour through the funnel (kgsim PileConfig: top {pc.funnel_top_diameter_mm:g} mm, outlet {pc.funnel_outlet_diameter_mm:g} mm, height {pc.funnel_height_mm:g} mm,
    outlet {pc.outlet_above_plate_mm:g} mm above the plate) as 2 x 36 facets, without a gate (the LIGGGHTS deck has one);
    stalks of the 6:15:3:7 mix start on a loose lattice above the funnel, seeded orientations."""
    O.bodies.append(utils.wall(0.0, axis=2, sense=1, material=steel))
    zb, zt = {fmt(pc.outlet_z)}, {fmt(pc.outlet_z + pc.funnel_height_mm / 1000)}
    rb, rt, k = {fmt(pc.funnel_outlet_diameter_mm / 2000)}, {fmt(pc.funnel_top_diameter_mm / 2000)}, 36
    for i in range(k):
        a0, a1 = 2 * math.pi * i / k, 2 * math.pi * (i + 1) / k
        p = lambda r, a, z: Vector3(r * math.cos(a), r * math.sin(a), z)
        O.bodies.append(utils.facet([p(rb, a0, zb), p(rb, a1, zb), p(rt, a0, zt)], material=steel))
        O.bodies.append(utils.facet([p(rb, a1, zb), p(rt, a1, zt), p(rt, a0, zt)], material=steel))
    rng = random.Random(1)
    mix = ["small"] * 6 + ["medium"] * 15 + ["large"] * 3 + ["semi"] * 7
    side, step = 4, 0.032
    for i in range(n):
        lay, cell = divmod(i, side * side)
        x, y = (cell % side - 1.5) * step, (cell // side - 1.5) * step
        q = Quaternion(Vector3(rng.gauss(0, 1), rng.gauss(0, 1), rng.gauss(0, 1)).normalized(),
                       rng.uniform(0, 2 * math.pi))
        add_stalk(rng.choice(mix), (x, y, zt + 0.03 + lay * step), q)
    engines({fmt(dt_pile)})     # kgsim's step: 0.15 of the Rayleigh time of the 2.25 mm sphere
    O.run(int(seconds / O.dt), True)
    zs = [b.state.pos[2] for b in O.bodies if b.isClump]
    print("stacking: %d stalks, %.3f s simulated (%d steps); centres of mass from %.1f to %.1f mm "
          "above the plate; measure the repose angle from the side view"
          % (n, O.time, O.iter, 1000 * min(zs), 1000 * max(zs)))


if __name__ == "__main__":
    a = sys.argv[1:]
    what = a[0] if a else "bounce"
    if what == "bounce":
        bounce(float(a[1]) if len(a) > 1 else 0.0, a[2] if len(a) > 2 else None,
               dt=float(a[3]) if len(a) > 3 else {fmt(dt)})
    elif what == "stacking":
        stacking(int(a[1]) if len(a) > 1 else {pc.n_stalks}, float(a[2]) if len(a) > 2 else 6.0)
    else:
        sys.exit("usage: yade -n -x kgcal_yade.py bounce [TILT_DEG [OUT [DT]]] | stacking [N [SECONDS]]")
'''


def export_yade(cs: CalibratedSet, out_dir) -> list[Path]:
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    p = out / "kgcal_yade.py"
    p.write_text(commented(header_lines(cs, "Yade", "materials, clump templates, bounce and "
                                        "stacking benches")) + "\n" + script(cs))
    return [p]
