"""The provenance header every exported file starts with.

It names the calibration (``calibration.json``'s sha256 and the parameter set's own digest), lists
every parameter with its unit, uncertainty and 95 % interval, and says which of them the data
did not pin down. The last line, ``kgcal-parameters {json}``, is the same table in a form the
importers read back (``pipelines.export.liggghts.import_liggghts``, ``edem.import_edem``), so an
export -> import round trip keeps the uncertainties.
"""
from __future__ import annotations

import json
import re

from kgvision.errors import UserError

from pipelines.paper import PARAMETER_NAMES

from .calset import DESCRIPTION, CalibratedSet, Estimate

MACHINE_TAG = "kgcal-parameters"


def fmt(x) -> str:
    """Shortest text that reads back as the same float (Python's repr)."""
    return repr(float(x))


def _u(x) -> str:
    return "unknown" if x is None else f"{x:.3g}"


def header_lines(cs: CalibratedSet, target: str, what: str) -> list[str]:
    """Header lines (without the comment marker) for one exported file."""
    src = cs.source.rsplit("/", 1)[-1] if cs.source else "(in memory)"
    lines = [f"kgcal export to {target}: {what}",
             f"calibration: {src} sha256 {cs.sha256 or 'none'}",
             f"parameter set sha256 {cs.digest()} (kept by kg import / kg export round trips)",
             f"rolling-friction model: {cs.rolling_model} (kgsim Params.rolling_model; "
             + {"cdt": "constant directional torque, EDEM type A, LIGGGHTS cdt",
                "epsd": f"elastic-plastic spring-dashpot, EDEM type C, LIGGGHTS epsd, "
                        f"viscous damping eta_r = {fmt(cs.rolling_damping)}",
                "none": "no rolling resistance"}[cs.rolling_model] + ")",
             "units: SI (m, kg, s, Pa); the six coefficients are dimensionless [-]; rolling "
             "friction mu_r: torque = mu_r R* F_n",
             f"{'parameter':<16} {'value':>8} {'unit':>4} {'u (1 sd)':>9} {'95 % interval':>19}"
             f"  pinned by data  meaning"]
    for n in PARAMETER_NAMES:
        e = cs.parameters[n]
        iv = ("unknown" if e.interval is None or None in e.interval
              else f"[{e.interval[0]:.3g}, {e.interval[1]:.3g}]")
        pin = {True: "yes", False: "NO", None: "unknown"}[e.pinned_by_data]
        lines.append(f"{n:<16} {e.value:>8.4g} {'-':>4} {_u(e.uncertainty):>9} {iv:>19}"
                     f"  {pin:<14}  {DESCRIPTION[n]}")
    np_ = cs.not_pinned()
    lines.append("not pinned down by the data (values the data allow, not determine): "
                 + (", ".join(np_) if np_ else "none"))
    if cs.effects:
        lines.append("calibrated with kgsim effects " + ", ".join(sorted(cs.effects))
                     + ": they have no counterpart in this export and are left out")
    machine = {n: cs.parameters[n].to_dict() for n in PARAMETER_NAMES}
    machine["_model"] = {"rolling_model": cs.rolling_model,
                         "rolling_damping": cs.rolling_damping}
    lines.append(MACHINE_TAG + " " + json.dumps(machine, sort_keys=True))
    return lines


def commented(lines: list[str], marker: str = "#") -> str:
    return "".join(f"{marker} {s}\n" if s else f"{marker}\n" for s in lines)


def read_machine_line(text: str, source: str) -> dict | None:
    """The ``kgcal-parameters`` JSON of an exported file, or None if it has none."""
    m = re.search(r"^\W*" + MACHINE_TAG + r" (\{.*\})\s*$", text, re.M)
    if not m:
        return None
    try:
        d = json.loads(m.group(1))
    except json.JSONDecodeError as exc:
        raise UserError(f"{source}: the '{MACHINE_TAG}' line is not valid JSON ({exc})") from None
    if not isinstance(d, dict):
        raise UserError(f"{source}: the '{MACHINE_TAG}' line must hold a JSON object")
    return d


def merge_estimates(values: dict, machine: dict | None, source: str,
                    fmt_name: str) -> tuple[dict, str, float, list]:
    """Estimates from the values read from a foreign file and, where the file carries a
    ``kgcal-parameters`` line whose value agrees exactly, that line's uncertainty and flags.
    Returns (estimates, rolling_model or "", rolling_damping, warnings)."""
    from .calset import _estimate
    out, warns = {}, []
    machine = machine or {}
    for n in PARAMETER_NAMES:
        m = machine.get(n)
        if isinstance(m, dict) and "value" in m and float(m["value"]) == values[n]:
            e = _estimate(n, m, source)
            out[n] = Estimate(values[n], e.uncertainty, e.pinned_by_data, e.interval, e.source)
        else:
            if isinstance(m, dict):
                warns.append(f"{n}: the value {values[n]} differs from the exported "
                             f"{m.get('value')}; its uncertainty is unknown")
            out[n] = Estimate(values[n], None, None, None, f"import:{fmt_name}")
    model = machine.get("_model") if isinstance(machine.get("_model"), dict) else {}
    return out, str(model.get("rolling_model", "")), float(model.get("rolling_damping", 0.3)), warns
