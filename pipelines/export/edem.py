"""EDEM export (interaction table in EDEM's words, materials, particle shapes) and import.

EDEM's contact model for this calibration is "Hertz-Mindlin (no slip)" (the base model kgsim
implements, kgsim/contact/normal.py, tangential.py, damping.py cite the EDEM theory guide) with
the rolling friction model kgsim used: "Type A" (standard rolling friction, a constant
directional torque; kgsim ``cdt``) or "Type C" (elastic-plastic spring-dashpot, Ai et al. 2011;
kgsim ``epsd``). EDEM names the three interaction coefficients CR (coefficient of restitution),
CSF (coefficient of static friction) and CRF (coefficient of rolling friction); the Hertz-
Mindlin model has one friction coefficient, so the coefficient of dynamic friction is not a
separate input.
"""
from __future__ import annotations

import csv
import io
from pathlib import Path

from kgvision.errors import UserError

from pipelines.paper import PARAMETER_NAMES

from . import facts
from .calset import CalibratedSet, check_value
from .header import commented, fmt, header_lines, merge_estimates, read_machine_line

ROLLING_EDEM = {"cdt": "Type A (standard rolling friction, constant directional torque)",
                "epsd": "Type C (elastic-plastic spring-dashpot)",
                "none": "none"}
COLUMNS = ("Material 1", "Material 2", "Coefficient of Restitution (CR) [-]",
           "Coefficient of Static Friction (CSF) [-]",
           "Coefficient of Rolling Friction (CRF) [-]", "u(CR)", "u(CSF)", "u(CRF)",
           "CR pinned by data", "CSF pinned by data", "CRF pinned by data")
PAIRS = (("stalk", "stalk"), ("stalk", "steel"))
SHORT = {"Coefficient of Restitution (CR) [-]": "cr",
         "Coefficient of Static Friction (CSF) [-]": "csf",
         "Coefficient of Rolling Friction (CRF) [-]": "crf"}
# column names an EDEM user may write instead (matched case-insensitively)
ALIASES = {"cr": ("cr", "coefficient of restitution", "restitution"),
           "csf": ("csf", "coefficient of static friction", "static friction"),
           "crf": ("crf", "coefficient of rolling friction", "rolling friction")}


def _u(x):
    return "" if x is None else fmt(x)


def interaction_table(cs: CalibratedSet) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(COLUMNS)
    for a, b in PAIRS:
        e = {k: cs.parameters[f"{a}_{b}_{k}"] for k in ("cr", "csf", "crf")}
        pin = {True: "yes", False: "no", None: "unknown"}
        w.writerow([a, b, fmt(e["cr"].value), fmt(e["csf"].value), fmt(e["crf"].value),
                    _u(e["cr"].uncertainty), _u(e["csf"].uncertainty), _u(e["crf"].uncertainty),
                    pin[e["cr"].pinned_by_data], pin[e["csf"].pinned_by_data],
                    pin[e["crf"].pinned_by_data]])
    return (f"# Physics: Hertz-Mindlin (no slip); rolling friction model: "
            f"{ROLLING_EDEM[cs.rolling_model]}\n# rolling_model: {cs.rolling_model}\n"
            + buf.getvalue())


def materials_table() -> str:
    stalk, steel = facts.materials()
    rows = ["Material,Poisson's Ratio [-],Solids Density [kg/m3],Shear Modulus [Pa],"
            "Young's Modulus [Pa] (E = 2 G (1 + nu))"]
    for m in (stalk, steel):
        rows.append(f"{m.name},{fmt(m.poisson)},{fmt(m.density)},{fmt(m.shear_modulus)},"
                    f"{fmt(m.youngs_modulus)}")
    return "\n".join(rows) + "\n"


def shape_table(b: facts.Body) -> str:
    Ixx, Iyy, Izz = b.inertia
    head = (f"# particle '{b.name}': {len(b.radii)} spheres; principal frame of the real solid, "
            f"origin at its centre of mass\n# set in EDEM: Mass {fmt(b.mass)} kg, Volume "
            f"{fmt(b.volume)} m^3, Moment of Inertia Ixx {fmt(Ixx)} Iyy {fmt(Iyy)} Izz {fmt(Izz)} "
            f"kg m^2 (principal)\n# generation ratio in the paper's mix: {b.ratio:g}\n")
    rows = ["X [m],Y [m],Z [m],Radius [m]"]
    rows += [f"{fmt(x)},{fmt(y)},{fmt(z)},{fmt(r)}" for (x, y, z), r in zip(b.centers, b.radii)]
    return head + "\n".join(rows) + "\n"


