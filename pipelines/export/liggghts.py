"""LIGGGHTS-PUBLIC 3.8 export (the Debian package ``liggghts``) and import of a material block.

Contact model, named as LIGGGHTS names kgsim's (kgsim/contact/*.py cite the same sources):

* ``pair_style gran model hertz tangential history rolling_friction cdt|epsd``: Hertz normal
  force with the damping map beta = ln e / sqrt(ln^2 e + pi^2),
  gamma = -2 sqrt(5/6) beta sqrt(S m*) (kgsim.contact.damping, EDEM theory guide; LIGGGHTS
  ``model hertz`` uses the same), Mindlin tangential spring with history and Coulomb cap
  (kgsim.contact.tangential copies LIGGGHTS 3.8's ``tangential_model_history``), rolling
  friction CDT tau = -mu_r R* F_n w_t/|w_t| (kgsim.contact.rolling.cdt_torque) or EPSD
  k_r = 2.25 k_n mu_r^2 R*^2, C_r = eta_r 2 sqrt(I_r k_r) (Ai et al. 2011, Powder Technol.
  206:269; kgsim.contact.rolling.epsd_*).
* Types: atom type 1 = stalk, 2 = steel (walls). Pair matrices are row-major 11 12 21 22; the
  steel-steel entry repeats stalk-steel, as ``kgsim.materials.paper_materials`` does.
* Bodies: ``fix particletemplate/multisphere`` with the mass and principal inertia given
  (``mass ... inertia_tensor Ixx 0 0 Iyy 0 Izz use_density``: LIGGGHTS takes them as given,
  no Monte Carlo) and the sphere list in the principal frame, origin at the centre of mass
  (kgsim.shapes); ``fix multisphere`` integrates them.
* ``hard_particles yes``: LIGGGHTS refuses E > 1e9 Pa in SI units without it (steel).
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

from kgvision.errors import UserError

from . import facts
from .calset import CalibratedSet, check_value
from .header import commented, fmt, header_lines, merge_estimates, read_machine_line

# LIGGGHTS wants prime seeds > 10000, all different (templates, distributions, insertions)
SEEDS = (15485863, 32452843, 49979687, 67867967, 86028121)
SEEDS_DIST = (15485867, 32452867, 49979693, 67867979, 86028157)
SEED_INSERT = (104395301, 122949823, 141650939)
TILTS = tuple(range(0, 91, 15))          # release tilts with a ready release file
G = 9.81


def model_words(rolling: str) -> str:
    """The LIGGGHTS ``model ...`` words of kgsim's contact model."""
    roll = {"cdt": " rolling_friction cdt", "epsd": " rolling_friction epsd", "none": ""}[rolling]
    return "model hertz tangential history" + roll


def _pair(cs: CalibratedSet, kind: str) -> str:
    ss, sw = cs.value(f"stalk_stalk_{kind}"), cs.value(f"stalk_steel_{kind}")
    return f"2 {fmt(ss)} {fmt(sw)} {fmt(sw)} {fmt(sw)}"


def material_block(cs: CalibratedSet) -> str:
    stalk, steel = facts.materials()
    lines = [
        "# Materials and contact law.  atom type 1 = King Grass stalk, type 2 = steel (walls).",
        "# Young's modulus E = 2 G (1 + nu) [Pa] (kgsim.materials: stalk G = "
        f"{stalk.shear_modulus:g} Pa, steel G = {steel.shear_modulus:g} Pa); Poisson's ratio [-];",
        "# restitution, friction and rolling friction [-] per type pair, row-major 11 12 21 22.",
        "hard_particles yes",
        f"fix m1 all property/global youngsModulus peratomtype {fmt(stalk.youngs_modulus)} "
        f"{fmt(steel.youngs_modulus)}",
        f"fix m2 all property/global poissonsRatio peratomtype {fmt(stalk.poisson)} "
        f"{fmt(steel.poisson)}",
        f"fix m3 all property/global coefficientRestitution peratomtypepair {_pair(cs, 'cr')}",
        f"fix m4 all property/global coefficientFriction peratomtypepair {_pair(cs, 'csf')}",
        f"fix m5 all property/global coefficientRollingFriction peratomtypepair "
        f"{_pair(cs, 'crf')}",
    ]
    if cs.rolling_model == "epsd":
        d = fmt(cs.rolling_damping)
        lines.append(f"fix m6 all property/global coefficientRollingViscousDamping "
                     f"peratomtypepair 2 {d} {d} {d} {d}")
    if cs.rolling_model == "none":
        lines.append("# rolling_model none: coefficientRollingFriction is defined but unused")
    lines += ["", f"pair_style gran {model_words(cs.rolling_model)}", "pair_coeff * *",
              f"variable stalk_density equal {fmt(stalk.density)}"]
    return "\n".join(lines) + "\n"


