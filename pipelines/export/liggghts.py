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
from .liggghts_common import SEEDS, TILTS, model_words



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


def export_liggghts(cs: CalibratedSet, out_dir) -> list[Path]:
    """Write the LIGGGHTS files of ``cs`` into ``out_dir``; returns the paths written."""
    from kgsim.experiments.pile import PileConfig, funnel_mesh
    from kgsim.experiments.throw import ThrowConfig, chamber_meshes
    from kgsim.experiments import _geometry as geo

    from .liggghts_decks import bounce_deck, pile_deck, slope_deck, stl, throw_deck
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
