"""Reading the artifacts of an output folder, tolerantly.

Every reader returns the parsed artifact, or ``None`` when the file is absent; a file that is
present but cannot be read (bad JSON, not a CSV, a required column missing, not a PNG) raises
``ArtifactError`` naming the file and what was wrong, and the section that needed it shows that
message instead of its content. Extra columns and keys are kept and ignored.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd


class ArtifactError(Exception):
    """A file of the output folder exists but cannot be used; the message names it."""

    def __init__(self, rel: str, message: str):
        super().__init__(f"{rel}: {message}")
        self.rel = rel
        self.message = message


# required columns per CSV artifact (the contract in docs/report.md; extra columns are fine)
REQUIRED_COLUMNS: dict[str, tuple[str, ...]] = {
    "measurements.csv": ("run_id", "test"),
    "summary.csv": ("test", "quantity", "mean", "std", "n"),
    "trajectories.csv": ("run_id",),   # bounce-only labs have no x_mm
    "failures.csv": ("run_id", "message"),
    "verification.csv": ("test", "bench", "simulation"),
    "compare.csv": ("test", "quantity", "measured_mean", "predicted"),
    "trends.csv": ("quantity", "statement"),
    "ledger.csv": ("version", "error"),
    "design.csv": (),
    "anova.csv": ("source",),
}


@dataclass
class Artifacts:
    """The output folder ``root``; reads each artifact once and remembers what it looked for."""

    root: Path
    looked_for: set = field(default_factory=set)
    _cache: dict = field(default_factory=dict)

    def path(self, rel: str) -> Path:
        return self.root / rel

    def exists(self, rel: str) -> bool:
        self.looked_for.add(rel)
        return self.path(rel).is_file()

    def csv(self, rel: str, required: tuple[str, ...] | None = None) -> pd.DataFrame | None:
        if rel in self._cache:
            return self._cache[rel]
        if not self.exists(rel):
            return None
        p = self.path(rel)
        try:
            df = pd.read_csv(p)
        except pd.errors.EmptyDataError:
            raise ArtifactError(rel, "the file is empty (expected a CSV with a header row)")
        except (pd.errors.ParserError, UnicodeDecodeError, ValueError) as exc:
            raise ArtifactError(rel, f"not a readable CSV ({str(exc).strip().splitlines()[0]})")
        df.columns = [str(c).strip() for c in df.columns]
        if required is None:
            required = REQUIRED_COLUMNS.get(Path(rel).name, ())
        missing = [c for c in required if c not in df.columns]
        if missing:
            raise ArtifactError(
                rel, f"missing column(s) {', '.join(repr(c) for c in missing)}; "
                     f"found {', '.join(repr(c) for c in df.columns)}")
        self._cache[rel] = df
        return df

    def json(self, rel: str, kind: type = dict):
        if rel in self._cache:
            return self._cache[rel]
        if not self.exists(rel):
            return None
        try:
            data = json.loads(self.path(rel).read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ArtifactError(rel, f"not valid JSON ({exc.msg} at line {exc.lineno}, "
                                     f"column {exc.colno})")
        except UnicodeDecodeError:
            raise ArtifactError(rel, "not a UTF-8 text file (expected JSON)")
        if not isinstance(data, kind):
            raise ArtifactError(rel, f"expected a JSON {'object' if kind is dict else 'list'}, "
                                     f"found {type(data).__name__}")
        self._cache[rel] = data
        return data

    def png(self, rel: str, max_width: int = 720) -> bytes | None:
        """PNG bytes of an image, re-encoded smaller when it is wider than ``max_width``."""
        if not self.exists(rel):
            return None
        import cv2

        raw = self.path(rel).read_bytes()
        img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_UNCHANGED)
        if img is None:
            raise ArtifactError(rel, "not a readable image (expected a PNG)")
        if img.shape[1] <= max_width and raw[:8] == b"\x89PNG\r\n\x1a\n":
            return raw
        if img.shape[1] > max_width:
            h = round(img.shape[0] * max_width / img.shape[1])
            img = cv2.resize(img, (max_width, max(h, 1)), interpolation=cv2.INTER_AREA)
        ok, buf = cv2.imencode(".png", img)
        return buf.tobytes()

    def steps(self) -> list[str]:
        """Names of calibration steps: ``calibration.json``'s ``steps`` order, then any other
        folder under ``steps/``."""
        names: list[str] = []
        cal = None
        try:
            cal = self.json("calibration.json")
        except ArtifactError:
            pass
        if cal is not None:
            for s in cal.get("steps", []) or []:
                name = s.get("name") if isinstance(s, dict) else s
                if isinstance(name, str) and name not in names:
                    names.append(name)
        d = self.root / "steps"
        if d.is_dir():
            for p in sorted(d.iterdir()):
                if p.is_dir() and p.name not in names:
                    names.append(p.name)
        return names