def _ms(body: facts.Body) -> str:
    return "".join(f"{fmt(x)} {fmt(y)} {fmt(z)} {fmt(r)}\n"
                   for (x, y, z), r in zip(body.centers, body.radii))


def template_fix(body: facts.Body, fix_id: str, seed: int, mstype: int) -> str:
    Ixx, Iyy, Izz = body.inertia
    return (f"# {body.name}: {len(body.radii)} spheres, radii {sorted(set(float(r) for r in body.radii.round(9)))} m, "
            f"mass {body.mass:.6e} kg, principal inertia {Ixx:.6e} {Iyy:.6e} {Izz:.6e} kg m^2\n"
            f"fix {fix_id} all particletemplate/multisphere {seed} atom_type 1 density constant "
            f"${{stalk_density}} nspheres {len(body.radii)} ntry 100000 spheres file "
            f"${{HERE}}/templates/{body.name}.ms scale 1.0 type {mstype} mass {fmt(body.mass)} "
            f"inertia_tensor {fmt(Ixx)} 0.0 0.0 {fmt(Iyy)} 0.0 {fmt(Izz)} use_density\n")


# ----------------------------------------------------------------------------- release states
def quat_tilt_yaw(tilt_deg: float, yaw_deg: float) -> np.ndarray:
    """kgsim.experiments.bounce.orientation_quat((tilt, yaw)): yaw about z times a rotation by
    -tilt about y (the long axis x rises by ``tilt``); (w, x, y, z), body to world."""
    from kgsim.experiments._rot import quat_axis_angle, quat_mul
    return quat_mul(quat_axis_angle((0, 0, 1), math.radians(yaw_deg)),
                    quat_axis_angle((0, 1, 0), -math.radians(tilt_deg)))


