"""runs.csv: read and validate a lab folder's manifest (contract: docs/lab_format.md)."""
from __future__ import annotations

import csv
import difflib
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

from kgvision.errors import Problem, UserError
from kgvision.records import TESTS

MANIFEST = "runs.csv"
REQUIRED = ("run_id", "test", "media")
# per-test columns of the contract; numeric ones are parsed to float
NUMERIC = ("fps", "grid_mm", "release_height_mm", "angle_deg", "rpm", "mm_per_px",
           "outlet_x_px", "outlet_y_px", "floor_y_px", "scale_x1_px", "scale_y1_px",
           "scale_x2_px", "scale_y2_px", "scale_mm", "camera_distance_mm", "grid_offset_mm",
           "funnel_fps")
# a pile run's optional video of the funnel's outlet (kgvision.measure.funnel)
FUNNEL_MEDIA = "funnel_media"
TEXT_CHOICES = {
    "surface": ("steel", "stalk"),
    "orientation": ("transverse", "longitudinal", "oblique"),
}
# columns a test cannot be measured without (blank allowed where the contract says so)
NEEDED = {
    # bounce: the scale from mm_per_px, a scale bar, grid_mm or else gravity (e needs none)
    "bounce": (),
    "slope": (),
    "pile": (),
    "throw": ("mm_per_px", "outlet_x_px", "outlet_y_px", "floor_y_px"),
    # roll: on which surface the free stalk rolls (its onset measures a different friction)
    "roll": ("surface",),
}
SCALE_BAR = ("scale_x1_px", "scale_y1_px", "scale_x2_px", "scale_y2_px", "scale_mm")
PARALLAX = ("camera_distance_mm", "grid_offset_mm")
IMAGE_EXT = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")


@dataclass(frozen=True)
class Run:
    """One row of runs.csv, validated. ``values`` holds every column (numbers parsed)."""

    run_id: str
    test: str
    media: Path                 # absolute path
    row: int                    # 1-based data row in runs.csv
    values: dict = field(default_factory=dict)

    def num(self, name: str) -> float:
        """A numeric column, NaN when blank or absent."""
        v = self.values.get(name)
        return float(v) if isinstance(v, (int, float)) else math.nan

    def conditions(self) -> dict:
        """Every column except run_id, test and media: conditions passed through to records."""
        return {k: v for k, v in self.values.items() if k not in REQUIRED}


