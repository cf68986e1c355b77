"""``kg diagnose LAB --params calibration.json -o OUT``: which physical effect is missing.

Measures the lab folder (or reuses OUT/measurements.csv), re-fits the baseline's own
parameters on the tests present (the restitution of each bounce surface present; throws are
replayed from their measured launch states, so they need none), then switches on each
candidate effect of ``pipelines.effects_library`` (plus ``--effects FILE`` user effects) that
can change a test present, re-fits it with the baseline, and ranks them
(``pipelines.diagnose``). Writes OUT/diagnosis.json, OUT/diagnosis_baseline.csv (the compare
table of the re-fitted baseline) and the report.
"""
from __future__ import annotations

import json
from pathlib import Path

HELP = "find the physical effect the model is missing (ranked candidates, BIC, LR test)"
EXAMPLE = """\
kg diagnose sample_media/hidden_1 --params calibration.json -o out/drag
kg diagnose LAB --params calibration.json -o OUT --candidates quadratic_drag,linear_drag
kg diagnose LAB --params calibration.json -o OUT --effects my_effect.py"""

# baseline parameters re-fitted per bounce surface present: (low, high)
RESTITUTION = {"steel": "stalk_steel_cr", "stalk": "stalk_stalk_cr"}
CR_BOUNDS = (0.2, 1.0)


def add_arguments(p) -> None:
    p.add_argument("lab", metavar="LAB", help="lab folder (runs.csv + media); any subset of tests")
    p.add_argument("--params", required=True, metavar="FILE",
                   help="calibration.json: {\"parameters\": {name: {\"value\": x}}, "
                        "\"effects\": {name: {param: value}}} or a flat {name: value}")
    p.add_argument("-o", "--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--effects", action="append", default=[], metavar="FILE",
                   help="a Python file with a user effect (EFFECT = kgsim.effects.Effect(...)); "
                        "it becomes a candidate too (repeatable)")
    p.add_argument("--air-grid", action="append", default=[], metavar="CSV",
                   help="an air-flow field exported from CFD on a regular x-z grid (columns x, z,"
                        " u, w in m and m/s, origin at the outlet): adds the candidate "
                        "'air_grid' (drag relative to that flow, its scale fitted)")
    p.add_argument("--candidates", default=None, metavar="A,B",
                   help="only these candidates (default: the whole library)")
    p.add_argument("--alpha", type=float, default=0.01,
                   help="level of the likelihood-ratio test an effect must pass (default 0.01)")
    p.add_argument("--no-report", action="store_true", help="do not write OUT/report.html")


def load_user_effects(files) -> dict:
    """Load ``--effects`` files; returns {name: LibraryEntry} for them."""
    from kgsim.effects import get, load_effects_file

    from pipelines.effects_library import user_candidate

    extra = {}
    for f in files:
        for name in load_effects_file(f):
            extra[name] = user_candidate(get(name))
    return extra


def load_air_grids(files) -> dict:
    """Register ``--air-grid`` CFD exports as candidates (``air_grid``, ``air_grid_2``, ...)."""
    from kgsim.effects.air_grid import load_air_grid

    from pipelines.effects_library import LibraryEntry

    extra = {}
    for i, f in enumerate(files):
        name = load_air_grid(f, name="air_grid" if i == 0 else f"air_grid_{i + 1}")
        extra[name] = LibraryEntry(
            name, {"scale": (1.0, 0.0, 5.0)}, {"dx0": 0.0, "dz0": 0.0, "cd": 1.0}, ("throw",),
            (), f"air flow imported from {f} (one-way CFD-DEM coupling) with drag relative to "
                "it; the flow's scale fitted")
    return extra


def run_diagnosis(table, traj, base, *, candidate_names=None, extra=None, alpha=0.01,
                  progress=None):
    """The diagnosis of measured tables against the calibrated ``base`` Params.

    Returns ``(Diagnosis, observed, model, free)``."""
    from kgvision.errors import UserError

    from pipelines.diagnose import diagnose
    from pipelines.effects_library import candidates, fixed_params
    from pipelines.models import lab_model

    observed, model = lab_model((table, traj), base, fixed_effect_params=fixed_params(extra))
    if observed.empty:
        raise UserError("the lab folder has no throw or bounce run that could be measured; "
                        "kg diagnose works on throws (trajectories) and bounces (e per height)")
    tests = sorted(observed["test"].unique())
    free = {}
    for c in model.bounce:
        name = RESTITUTION[c.surface]
        free[name] = (getattr(base, name), *CR_BOUNDS)
    on = {n for n, _ in base.effect_settings()}
    cands = [c for c in candidates(candidate_names, tests, extra) if c.name not in on]
    base_params = {k: v[0] for k, v in free.items()}
    d = diagnose(observed, model, base_params, free, cands, alpha=alpha, progress=progress)
    return d, observed, model, free


def run(args) -> int:
    from kgvision.errors import UserError

    from pipelines.models import load_calibration, measure_or_reuse

    out = Path(args.out)
    names = None
    if args.candidates:
        names = [s.strip() for s in args.candidates.split(",") if s.strip()]
    extra = load_user_effects(args.effects)
    extra.update(load_air_grids(args.air_grid))
    base, effects, values = load_calibration(args.params)
    if not 0 < args.alpha < 1:
        raise UserError(f"--alpha: expected a level in (0, 1), got {args.alpha}")
    from pipelines.effects_library import candidates
    candidates(names, None, extra)                # unknown names: fail before measuring
    table, traj = measure_or_reuse(args.lab, out)
    d, observed, model, free = run_diagnosis(table, traj, base, candidate_names=names,
                                             extra=extra, alpha=args.alpha,
                                             progress=lambda s: print("  " + s, flush=True))
    for rid, fl in model.excluded:
        print(f"  left out {rid}: the vision marks its e unreliable ({fl})")
    out.mkdir(parents=True, exist_ok=True)
    doc = d.to_json()
    doc["lab"] = str(Path(args.lab))
    doc["calibration"] = {"parameters": values, "effects": effects}
    doc["tests"] = sorted(observed["test"].unique())
    doc["excluded_runs"] = [{"run_id": r, "flags": f} for r, f in model.excluded]
    (out / "diagnosis.json").write_text(json.dumps(_clean(doc), indent=2))
    from pipelines.compare import compare
    base_t = compare(observed, model(d.baseline["params"], None, {})).table
    base_t.to_csv(out / "diagnosis_baseline.csv", index=False)
    print(f"status: {d.status}")
    print(d.verdict)
    for i, r in enumerate(d.ranked, 1):
        ps = ", ".join(f"{k}={v:.4g}" for k, v in r["parameters"].items())
        print(f"  {i}. {r['effect']:<26} {ps:<22} error {100 * r['error_before']:.2f} % -> "
              f"{100 * r['error_after']:.2f} %  dBIC {r['delta_bic']:+.1f}  "
              f"p {'< 1e-16' if r['p_value'] < 1e-16 else format(r['p_value'], '.2g')}")
    if not args.no_report:
        from pipelines.report import write_report
        print(f"report: {write_report(out)}")
    return 0


def _clean(o):
    """JSON-safe: NaN/inf -> null, numpy scalars -> Python."""
    import math

    import numpy as np
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    return o