def bounce_release(body: facts.Body, tilt_deg: float, yaw_deg: float = 0.0,
                   H0: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """(quaternion, centre of mass) of kgsim's bounce release: lowest point ``H0`` above z = 0
    (kgsim.experiments.bounce.run_bounce, steel surface)."""
    from kgsim.experiments._rot import quat_rotate
    q = quat_tilt_yaw(tilt_deg, yaw_deg)
    lowest = float(np.min(quat_rotate(q, body.centers)[:, 2] - body.radii))
    return q, np.array([0.0, 0.0, H0 - lowest])


def _release_file(q, com) -> str:
    return ("variable QW equal {}\nvariable QX equal {}\nvariable QY equal {}\n"
            "variable QZ equal {}\nvariable X0 equal {}\nvariable Y0 equal {}\n"
            "variable Z0 equal {}\n").format(*(fmt(v) for v in (*q, *com)))


def slope_z0(pair: facts.Body) -> float:
    """Height of the pinned pair's centre of mass lying flat on z = 0 with a 1e-5 m overlap
    (kgsim.experiments.slope.run_slope)."""
    return -float(np.min(pair.centers[:, 2] - pair.radii)) - 1e-5


# ----------------------------------------------------------------------------- STL
def stl(V, T, name: str) -> str:
    out = [f"solid {name}"]
    for tri in T:
        a, b, c = (np.asarray(V[i], float) for i in tri)
        n = np.cross(b - a, c - a)
        n = n / (np.linalg.norm(n) or 1.0)
        out.append(f"facet normal {n[0]:.9e} {n[1]:.9e} {n[2]:.9e}\nouter loop")
        out += [f"vertex {fmt(p[0])} {fmt(p[1])} {fmt(p[2])}" for p in (a, b, c)]
        out.append("endloop\nendfacet")
    out.append(f"endsolid {name}")
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- decks
_PRELUDE = """atom_style granular
atom_modify map array
boundary f f f
newton off
communicate single vel yes
units si
processors * * 1
"""


def _print_body(every: str, file: str) -> str:
    # body centre of mass and quaternion (one body: reduce over the local array)
    return f"""compute msx all multisphere property xcm
compute msq all multisphere property quat
compute bx all reduce max c_msx[1]
compute by all reduce max c_msx[2]
compute bz all reduce max c_msx[3]
compute qw all reduce max c_msq[1]
compute qx all reduce max c_msq[2]
compute qy all reduce max c_msq[3]
compute qz all reduce max c_msq[4]
variable t equal step*dt
variable bx equal c_bx
variable by equal c_by
variable bz equal c_bz
variable qw equal c_qw
variable qx equal c_qx
variable qy equal c_qy
variable qz equal c_qz
fix out all print {every} "${{t}} ${{bx}} ${{by}} ${{bz}} ${{qw}} ${{qx}} ${{qy}} ${{qz}}" file {file} screen no title "# t_s x_m y_m z_m qw qx qy qz (body centre of mass, quaternion body to world)"
"""


def _insert_one(tpl_fix: str, region_var: str = "") -> str:
    return f"""fix pdd all particledistribution/discrete {SEEDS_DIST[0]} 1 {tpl_fix} 1.0
region rb block ${{xlo}} ${{xhi}} ${{ylo}} ${{yhi}} ${{zlo}} ${{zhi}} units box volume_limit 1e-40
fix ins all insert/pack seed {SEED_INSERT[0]} distributiontemplate pdd verbose no insert_every once overlapcheck no all_in no vel constant 0.0 0.0 0.0 orientation constant ${{QW}} ${{QX}} ${{QY}} ${{QZ}} region rb particles_in_region 1 ntry_mc 1000
"""


_TINY_REGION = """variable xlo equal ${X0}-1e-9
variable xhi equal ${X0}+1e-9
variable ylo equal ${Y0}-1e-9
variable yhi equal ${Y0}+1e-9
variable zlo equal ${Z0}-1e-9
variable zhi equal ${Z0}+1e-9
"""


def bounce_deck(cs: CalibratedSet) -> str:
    b = facts.bodies()["medium"]
    dt = facts.bench_dt("bounce")
    skin = float(b.radii.min()) / 2
    return f"""# Bounce test (paper Figs. 4-5): one stalk released from rest with its lowest point H0 above a
# steel plate, in the orientation of bounce_release/<template>_tilt<deg>.in (the long axis tilted
# TILT deg from the horizontal, kgsim.experiments.bounce orientation (TILT, 0)).  Writes the body's
# centre of mass and quaternion every PEVERY steps to bounce_<template>_tilt<TILT>.dat; the
# rebound height is H1 = e^2 H0 in the lab's definition (kgvision.measure.bounce: the free-flight
# parabolas of the centroid).  kgsim's run: BounceConfig(H0_mm=350, orientation=(TILT, 0)).
#
# run:  liggghts -in bounce.in -var TILT 15            (other: -var TEMPLATE small -var DT ...)
# The release files are for H0 = 0.35 m; for another H0, shift Z0 by the difference.
variable TEMPLATE index medium
variable TILT     index 0
variable DT       index {fmt(dt)}     # kgsim's bounce step: 0.02 of the Rayleigh time of the 4.5 mm sphere
variable AFTER    index 0.40          # s after the contact (kgsim BounceConfig.after_contact_s)
variable HERE     index .
variable OUT      index bounce_${{TEMPLATE}}_tilt${{TILT}}.dat

{_PRELUDE}
include ${{HERE}}/bounce_release/${{TEMPLATE}}_tilt${{TILT}}.in
variable H0 equal 0.35
variable zdom equal ${{Z0}}+0.1
region dom block -1.0 1.0 -1.0 1.0 -0.01 ${{zdom}} units box
create_box 2 dom
neighbor {fmt(skin)} bin
neigh_modify delay 0

include ${{HERE}}/materials.in
include ${{HERE}}/templates.in
timestep ${{DT}}
fix gravi all gravity {G} vector 0.0 0.0 -1.0
# the steel plate: the plane z = 0 (kgsim: a 0.3 m x 0.3 m plate; the stalk lands near its centre)
fix wz all wall/gran {model_words(cs.rolling_model)} primitive type 2 zplane 0.0
fix ms all multisphere
{_TINY_REGION}{_insert_one('pts_${TEMPLATE}')}
variable PEVERY equal round(2e-4/${{DT}})     # 5000 Hz, kgsim BounceConfig.sample_hz
{_print_body('${PEVERY}', '${OUT}')}
variable nsteps equal round((sqrt(2*${{H0}}/{G})+${{AFTER}})/${{DT}})
thermo 20000
thermo_modify lost ignore norm no
run ${{nsteps}}
"""


def slope_deck(cs: CalibratedSet) -> str:
    dt = facts.bench_dt("slope")
    pair = facts.pinned_pair()
    skin = float(pair.radii.min()) / 2
    Ixx, Iyy, Izz = pair.inertia
    return f"""# Slope test (paper Fig. 3): two medium stalks pinned side by side (one rigid body: they cannot
# roll) lie on a 0.30 m x 0.25 m steel plate hinged along the x axis at y = 0; after SETTLE s the
# plate tilts at RATE deg/s from START deg (fix move/mesh rotate).  Writes the body's centre of
# mass and quaternion every PEVERY steps to slope.dat; the onset angle is where the pair has slid
# 0.5 mm down the plate (kgsim.experiments._series.onset_of_sliding), mu = tan(angle).
# kgsim's run: SlopeConfig(orientation="transverse", tilt_rate_deg_s=RATE, start_deg=START).
#
# run:  liggghts -in slope.in                       (paper protocol: from 0 deg at 2 deg/s)
#       liggghts -in slope.in -var START 20 -var RATE 3 -var MAX 26     (a quick look)
variable START  index 0.0       # plate angle at the start [deg]
variable RATE   index 2.0       # tilt rate [deg/s] (kgsim SlopeConfig default)
variable MAX    index 45.0      # last plate angle [deg]
variable SETTLE index 0.15      # s at rest before tilting (kgsim SlopeConfig.settle_s)
variable YAW    index 0.0       # the pair's yaw from across the slope [deg] (transverse = 0)
variable XP     index 0.0       # the pair's place on the plate (plate frame, m)
variable YP     index 0.15
variable DT     index {fmt(dt)}     # kgsim's step: 0.15 of the Rayleigh time of the 4.5 mm sphere
variable HERE   index .
variable OUT    index slope.dat

{_PRELUDE}
region dom block -0.2 0.2 -0.1 0.4 -0.1 0.4 units box
create_box 2 dom
neighbor {fmt(skin)} bin
neigh_modify delay 0
include ${{HERE}}/materials.in
# the pinned pair: kgsim.experiments.slope.pinned_pair (twice the mass; inertia by Steiner)
fix pts_pair all particletemplate/multisphere {SEEDS[4]} atom_type 1 density constant ${{stalk_density}} nspheres {len(pair.radii)} ntry 100000 spheres file ${{HERE}}/templates/pinned_pair.ms scale 1.0 type 1 mass {fmt(pair.mass)} inertia_tensor {fmt(Ixx)} 0.0 0.0 {fmt(Iyy)} 0.0 {fmt(Izz)} use_density
timestep ${{DT}}
fix gravi all gravity {G} vector 0.0 0.0 -1.0
fix plate all mesh/surface file ${{HERE}}/plate.stl type 2 rotate axis 1.0 0.0 0.0 angle ${{START}}
fix wplate all wall/gran {model_words(cs.rolling_model)} mesh n_meshes 1 meshes plate
fix ms all multisphere

# release: lying flat on the plate at START (kgsim: rotated about the hinge by START)
variable a  equal ${{START}}*PI/180
variable hy equal ${{YAW}}*PI/360
variable Z0P equal {fmt(slope_z0(pair))}
variable QW equal cos(${{a}}/2)*cos(${{hy}})
variable QX equal sin(${{a}}/2)*cos(${{hy}})
variable QY equal -sin(${{a}}/2)*sin(${{hy}})
variable QZ equal cos(${{a}}/2)*sin(${{hy}})
variable X0 equal ${{XP}}
variable Y0 equal ${{YP}}*cos(${{a}})-${{Z0P}}*sin(${{a}})
variable Z0 equal ${{YP}}*sin(${{a}})+${{Z0P}}*cos(${{a}})
{_TINY_REGION}fix pdd all particledistribution/discrete {SEEDS_DIST[4]} 1 pts_pair 1.0
region rb block ${{xlo}} ${{xhi}} ${{ylo}} ${{yhi}} ${{zlo}} ${{zhi}} units box volume_limit 1e-40
fix ins all insert/pack seed {SEED_INSERT[0]} distributiontemplate pdd verbose no insert_every once overlapcheck no all_in no vel constant 0.0 0.0 0.0 orientation constant ${{QW}} ${{QX}} ${{QY}} ${{QZ}} region rb particles_in_region 1 ntry_mc 1000

variable PEVERY equal round(0.005/${{DT}})     # 200 Hz, kgsim SlopeConfig.sample_hz
{_print_body('${PEVERY}', '${OUT}')}
thermo 50000
thermo_modify lost ignore norm no
variable nsettle equal round(${{SETTLE}}/${{DT}})
run ${{nsettle}}
# tilt: a full turn in 360/RATE s, about the hinge (the x axis), +y side up
variable period equal 360.0/${{RATE}}
fix tilt all move/mesh mesh plate rotate origin 0.0 0.0 0.0 axis 1.0 0.0 0.0 period ${{period}}
variable ntilt equal round((${{MAX}}-${{START}})/${{RATE}}/${{DT}})
run ${{ntilt}}
"""


def _mix_fixes() -> str:
    b = facts.bodies()
    total = sum(x.ratio for x in b.values())
    w = " ".join(f"pts_{n} {fmt(b[n].ratio / total)}" for n in facts.TEMPLATE_NAMES)
    return (f"fix pdd_mix all particledistribution/discrete/numberbased {SEEDS_DIST[0]} 4 {w}\n")


def pile_deck(cs: CalibratedSet) -> str:
    from kgsim.experiments.pile import PileConfig
    c = PileConfig()
    dt = facts.bench_dt("pile")
    r_top = c.funnel_top_diameter_mm / 2000
    z_top = c.outlet_z + c.funnel_height_mm / 1000
    r_ins = 0.85 * r_top
    return f"""# Stacking test (paper Figs. 9-10): a steel funnel (top {c.funnel_top_diameter_mm:g} mm, outlet
# {c.funnel_outlet_diameter_mm:g} mm, height {c.funnel_height_mm:g} mm; kgsim PileConfig) whose outlet is {c.outlet_above_plate_mm:g} mm above a
# steel plate is filled with N stalks of the paper's 6:15:3:7 mix while a gate closes the
# outlet; the gate is removed and the stalks run out into a pile.  Writes the spheres at the
# end to pile_end.dump (id type x y z radius); the repose angle is measured from the pile's
# side view (kgvision.measure.pile on a projection, as kgsim.experiments.pile does).
# Insertion is LIGGGHTS's own (random, seeded), not kgsim's factory: statistically alike.
#
# run:  liggghts -in pile.in                   (-var N 200 -var RUN 6.0)
variable N      index {c.n_stalks}
variable FILL   index 0.8       # s to fall into the funnel and settle on the gate
variable RUN    index {c.max_s:g}       # s after the gate opens (kgsim PileConfig.max_s)
variable DT     index {fmt(dt)}   # kgsim's step: 0.15 of the Rayleigh time of the 2.25 mm sphere
variable HERE   index .

{_PRELUDE}
region dom block -{c.plate_half_mm / 1000:g} {c.plate_half_mm / 1000:g} -{c.plate_half_mm / 1000:g} {c.plate_half_mm / 1000:g} -0.01 {z_top + 0.5:g} units box
create_box 2 dom
neighbor 0.001125 bin
neigh_modify delay 0
include ${{HERE}}/materials.in
include ${{HERE}}/templates.in
timestep ${{DT}}
fix gravi all gravity {G} vector 0.0 0.0 -1.0
fix funnel all mesh/surface file ${{HERE}}/funnel.stl type 2
fix gate all mesh/surface file ${{HERE}}/gate.stl type 2
fix wmesh all wall/gran {model_words(cs.rolling_model)} mesh n_meshes 2 meshes funnel gate
fix wz all wall/gran {model_words(cs.rolling_model)} primitive type 2 zplane 0.0
fix ms all multisphere
{_mix_fixes()}region ins cylinder z 0.0 0.0 {fmt(r_ins)} {fmt(z_top + 0.02)} {fmt(z_top + 0.42)} units box
fix ins all insert/pack seed {SEED_INSERT[1]} distributiontemplate pdd_mix verbose no insert_every once overlapcheck yes all_in yes orientation random vel constant 0.0 0.0 0.0 region ins particles_in_region ${{N}} ntry_mc 100000
thermo 20000
thermo_modify lost ignore norm no
variable nfill equal round(${{FILL}}/${{DT}})
run ${{nfill}}
# open the outlet: the walls without the gate
unfix wmesh
fix wfunnel all wall/gran {model_words(cs.rolling_model)} mesh n_meshes 1 meshes funnel
variable nrun equal round(${{RUN}}/${{DT}})
run ${{nrun}}
dump dend all custom 1 pile_end.dump id type x y z radius
run 1
"""


def throw_deck(cs: CalibratedSet) -> str:
    from kgsim.experiments.throw import ThrowConfig
    c = ThrowConfig()
    dt = facts.bench_dt("throw")
    H = c.chamber_height_mm / 1000
    r_in = 0.8 * c.funnel_top_diameter_mm / 2000
    z0 = H + c.funnel_height_mm / 1000 + 0.02
    out = c.outlet
    return f"""# Throwing test (paper Figs. 11-12): a throwing plate with {c.n_vanes} vanes spins at RPM about the vertical
# axis in a steel chamber (radius {c.chamber_radius_mm:g} mm, height {c.chamber_height_mm:g} mm; kgsim ThrowConfig); a funnel on the cover
# feeds N stalks; the vanes fling them out of the tangential duct along +x.  The duct's exit
# (the lab's origin) is at x, y, z = {out[0]:g}, {out[1]:g}, {out[2]:g} m; the landing level is {c.drop_mm:g} mm below it.
# Writes the bodies' centres of mass every 1/{c.camera_fps:g} s (the lab camera) to throw.dump
# (multisphere body id, x, y, z) for the trajectories.  Meshes: throw_static.stl (wall, cover,
# duct, funnel), throw_rotor.stl (plate and vanes), from kgsim.experiments.throw.chamber_meshes.
# Insertion is LIGGGHTS's own (random, seeded), not kgsim's factory.
#
# run:  liggghts -in throw.in -var RPM 500      (paper: 400, 500, 600, 700 rpm)
variable RPM    index {c.rpm:g}
variable N      index {c.n_stalks}
variable RUN    index {c.max_s:g}       # s (kgsim ThrowConfig.max_s)
variable DT     index {fmt(dt)}   # kgsim's step: 0.15 of the Rayleigh time of the 2.25 mm sphere
variable HERE   index .

{_PRELUDE}
region dom block -0.2 2.5 -0.2 0.2 -1.0 0.5 units box
create_box 2 dom
neighbor 0.001125 bin
neigh_modify delay 0
include ${{HERE}}/materials.in
include ${{HERE}}/templates.in
timestep ${{DT}}
fix gravi all gravity {G} vector 0.0 0.0 -1.0
fix static all mesh/surface file ${{HERE}}/throw_static.stl type 2
fix rotor all mesh/surface file ${{HERE}}/throw_rotor.stl type 2
fix wmesh all wall/gran {model_words(cs.rolling_model)} mesh n_meshes 2 meshes static rotor
variable period equal 60.0/${{RPM}}
fix spin all move/mesh mesh rotor rotate origin 0.0 0.0 0.0 axis 0.0 0.0 1.0 period ${{period}}
fix ms all multisphere
{_mix_fixes()}region ins cylinder z 0.0 0.0 {fmt(r_in / math.sqrt(2))} {fmt(z0)} {fmt(z0 + 0.15)} units box
fix ins all insert/pack seed {SEED_INSERT[2]} distributiontemplate pdd_mix verbose no insert_every once overlapcheck yes all_in yes orientation random vel constant 0.0 0.0 0.0 region ins particles_in_region ${{N}} ntry_mc 100000
compute msx all multisphere property xcm
variable dumpevery equal round(1.0/{c.camera_fps:g}/${{DT}})
dump dthrow all local ${{dumpevery}} throw.dump c_msx[1] c_msx[2] c_msx[3]
thermo 20000
thermo_modify lost ignore norm no
variable nrun equal round(${{RUN}}/${{DT}})
run ${{nrun}}
"""


def export_liggghts(cs: CalibratedSet, out_dir) -> list[Path]:
    """Write the LIGGGHTS files of ``cs`` into ``out_dir``; returns the paths written."""
    from kgsim.experiments.pile import PileConfig, funnel_mesh
    from kgsim.experiments.throw import ThrowConfig, chamber_meshes
    from kgsim.experiments import _geometry as geo
    out = Path(out_dir)
    (out / "templates").mkdir(parents=True, exist_ok=True)
    (out / "bounce_release").mkdir(parents=True, exist_ok=True)
    written = []

    def put(rel: str, text: str, what: str | None = None, marker: str = "#"):
        p = out / rel
        p.write_text((commented(header_lines(cs, "LIGGGHTS 3.8", what), marker) + "\n"
                      if what else "") + text)
        written.append(p)

    put("materials.in", material_block(cs), "material block (fix property/global, pair_style)")
    bodies = facts.bodies()
    tpl = "".join(template_fix(b, f"pts_{n}", SEEDS[i], i + 1)
                  for i, (n, b) in enumerate(bodies.items()))
    put("templates.in", "# The four stalk templates (kgsim.shapes.paper_templates); multisphere "
        "type k = template k.\n# Sphere files: x y z r [m], principal frame, origin at the "
        "real solid's centre of mass.\n# mass [kg] = rho V of the real solid; inertia_tensor "
        "[kg m^2] = its principal moments (diagonal).\n" + tpl,
        "multi-sphere templates (fix particletemplate/multisphere)")
    for n, b in bodies.items():
        put(f"templates/{n}.ms", _ms(b), f"sphere list of template '{n}' (x y z r, m)")
        for tilt in TILTS:
            q, com = bounce_release(b, tilt)
            put(f"bounce_release/{n}_tilt{tilt}.in", _release_file(q, com),
                f"bounce release of '{n}' tilted {tilt} deg, lowest point 0.35 m above z = 0")
    put("templates/pinned_pair.ms", _ms(facts.pinned_pair()),
        "sphere list of the slope test's pinned pair (x y z r, m)")
    put("bounce.in", bounce_deck(cs), "bounce test deck")
    put("slope.in", slope_deck(cs), "slope test deck")
    put("pile.in", pile_deck(cs), "stacking (funnel) test deck")
    put("throw.in", throw_deck(cs), "throwing test deck")
    put("plate.stl", stl(*geo.rectangle((-0.125, 0.0, 0.0), (0.25, 0, 0), (0, 0.30, 0)), "plate"))
    pc = PileConfig()
    put("funnel.stl", stl(*funnel_mesh(pc), "funnel"))
    put("gate.stl", stl(*geo.annulus(0.0, pc.funnel_outlet_diameter_mm / 2000 + 0.01,
                                     pc.outlet_z, n=24), "gate"))
    static, rotor = chamber_meshes(ThrowConfig())
    put("throw_static.stl", stl(*static, "static"))
    put("throw_rotor.stl", stl(*rotor, "rotor"))
    return written


# ----------------------------------------------------------------------------- import
_PROP = re.compile(r"^\s*fix\s+\S+\s+\S+\s+property/global\s+(\w+)\s+(peratomtypepair|peratomtype)"
                   r"\s+(.*?)\s*(#.*)?$")


def import_liggghts(path, stalk_type: int = 1, steel_type: int = 2) -> tuple[CalibratedSet, list]:
    """A ``CalibratedSet`` from a LIGGGHTS material block (``fix property/global``
    coefficientRestitution / coefficientFriction / coefficientRollingFriction per type pair and
    the ``rolling_friction`` word of ``pair_style gran``). Returns (set, warnings)."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise UserError(f"{p}: LIGGGHTS material block not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read the LIGGGHTS material block ({exc})") from None
    props = {}
    for ln, line in enumerate(text.splitlines(), 1):
        m = _PROP.match(line)
        if not m:
            continue
        name, style, rest = m.group(1), m.group(2), m.group(3).split()
        try:
            nums = [float(x) for x in rest]
        except ValueError:
            raise UserError(f"{p}, line {ln}: property/global {name}: expected numbers, got "
                            f"{' '.join(rest)!r} (variables are not expanded)") from None
        props[name] = (style, nums, ln)
    need = ("coefficientRestitution", "coefficientFriction", "coefficientRollingFriction")
    miss = [n for n in need if n not in props]
    if miss:
        raise UserError(f"{p}: no 'fix ... property/global' for {', '.join(miss)}")
    values = {}
    key = {"coefficientRestitution": "cr", "coefficientFriction": "csf",
           "coefficientRollingFriction": "crf"}
    for prop, short in key.items():
        style, nums, ln = props[prop]
        if style != "peratomtypepair" or not nums or nums[0] != int(nums[0]):
            raise UserError(f"{p}, line {ln}: {prop}: expected 'peratomtypepair N' and an N x N "
                            "matrix")
        n = int(nums[0])
        mat = nums[1:]
        if len(mat) != n * n:
            raise UserError(f"{p}, line {ln}: {prop}: 'peratomtypepair {n}' needs {n * n} "
                            f"values, got {len(mat)}")
        if not (1 <= stalk_type <= n and 1 <= steel_type <= n):
            raise UserError(f"{p}, line {ln}: {prop}: stalk type {stalk_type} / steel type "
                            f"{steel_type} outside the {n} types")
        M = np.array(mat).reshape(n, n)
        for a, b in ((stalk_type, steel_type), (stalk_type, stalk_type)):
            if M[a - 1, b - 1] != M[b - 1, a - 1]:
                raise UserError(f"{p}, line {ln}: {prop}: the matrix is not symmetric "
                                f"(types {a}-{b}: {M[a - 1, b - 1]} vs {M[b - 1, a - 1]})")
        ss, sw = M[stalk_type - 1, stalk_type - 1], M[stalk_type - 1, steel_type - 1]
        for nm, v in ((f"stalk_stalk_{short}", ss), (f"stalk_steel_{short}", sw)):
            values[nm] = check_value(nm, float(v), f"{p}, line {ln} ({prop})")
    m = re.search(r"^\s*pair_style\s+gran\b(.*)$", text, re.M)
    rolling = "none"
    if m:
        r = re.search(r"rolling_friction\s+(\w+)", m.group(1))
        if r:
            rolling = r.group(1)
            if rolling not in ("cdt", "epsd"):
                raise UserError(f"{p}: rolling_friction {rolling}: kgsim has cdt and epsd "
                                "(kgsim.contact.rolling); no counterpart for this model")
    else:
        raise UserError(f"{p}: no 'pair_style gran ...' line: the rolling-friction model is "
                        "unknown")
    machine = read_machine_line(text, str(p))
    est, m_roll, m_damp, warns = merge_estimates(values, machine, str(p), "liggghts")
    damping = m_damp
    if "coefficientRollingViscousDamping" in props:
        style, nums, ln = props["coefficientRollingViscousDamping"]
        n = int(nums[0])
        damping = float(np.array(nums[1:]).reshape(n, n)[stalk_type - 1, steel_type - 1])
    warns += _intrinsic_warnings(props, p, stalk_type, steel_type)
    return CalibratedSet(est, rolling_model=rolling, rolling_damping=damping,
                         source=str(p)), warns


def _intrinsic_warnings(props, p, stalk_type, steel_type) -> list:
    """Young's modulus and Poisson's ratio are kgsim's (paper Table 1), not calibrated: a block
    with other values is imported with a warning (kg compare simulates with kgsim's)."""
    stalk, steel = facts.materials()
    warns = []
    for prop, ref in (("youngsModulus", (stalk.youngs_modulus, steel.youngs_modulus)),
                      ("poissonsRatio", (stalk.poisson, steel.poisson))):
        if prop not in props:
            continue
        _, nums, ln = props[prop]
        for t, r, what in ((stalk_type, ref[0], "stalk"), (steel_type, ref[1], "steel")):
            if t <= len(nums) and not math.isclose(nums[t - 1], r, rel_tol=1e-6):
                warns.append(f"{p}, line {ln}: {prop} of {what} (type {t}) is {nums[t - 1]:g}, "
                             f"kgsim uses {r:g}: kg compare / kg diagnose simulate with kgsim's")
    return warns
