"""The ledger: every model version compared against a lab folder, with its errors.

A version is identified by a hash of its effects (with their parameters) and its parameter
values, so rerunning ``kg compare`` with the same model replaces that version's rows instead
of adding a new one, and a changed model (an effect switched on, a re-fitted parameter) adds a
version. ``ledger.csv`` has one row per (version, test, condition): the RMS relative error of
that condition's quantities (the measure ``docs/report.md`` names), the number of flagged
observables, the effects and parameters as JSON, the lab and the time.
"""
from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
import pandas as pd

from kgvision.errors import UserError

COLUMNS = ["version", "label", "lab", "effects", "parameters", "test", "condition", "error",
           "n", "n_flagged", "time"]


def version_id(parameters: dict, effects: dict) -> str:
    blob = json.dumps({"parameters": {k: round(float(v), 10) for k, v in parameters.items()},
                       "effects": {k: {p: round(float(x), 10) for p, x in sorted(v.items())}
                                   for k, v in sorted(effects.items())}}, sort_keys=True)
    return "v" + hashlib.sha1(blob.encode()).hexdigest()[:8]


def rows_for(table: pd.DataFrame, parameters: dict, effects: dict, lab: str = "",
             label: str | None = None) -> pd.DataFrame:
    """Ledger rows of one compare table (``pipelines.compare.CompareResult.table``)."""
    v = version_id(parameters, effects)
    label = label or ("+".join(sorted(effects)) if effects else "baseline")
    rows = []
    for (test, cond), g in table.groupby(["test", "condition"], sort=False):
        rel = pd.to_numeric(g["rel_error"], errors="coerce").to_numpy(float)
        rel = rel[np.isfinite(rel)]
        rows.append({"version": v, "label": label, "lab": lab,
                     "effects": json.dumps(effects, sort_keys=True),
                     "parameters": json.dumps(parameters, sort_keys=True),
                     "test": test, "condition": cond,
                     "error": float(np.sqrt(np.mean(rel ** 2))) if len(rel) else np.nan,
                     "n": int(len(g)), "n_flagged": int(g["flag"].sum()),
                     "time": time.strftime("%Y-%m-%dT%H:%M:%S")})
    return pd.DataFrame(rows, columns=COLUMNS)


def append(path, rows: pd.DataFrame) -> pd.DataFrame:
    """Add ``rows`` to the ledger file (replacing earlier rows of the same version and lab);
    returns the whole ledger."""
    path = Path(path)
    old = read(path) if path.exists() else pd.DataFrame(columns=COLUMNS)
    order = list(dict.fromkeys(list(old["version"].astype(str)) +
                               list(rows["version"].astype(str))))
    if not old.empty and not rows.empty:
        same = old["version"].isin(rows["version"].unique()) & \
            old["lab"].astype(str).isin(rows["lab"].astype(str).unique())
        old = old[~same]
    led = pd.concat([old, rows], ignore_index=True) if not old.empty else rows
    # a version keeps the place where it was first compared (the report plots in that order)
    rank = {v: i for i, v in enumerate(order)}
    led = led.iloc[np.argsort([rank[str(v)] for v in led["version"]], kind="stable")]
    path.parent.mkdir(parents=True, exist_ok=True)
    led.to_csv(path, index=False)
    return led


def read(path) -> pd.DataFrame:
    path = Path(path)
    try:
        led = pd.read_csv(path, dtype={"version": str})
    except (pd.errors.ParserError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: not a readable ledger CSV: {exc}") from None
    missing = [c for c in ("version", "test", "condition", "error") if c not in led.columns]
    if missing:
        raise UserError(f"{path}: ledger lacks column(s) {', '.join(missing)}")
    return led


def summary(led: pd.DataFrame) -> pd.DataFrame:
    """Per version (in the order they were first compared): mean error and flags."""
    order = list(dict.fromkeys(led["version"]))
    g = led.groupby("version").agg(label=("label", "first"), error=("error", "mean"),
                                   n_flagged=("n_flagged", "sum"), n=("n", "sum"))
    return g.loc[order].reset_index()
