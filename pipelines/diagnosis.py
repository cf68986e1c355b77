"""Which physical effect the model is missing (``kg diagnose``): ``diagnose_folder(lab, params, out)``.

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

# baseline parameters re-fitted per bounce surface present: (low, high)
RESTITUTION = {"steel": "stalk_steel_cr", "stalk": "stalk_stalk_cr"}
CR_BOUNDS = (0.2, 1.0)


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


def diagnose_folder(lab, params, out, *, effect_files=(), air_grids=(), candidates=None,
                    alpha: float = 0.01, report: bool = True, progress=None):
    """Rank the candidate effects that would explain where the calibration file ``params``
    misses the lab folder ``lab``.

    Measures the lab into ``out`` (or reuses ``out/measurements.csv``), re-fits the baseline,
    fits each candidate of ``pipelines.effects_library`` (``candidates``: only these names;
    ``effect_files``: Python files with user effects, which become candidates;
    ``air_grids``: CFD flow fields, candidate ``air_grid``) and writes
    ``out/diagnosis.json``, ``out/diagnosis_baseline.csv`` and, with ``report``,
    ``out/report.html``. ``progress(text)`` is called as each candidate is fitted.

    Returns ``(Diagnosis, model, report_path)``: ``.verdict``, ``.ranked`` (effect,
    parameters, error before and after, delta BIC, p value), the model (``.excluded``: runs
    left out) and the report's path (None without ``report``)."""
    from kgvision.errors import UserError

    from pipelines.compare import compare
    from pipelines.effects_library import candidates as library_candidates
    from pipelines.models import load_calibration, measure_or_reuse

    out = Path(out)
    names = list(candidates) if candidates else None
    extra = load_user_effects(effect_files)
    extra.update(load_air_grids(air_grids))
    base, effects, values = load_calibration(params)
    if not 0 < alpha < 1:
        raise UserError(f"--alpha: expected a level in (0, 1), got {alpha}")
    library_candidates(names, None, extra)        # unknown names: fail before measuring
    table, traj = measure_or_reuse(lab, out)
    d, observed, model, free = run_diagnosis(table, traj, base, candidate_names=names,
                                             extra=extra, alpha=alpha, progress=progress)
    out.mkdir(parents=True, exist_ok=True)
    doc = d.to_json()
    doc["lab"] = str(Path(lab))
    doc["calibration"] = {"parameters": values, "effects": effects}
    doc["tests"] = sorted(observed["test"].unique())
    doc["excluded_runs"] = [{"run_id": r, "flags": f} for r, f in model.excluded]
    # throws with a collision in flight: replayed from the free flight after it, no distance
    doc["throws_cut_at_collision"] = [{"run_id": r, "replayed_from_t_s": t}
                                      for r, t in getattr(model, "cut", {}).items()]
    (out / "diagnosis.json").write_text(json.dumps(_clean(doc), indent=2))
    base_t = compare(observed, model(d.baseline["params"], None, {})).table
    base_t.to_csv(out / "diagnosis_baseline.csv", index=False)
    rep = None
    if report:
        from pipelines.report import write_report
        rep = write_report(out)
    return d, model, rep


def ranking_lines(d, model, report=None) -> list[str]:
    """What ``kg diagnose`` prints: the runs left out, the verdict, the ranked candidates
    (parameters, error before and after, delta BIC, p value) and the report's path."""
    lines = [f"  left out {rid}: the vision marks its e unreliable ({fl})"
             for rid, fl in model.excluded]
    lines.append(f"status: {d.status}")
    lines.append(d.verdict)
    for i, r in enumerate(d.ranked, 1):
        ps = ", ".join(f"{k}={v:.4g}" for k, v in r["parameters"].items())
        lines.append(f"  {i}. {r['effect']:<26} {ps:<22} error {100 * r['error_before']:.2f} % "
                     f"-> {100 * r['error_after']:.2f} %  dBIC {r['delta_bic']:+.1f}  "
                     f"p {'< 1e-16' if r['p_value'] < 1e-16 else format(r['p_value'], '.2g')}")
    if report:
        lines.append(f"report: {report}")
    return lines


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
