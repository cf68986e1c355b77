"""The report's sections, in report order, one module each (``<name>.<name>(ctx) -> html``;
``_common`` holds what they share: the context, the condition labels, the figure helper).

A section raises ``Missing`` when none of its artifacts is in the folder, and lets
``ArtifactError`` through when one is there but unreadable; ``_report`` turns both into a
plain message in place of the section.
"""
from . import (bench, calibration, comparison, diagnosis, lab_summary, parameters, provenance,
               verification)
from ._common import Ctx, Missing

SECTIONS = (
    ("lab", "Lab folder summary", lab_summary.lab_summary),
    ("bench", "Bench tests: detections and measured values", bench.bench),
    ("calibration", "Calibration steps", calibration.calibration),
    ("verification", "Verification: bench against simulation", verification.verification),
    ("parameters", "Calibrated parameters", parameters.parameters),
    ("comparison", "Model against measurement", comparison.comparison),
    ("diagnosis", "Diagnosis: the missing effect", diagnosis.diagnosis),
    ("provenance", "Provenance", provenance.provenance),
)

__all__ = ["SECTIONS", "Ctx", "Missing"]