def _parse_number(text: str) -> float | None:
    try:
        v = float(text)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def _scan(lab: Path) -> tuple[list[Run], list[Problem]]:
    problems: list[Problem] = []
    path = lab / MANIFEST
    fname = str(path)
    if not lab.is_dir():
        return [], [Problem(str(lab), "lab folder not found (expected a folder holding runs.csv)")]
    if not path.is_file():
        return [], [Problem(fname, "manifest not found: a lab folder needs runs.csv "
                                   "with columns run_id,test,media")]
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            rows = list(csv.reader(fh))
    except (UnicodeDecodeError, csv.Error) as exc:
        return [], [Problem(fname, f"cannot read as UTF-8 CSV ({exc})")]
    if not rows or not any(c.strip() for c in rows[0]):
        return [], [Problem(fname, "empty file: expected a header row run_id,test,media,...")]
    header = [c.strip() for c in rows[0]]
    for col in REQUIRED:
        if col not in header:
            problems.append(Problem(fname, f"required column missing (have: {', '.join(header)})",
                                    column=col))
    seen: dict[str, int] = {}
    for i, name in enumerate(header):
        if not name:
            problems.append(Problem(fname, f"header cell {i + 1} is empty"))
        elif name in seen:
            problems.append(Problem(fname, "column appears twice in the header", column=name))
        seen.setdefault(name, i)
    known = set(REQUIRED) | set(NUMERIC) | set(TEXT_CHOICES) | {FUNNEL_MEDIA}
    for name in header:
        if name and name not in known:
            close = difflib.get_close_matches(name, sorted(known), n=1, cutoff=0.8)
            if close:  # an extra column is passed through, a misspelt one would be lost
                problems.append(Problem(fname, f"unknown column '{name}': did you mean "
                                               f"'{close[0]}'?", column=name))
    if any(col not in header for col in REQUIRED):
        return [], problems

    runs: list[Run] = []
    ids: dict[str, int] = {}
    for r, cells in enumerate(rows[1:], start=1):
        if not any(c.strip() for c in cells):
            continue  # blank line
        if len(cells) > len(header) and any(c.strip() for c in cells[len(header):]):
            problems.append(Problem(fname, f"{len(cells)} cells but the header has "
                                           f"{len(header)} columns", row=r))
        cells = [c.strip() for c in cells] + [""] * (len(header) - len(cells))
        raw = {name: cells[seen[name]] for name in seen}
        run_id, test, media = raw["run_id"], raw["test"], raw["media"]
        ok = True
        if not run_id:
            problems.append(Problem(fname, "run_id is blank", row=r, column="run_id"))
            ok = False
        elif run_id in ids:
            problems.append(Problem(fname, f"duplicate run_id '{run_id}' (first on row "
                                           f"{ids[run_id]})", row=r, column="run_id"))
            ok = False
        else:
            ids[run_id] = r
        if test not in TESTS:
            problems.append(Problem(fname, f"unknown test '{test}' (expected one of "
                                           f"{', '.join(TESTS)})", row=r, column="test"))
            ok = False
        values: dict = {}
        for name, text in raw.items():
            if name in NUMERIC:
                if text == "":
                    continue
                v = _parse_number(text)
                if v is None:
                    problems.append(Problem(fname, f"'{text}' is not a number", row=r,
                                            column=name))
                    ok = False
                    continue
                if name in ("fps", "grid_mm", "mm_per_px", "scale_mm",
                            "camera_distance_mm", "funnel_fps") and v <= 0:
                    problems.append(Problem(fname, f"{v:g} must be positive", row=r, column=name))
                    ok = False
                    continue
                values[name] = v
            elif name in TEXT_CHOICES and text and test in ("bounce", "slope", "roll"):
                if text not in TEXT_CHOICES[name]:
                    problems.append(Problem(fname, f"unknown {name} '{text}' (expected one of "
                                                   f"{', '.join(TEXT_CHOICES[name])})",
                                            row=r, column=name))
                    ok = False
                values[name] = text
            else:
                values[name] = text
        # a scale bar is its two points and its length, all or none; a parallax correction
        # needs both distances (docs/lab_format.md)
        bar = [c for c in SCALE_BAR if c in header]
        given = [c for c in bar if raw.get(c, "") != ""]
        if given and len(given) < len(SCALE_BAR):
            missing = [c for c in SCALE_BAR if c not in given]
            problems.append(Problem(fname, "a scale bar needs all of "
                                           f"{', '.join(SCALE_BAR)}; blank or missing: "
                                           f"{', '.join(missing)}", row=r, column=missing[0]))
            ok = False
        par = [c for c in PARALLAX if raw.get(c, "") != ""]
        if len(par) == 1:
            other = [c for c in PARALLAX if c not in par][0]
            problems.append(Problem(fname, f"{par[0]} given without {other} (the parallax "
                                           "correction needs both)", row=r, column=other))
            ok = False
        if test in NEEDED:
            for col in NEEDED[test]:
                if col not in header:
                    problems.append(Problem(fname, f"column needed by {test} runs is missing",
                                            row=r, column=col))
                    ok = False
                elif raw[col] == "":
                    problems.append(Problem(fname, f"blank, but a {test} run needs it",
                                            row=r, column=col))
                    ok = False
        fm = raw.get(FUNNEL_MEDIA, "")
        if fm and test != "pile":
            problems.append(Problem(fname, f"{FUNNEL_MEDIA} given for a {test} run (only a "
                                           "pile run has a funnel)", row=r,
                                    column=FUNNEL_MEDIA))
            ok = False
        elif fm:
            from kgvision.io._media import probe_media
            fpath = lab / fm
            fmsg, finfo = probe_media(fpath) if fpath.exists() else (
                f"funnel video not found: {fpath}", None)
            if fmsg:
                problems.append(Problem(fname, fmsg, row=r, column=FUNNEL_MEDIA))
                ok = False
            elif finfo.kind == "image":
                problems.append(Problem(fname, f"{FUNNEL_MEDIA} must be a video or frame "
                                               f"folder of the outlet, got a single image {fm}",
                                        row=r, column=FUNNEL_MEDIA))
                ok = False
            elif not math.isfinite(finfo.fps or math.nan) and "funnel_fps" not in values:
                problems.append(Problem(fname, f"funnel_fps is required: {fm} has no frame "
                                               "rate in it", row=r, column="funnel_fps"))
                ok = False
        mpath = (lab / media) if media else lab
        if not media:
            problems.append(Problem(fname, "media is blank", row=r, column="media"))
            ok = False
        elif not mpath.exists():
            problems.append(Problem(fname, f"media not found: {mpath}", row=r, column="media"))
            ok = False
        else:
            from kgvision.io._media import probe_media
            msg, info = probe_media(mpath)
            if msg:
                problems.append(Problem(fname, msg, row=r, column="media"))
                ok = False
            elif (info.kind == "folder" and "fps" not in values and
                  (test in ("bounce", "throw", "roll") or
                   (test == "slope" and "angle_deg" not in values))):
                problems.append(Problem(fname, f"fps is required: media {media} is a frame "
                                               "folder (no frame rate in it)", row=r,
                                        column="fps"))
                ok = False
            elif test == "roll" and info.kind == "image":
                problems.append(Problem(fname, "a roll run needs a video (or frame folder) of "
                                               f"the tilting plate, got a single image {media}",
                                        row=r, column="media"))
                ok = False
            elif test == "roll" and "angle_deg" in values:
                problems.append(Problem(fname, "angle_deg given for a roll run: its onset is "
                                               "measured from the video (leave it blank or "
                                               "drop the column)", row=r, column="angle_deg"))
                ok = False
            elif test == "bounce" and info.kind == "image":
                problems.append(Problem(fname, "a bounce run needs a video or frame folder, "
                                               f"got a single image {media}", row=r,
                                        column="media"))
                ok = False
            elif (test == "slope" and "angle_deg" not in values and info.kind == "image"):
                problems.append(Problem(fname, "angle_deg is blank, so media must be a video "
                                               f"of the tilting plate; got a single image {media}",
                                        row=r, column="angle_deg"))
                ok = False
            elif test == "pile" and info.kind != "image":
                problems.append(Problem(fname, f"a pile run needs one photo, got a {info.kind} "
                                               f"{media}", row=r, column="media"))
                ok = False
            elif test == "throw" and info.kind == "image" and "fps" in values:
                # a single photo has no frame times; the contract asks for a blank fps
                problems.append(Problem(fname, "fps given but media is a single multi-exposure "
                                               "photo (leave fps blank)", row=r, column="fps"))
                ok = False
        if ok:
            runs.append(Run(run_id=run_id, test=test, media=mpath.resolve(), row=r,
                            values=values | {"run_id": run_id, "test": test, "media": media}))
    return runs, problems


def check_lab(lab: str | os.PathLike) -> list[Problem]:
    """Every problem of a lab folder at once (empty list: the folder is clean).

    Checks the manifest's columns, each row's cells, and that every media file opens.
    Never reads truth.csv.
    """
    return _scan(Path(lab))[1]


def read_manifest(lab: str | os.PathLike) -> list[Run]:
    """The validated runs of a lab folder; raises UserError listing every problem."""
    runs, problems = _scan(Path(lab))
    if problems:
        raise UserError(f"{len(problems)} problem(s) in lab folder {lab}:\n"
                        + "\n".join(f"  {p}" for p in problems))
    return runs
