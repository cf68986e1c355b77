"""What the report's sections share: the context a section gets (``Ctx``), ``Missing``, the
condition labels and the figure helper (``_png``: a matplotlib figure as an embedded PNG)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import pandas as pd

from kgvision.records import TESTS, TRUTH_COLUMNS

from .. import _figures as F
from .._artifacts import ArtifactError, Artifacts
from .._html import Doc, esc, fig_to_png, figure, note


# conditions that define a group of repeats, per test (as pipelines.compare.CONDITION_COLUMNS)
CONDITIONS = {
    "bounce": ["surface", "release_height_mm"],
    "slope": ["orientation"],
    "pile": [],
    "throw": ["rpm"],
    "roll": ["surface"],
}


ALL_CONDITIONS = ["surface", "release_height_mm", "orientation", "rpm"]


VALUE_COLUMNS = list(dict.fromkeys(c for cols in TRUTH_COLUMNS.values() for c in cols))


TEST_TITLES = {"bounce": "Bounce (restitution)", "slope": "Slope (static friction)",
               "pile": "Stacking (pile angle)", "throw": "Throwing",
               "roll": "Rolling onset (rolling friction)"}


# CSVs whose having no rows is a result, not a defect (kg measure writes failures.csv always)
EMPTY_OK = ("failures.csv", "trends.csv")


class Missing(Exception):
    """None of a section's artifacts is in the folder; ``files`` says which were looked for."""

    def __init__(self, files, producer: str = ""):
        super().__init__(", ".join(files))
        self.files = list(files)
        self.producer = producer


@dataclass
class Ctx:
    art: Artifacts
    doc: Doc
    sub: list = field(default_factory=list)      # (anchor, title) of the current section
    absent: list = field(default_factory=list)   # artifacts a present section did without
    problems: list = field(default_factory=list)  # ArtifactError messages met inside a section

    def h3(self, anchor: str, title: str) -> str:
        self.sub.append((anchor, title))
        return f'<h3 id="{esc(anchor)}">{esc(title)}</h3>'

    def soft(self, fn, *a, **kw):
        """Run a reader; a corrupt file becomes a visible message, not a lost section. A CSV
        with no rows is one too, except where none is a finding (no failures, no trends)."""
        try:
            v = fn(*a, **kw)
            if isinstance(v, pd.DataFrame) and not len(v) and a[0] not in EMPTY_OK:
                self.problems.append(f"{a[0]}: no rows (only a header)")
                return None, note(f"<code>{esc(a[0])}</code> has a header but no rows.", "error")
            return v, ""
        except ArtifactError as exc:
            self.problems.append(str(exc))
            return None, note(f"Could not read <code>{esc(exc.rel)}</code>: {esc(exc.message)}",
                              "error")


def cond_label(row, cols) -> str:
    parts = []
    for c in cols:
        v = row.get(c)
        if v is None or (isinstance(v, float) and math.isnan(v)) or v == "":
            continue
        parts.append(f"{c}={F._num(v)}")
    return ";".join(parts) if parts else "all"


def parse_condition(key) -> dict:
    out: dict = {}
    if not isinstance(key, str) or key.strip() in ("", "all"):
        return out
    for part in key.replace(",", ";").split(";"):
        k, eq, v = part.strip().partition("=")
        if not eq:
            continue
        try:
            out[k.strip()] = float(v)
        except ValueError:
            out[k.strip()] = v.strip()
    return out


def _flagged(s: pd.Series) -> pd.Series:
    return s.map(F._truthy).astype(bool) if s is not None else None


def _lab(m: pd.DataFrame) -> pd.DataFrame:
    if "source" in m.columns and (m["source"].astype(str) == "lab").any():
        return m[m["source"].astype(str) == "lab"]
    return m


def _png(ctx: Ctx, fig, caption: str) -> str:
    return figure(fig_to_png(fig), caption)


# ================================================================ 3. calibration steps
def _pick(d: dict, *keys, default=None):
    for src in (d, d.get("inversion") if isinstance(d.get("inversion"), dict) else {}):
        for k in keys:
            if k in src and src[k] is not None:
                return src[k]
    return default


def _float(v):
    try:
        f = float(v)
        return f if math.isfinite(f) else None
    except (TypeError, ValueError):
        return None

def _tests_in(s: pd.Series) -> list[str]:
    present = list(dict.fromkeys(s.dropna().astype(str)))
    return [t for t in TESTS if t in present] + [t for t in present if t not in TESTS]