HOWTO = """# Entering the calibrated set in EDEM

The files of this folder come from one calibration (its sha256 heads every file).

1. **Physics** (Creator, Physics): Particle-Particle and Particle-Geometry base model
   *Hertz-Mindlin (no slip)*; rolling friction: the model named in the first line of
   `interactions.csv` ({rolling}). Add no other model: the calibration had none.
2. **Bulk materials and equipment materials** (`materials.csv`): create `stalk` (bulk material)
   and `steel` (equipment material) with the Poisson's ratio, solids density and shear modulus
   of the table. EDEM takes the shear modulus; the Young's modulus column is for codes that take E.
3. **Interactions** (`interactions.csv`): for stalk-stalk and stalk-steel enter the coefficient
   of restitution (CR), the coefficient of static friction (CSF) and the coefficient of rolling
   friction (CRF). The `u(...)` columns are one standard uncertainty; `pinned by data = no` means
   the calibration data did not determine that value (any value in its interval fits the data
   as well): check the result's sensitivity to it before trusting a simulation that depends on it.
4. **Particles** (`shapes/<name>.csv`): for each of small, medium, large and semi create a
   particle of material `stalk` from the sphere list (X, Y, Z, Radius in metres; in the
   Particle editor import the surfaces from the CSV or add the spheres one by one). Then
   switch the mass properties to manual and enter the Mass, Volume and principal Moments of
   Inertia of the CSV's header: they are those of the real solid (cylinder or half-cylinder),
   not of the sphere union, as in the calibrated model.
5. **Factory**: the paper's number mix is small:medium:large:semi = 6:15:3:7.
6. **Time step**: the calibrated model ran at 15 % of the Rayleigh time (2 % for the single
   bounce); use no more than 20 % in EDEM.

`kg import interactions.csv -o DIR` reads this table back into a `calibration.json` (or a table
of a lab's own set with the same columns), for `kg compare` and `kg diagnose`.
"""


def export_edem(cs: CalibratedSet, out_dir) -> list[Path]:
    out = Path(out_dir)
    (out / "shapes").mkdir(parents=True, exist_ok=True)
    written = []

    def put(rel, text, what, marker="#"):
        p = out / rel
        p.write_text(commented(header_lines(cs, "EDEM", what), marker) + text)
        written.append(p)

    put("interactions.csv", interaction_table(cs), "interaction table (CR, CSF, CRF per pair)")
    put("materials.csv", materials_table(), "materials")
    for n, b in facts.bodies().items():
        put(f"shapes/{n}.csv", shape_table(b), f"particle shape '{n}' as a sphere list")
    p = out / "README.md"
    hdr = "\n".join("    " + s for s in header_lines(cs, "EDEM", "how to enter the set"))
    p.write_text(HOWTO.format(rolling=ROLLING_EDEM[cs.rolling_model]) + "\n## Provenance\n\n"
                 + hdr + "\n")
    written.append(p)
    return written


# ----------------------------------------------------------------------------- import
def _col(header: list[str], key: str, source: str) -> int:
    low = [h.strip().lower() for h in header]
    for i, h in enumerate(low):
        base = h.split("[")[0].strip()
        if base.startswith("u(") or "pinned" in base:      # uncertainty and flag columns
            continue
        if base in ALIASES[key] or any(base.endswith(f"({a})") for a in ALIASES[key]):
            return i
    raise UserError(f"{source}: no column for {key.upper()} (expected one of "
                    f"{', '.join(repr(a) for a in ALIASES[key])}); columns: {header}")


def import_edem(path, rolling: str | None = None) -> tuple[CalibratedSet, list]:
    """A ``CalibratedSet`` from an EDEM-style interaction table (CSV with columns Material 1,
    Material 2, CR, CSF, CRF; rows stalk-stalk and stalk-steel). Returns (set, warnings)."""
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError:
        raise UserError(f"{p}: EDEM interaction table not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{p}: cannot read the EDEM interaction table ({exc})") from None
    lines = [(i, ln) for i, ln in enumerate(text.splitlines(), 1)
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise UserError(f"{p}: empty table (expected a header row and the stalk-stalk and "
                        "stalk-steel rows)")
    rows = list(csv.reader([ln for _, ln in lines]))
    header = rows[0]
    low = [h.strip().lower() for h in header]
    try:
        i1, i2 = low.index("material 1"), low.index("material 2")
    except ValueError:
        raise UserError(f"{p}, line {lines[0][0]}: expected columns 'Material 1' and "
                        f"'Material 2'; columns: {header}") from None
    idx = {k: _col(header, k, f"{p}, line {lines[0][0]}") for k in ("cr", "csf", "crf")}
    values = {}
    for (ln, _), row in zip(lines[1:], rows[1:]):
        if len(row) < len(header):
            raise UserError(f"{p}, line {ln}: {len(row)} columns, the header has {len(header)}")
        pair = tuple(sorted(x.strip().lower() for x in (row[i1], row[i2])))
        if pair not in PAIRS:
            if pair == ("steel", "steel"):
                continue
            raise UserError(f"{p}, line {ln}: materials {row[i1]!r}-{row[i2]!r}: expected "
                            "stalk-stalk or stalk-steel")
        for k, i in idx.items():
            name = f"{pair[0]}_{pair[1]}_{k}"
            try:
                v = float(row[i])
            except ValueError:
                raise UserError(f"{p}, line {ln}, column {header[i]!r}: expected a number, "
                                f"got {row[i]!r}") from None
            values[name] = check_value(name, v, f"{p}, line {ln}, column {header[i]!r}")
    miss = [n for n in PARAMETER_NAMES if n not in values]
    if miss:
        raise UserError(f"{p}: no row gives {', '.join(miss)} (rows needed: stalk-stalk, "
                        "stalk-steel)")
    import re
    m = re.search(r"^#\s*rolling_model:\s*(\w+)", text, re.M)
    warns = []
    model = rolling or (m.group(1) if m else None)
    if model is None:
        model = "cdt"
        warns.append(f"{p}: the rolling-friction model is not named; EDEM's standard "
                     "(Type A, kgsim cdt) assumed")
    machine = read_machine_line(text, str(p))
    est, _, damping, w2 = merge_estimates(values, machine, str(p), "edem")
    return CalibratedSet(est, rolling_model=model, rolling_damping=damping,
                         source=str(p)), warns + w2
