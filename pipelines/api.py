"""The Python API: one function per job, the same ones the ``kg`` commands call.

    from pipelines import api

    res = api.measure("sample_media/dem", "out/m")              # kg measure
    cal, info = api.calibrate("sample_media/dem", "out/c", quick=True)   # kg calibrate
    cmp = api.compare(LAB, "out/c/calibration.json", "out/c")   # kg compare
    diag, model, report = api.diagnose(LAB, "out/c/calibration.json", "out/c")  # kg diagnose
    rep = api.report("out/c")                                   # kg report
    api.demo("out/demo", tiny=True)                             # kg demo --tiny

Each writes into its output folder what the command writes (docs/report.md lists the files)
and returns the objects it made, so a notebook can look at them without reading the files
back. A user's mistake raises ``kgvision.errors.UserError`` with the file, row or column.
"""
from __future__ import annotations

from pathlib import Path

__all__ = ["measure", "calibrate", "compare", "diagnose", "report", "demo"]


def measure(lab, out=None, *, overlays: bool = True, progress: bool = False):
    """Measure every run of the lab folder ``lab`` (``kg measure``).

    With ``out``, also writes ``measurements.csv``, ``trajectories.csv``, ``summary.csv``,
    ``failures.csv`` and (``overlays``) ``overlays/<run_id>.png`` there. Returns
    ``kgvision.lab.MeasureResult``: ``.records``, ``.failures`` (with the reason of each),
    ``.table()``, ``.trajectories()``, ``.summary()`` (pandas DataFrames)."""
    from kgvision.lab import measure_lab, write_measurements

    if out is None:
        return measure_lab(lab, progress=progress)
    return write_measurements(lab, out, overlays=overlays, progress=progress)


def calibrate(lab, out, *, effects=(), effect_files=(), **options):
    """Calibrate the six contact parameters from ``lab`` into ``out`` (``kg calibrate``).

    ``effects``: kgsim effects switched on in every run, as ``"NAME[:k=v,...]"`` text or
    ``(name, {param: value})`` pairs; ``effect_files``: Python files defining user effects.
    ``options`` are those of ``pipelines.calibration.calibrate_lab`` (``quick``,
    ``scheduler``, ``campaign``, ``workers``, ``measurements``, ``simulator``,
    ``bounce_orientation``, ``calibrators``, ``progress``, ``report``, ``confirm``).
    Returns ``(CalibrationResult, info)``; ``pipelines.calibration.result_text`` formats
    them as the command prints them."""
    from pipelines.calibration import calibrate_lab, parse_effects

    text = [e for e in effects if isinstance(e, str)]
    pairs = tuple((n, dict(v)) for n, v in (e for e in effects if not isinstance(e, str)))
    eff = parse_effects(text, effect_files) + pairs
    return calibrate_lab(lab, out, effects=eff, **options)


def compare(lab, params, out, **options):
    """The model of the calibration file ``params`` against the lab folder ``lab``
    (``kg compare``); ``options`` of ``pipelines.comparison.compare_folder`` (``effect_files``,
    ``ledger``, ``label``, ``alpha``, ``report``). Returns its ``CompareOutcome``
    (``.result.table``: measured, predicted, z and flag per observable)."""
    from pipelines.comparison import compare_folder

    return compare_folder(lab, params, out, **options)


def diagnose(lab, params, out, **options):
    """Which physical effect the model of ``params`` is missing on ``lab`` (``kg diagnose``);
    ``options`` of ``pipelines.diagnosis.diagnose_folder`` (``effect_files``, ``air_grids``,
    ``candidates``, ``alpha``, ``report``, ``progress``). Returns ``(Diagnosis, model,
    report_path)``; ``Diagnosis.ranked`` lists the candidates, best first."""
    from pipelines.diagnosis import diagnose_folder

    return diagnose_folder(lab, params, out, **options)


def report(out, *, example: bool = False):
    """Write ``out/report.html`` and ``out/report_tables/*.csv`` from what the other jobs left in
    ``out`` (``kg report``); ``example`` first fills ``out`` with an example set of artifacts.
    Returns the ``pipelines.report.Report`` (``.out_dir``, ``.sections`` with each one's
    status, ``.missing_sections``, ``.tables``)."""
    from kgvision.errors import UserError

    from pipelines.report import build_report, save_report

    out = Path(out)
    if example:
        from pipelines.report.example import write_example_out
        write_example_out(out)
    if not out.is_dir():
        raise UserError(f"{out}: no such folder (expected the output folder of kg measure, "
                        "calibrate, compare or diagnose)")
    rep = build_report(out)
    save_report(rep)
    return rep


def demo(out, **options):
    """The whole job on the embedded sample lab (``kg demo``); ``options`` of
    ``pipelines.demo.run_demo`` (``lab``, ``tiny``, ``simulator``, ``workers``,
    ``progress``). Returns the report's path."""
    from pipelines.demo import run_demo

    return run_demo(out, **options)
