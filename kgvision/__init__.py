"""kgvision: lab media (high-speed frames, photos) to measurement records."""
# first: numba's cache folder is named by the sources before numba is imported (why: there)
from kgvision import _numba_cache

_numba_cache.configure()
from kgvision.errors import MeasurementFailure, Problem, UserError
from kgvision.records import BounceRecord, PileRecord, SlopeRecord, ThrowRecord


def __getattr__(name):
    # measure_lab / check_lab load OpenCV and SciPy: imported on first use
    if name == "measure_lab":
        from kgvision.lab import measure_lab
        return measure_lab
    if name == "check_lab":
        from kgvision.io import check_lab
        return check_lab
    raise AttributeError(f"module 'kgvision' has no attribute {name!r}")

__all__ = ["UserError", "Problem", "MeasurementFailure", "BounceRecord", "PileRecord",
           "SlopeRecord", "ThrowRecord", "measure_lab", "check_lab"]
