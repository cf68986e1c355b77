"""Errors and failure values shared by the whole suite.

``UserError`` is raised for a user's mistake (bad folder, bad column, bad file); the ``kg`` CLI
prints its message and exits with status 2, never a traceback.  ``MeasurementFailure`` is the
falsy value a measurement function returns when a trial cannot be measured (as skimage's
``FailedEstimation``): the caller records the message for that run and carries on.
"""
from __future__ import annotations

from dataclasses import dataclass, field


class UserError(Exception):
    """A problem with the user's input. The message must name the file, row and column."""


@dataclass(frozen=True)
class Problem:
    """One problem found in a lab folder or input table (``kg check`` lists all of them)."""

    file: str
    message: str
    row: int | None = None      # 1-based data row of a CSV (header is row 0), None if file-level
    column: str | None = None

    def __str__(self) -> str:
        where = self.file
        if self.row is not None:
            where += f", row {self.row}"
        if self.column is not None:
            where += f", column '{self.column}'"
        return f"{where}: {self.message}"


@dataclass(frozen=True)
class MeasurementFailure:
    """Falsy result of a measurement that could not be made; ``message`` says why."""

    message: str
    run_id: str | None = None
    details: dict = field(default_factory=dict)

    def __bool__(self) -> bool:  # noqa: D105
        return False

    def __str__(self) -> str:
        return f"{self.run_id}: {self.message}" if self.run_id else self.message
