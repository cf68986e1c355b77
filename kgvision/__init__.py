"""kgvision: lab media (high-speed frames, photos) to measurement records."""
from kgvision.errors import MeasurementFailure, Problem, UserError
from kgvision.records import BounceRecord, PileRecord, SlopeRecord, ThrowRecord

__all__ = ["UserError", "Problem", "MeasurementFailure", "BounceRecord", "PileRecord",
           "SlopeRecord", "ThrowRecord"]
