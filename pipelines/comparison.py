"""The model beside the measurement (``kg compare``): ``compare_folder(lab, params, out)``.

Measures the lab folder (or reuses OUT/measurements.csv written from the same folder), predicts
every measured observable with the model (``pipelines.models.LabModel``: throws replayed from
their measured launch states, bounces through the DEM impact at each surface and release
height, with the effects of the calibration file switched on), and writes

* OUT/compare.csv: test, condition, quantity, measured_mean, measured_u, predicted,
  predicted_u, error, rel_error, z, flag (|z| above the two-sided critical value);
* OUT/trends.csv: residuals regressed on each condition (statsmodels WLS) with statements;
* OUT/figures/: parity plot, residuals against each condition, throw trajectory overlays
  (measured points against the model's flight from the same measured launch state, the gap
  shaded), bounce height-time series;
* the ledger (OUT/ledger.csv, or ``--ledger FILE``): this model version's errors per test and
  condition, beside every earlier version compared against the lab;
* OUT/report.html (``pipelines.report``).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import pandas as pd


def compare_lab(table, traj, base, *, alpha=0.01):
    """(CompareResult, observed, model, predictions) of measured tables against ``base``."""
    from kgvision.errors import UserError

    from pipelines.compare import compare
    from pipelines.effects_library import fixed_params
    from pipelines.models import lab_model

    observed, model = lab_model((table, traj), base, fixed_effect_params=fixed_params())
    if observed.empty:
        raise UserError("the lab folder has no throw or bounce run that could be measured; "
                        "kg compare predicts throws (trajectories) and bounces (e per height)")
    pred = model({}, None, {})
    return compare(observed, pred, alpha=alpha), observed, model, pred


@dataclass
class CompareOutcome:
    """What ``compare_folder`` made: the comparison (``.table``: one row per observable with
    measured, predicted, z and flag; ``.trends``), the model (``.excluded``: runs left out), the
    ledger after this version, this version's ledger rows and the report's path."""

    result: object
    model: object
    ledger: pd.DataFrame
    rows: pd.DataFrame
    report: Path | None


def compare_folder(lab, params, out, *, effect_files=(), ledger=None, label=None,
                   alpha: float = 0.01, report: bool = True) -> CompareOutcome:
    """Compare the model of the calibration file ``params`` with the lab folder ``lab``.

    Measures the lab into ``out`` (or reuses ``out/measurements.csv`` from the same folder),
    predicts every measured observable, writes ``out/compare.csv``, ``out/trends.csv``,
    ``out/figures/``, appends to the ledger (``ledger`` or ``out/ledger.csv``) and, with
    ``report``, writes ``out/report.html``. ``effect_files``: Python files with user effects
    the calibration file switches on; ``alpha``: level of the two-sided flag."""
    import shutil

    from kgvision.errors import UserError

    from pipelines import ledger as L
    from pipelines.comparison_figures import ledger_plot, write_figures
    from pipelines.diagnosis import load_user_effects
    from pipelines.models import load_calibration, measure_or_reuse

    if not 0 < alpha < 1:
        raise UserError(f"--alpha: expected a level in (0, 1), got {alpha}")
    out = Path(out)
    load_user_effects(effect_files)
    base, effects, values = load_calibration(params)
    table, traj = measure_or_reuse(lab, out)
    res, observed, model, pred = compare_lab(table, traj, base, alpha=alpha)
    out.mkdir(parents=True, exist_ok=True)
    res.table.to_csv(out / "compare.csv", index=False)
    res.trends.to_csv(out / "trends.csv", index=False)
    figs = out / "figures"
    if figs.exists():
        shutil.rmtree(figs)
    write_figures(figs, res, model, traj)
    rows = L.rows_for(res.table, values, effects, lab=str(Path(lab)), label=label)
    led = L.append(Path(ledger) if ledger else out / "ledger.csv", rows)
    if ledger:                         # the report reads OUT/ledger.csv
        led.to_csv(out / "ledger.csv", index=False)
    ledger_plot(led, figs / "ledger.png")
    rep = None
    if report:
        from pipelines.report import write_report
        rep = write_report(out)
    return CompareOutcome(res, model, led, rows, rep)


def summary_lines(c: CompareOutcome, alpha: float) -> list[str]:
    """What ``kg compare`` prints: the runs left out, the count of flagged observables, the
    significant trends, the ledger's summary and the report's path."""
    from pipelines.ledger import summary

    lines = [f"  left out {rid}: the vision marks its e unreliable ({fl})"
             for rid, fl in c.model.excluded]
    t = c.result.table
    lines.append(f"{len(t)} observables, {int(t['flag'].sum())} flagged "
                 f"(|z| > critical value at alpha = {alpha}); version "
                 f"{c.rows['version'].iloc[0]}")
    tr = c.result.trends
    if not tr.empty and {"significant", "statement"} <= set(tr.columns):
        lines += ["  " + s for s in tr[tr["significant"].astype(bool)]["statement"].head(6)]
    lines.append(summary(c.ledger).to_string(index=False))
    if c.report:
        lines.append(f"report: {c.report}")
    return lines
