"""The calibration report: one self-contained, printable ``OUT/report.html``.

``write_report(out_dir)`` reads whatever artifacts ``kg measure``, ``kg calibrate``,
``kg compare`` and ``kg diagnose`` left in ``out_dir`` (the contract is ``docs/report.md``),
renders every section it can, says which are missing, and writes the report's tables as CSV in
``out_dir/report_tables/``. ``pipelines.report.example`` writes a plausible example folder.
"""
from ._artifacts import ArtifactError, Artifacts
from ._report import Report, SectionResult, build_report, save_report, write_report
from .sections import SECTIONS

__all__ = ["write_report", "build_report", "save_report", "Report", "SectionResult", "Artifacts",
           "ArtifactError", "SECTIONS"]
