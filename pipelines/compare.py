"""Model against measurement: the comparison table, failure flags and residual trends.

Every measured quantity of every test and condition is put beside the model's prediction for the
same condition. The measured uncertainty combines the repeat scatter (standard error of the mean)
and the measurement uncertainty of the vision code; the predicted uncertainty is the standard
error over the model's repeat runs (other seeds). A difference is flagged when it exceeds what
both uncertainties allow: ``|z| > z_crit`` with ``z = (pred - meas) / sqrt(u_m^2 + u_p^2)``
(a two-sided test at level ``alpha``; GUM, JCGM 100:2008, sec. 6 for the combined uncertainty).

Trends are found, not left to the eye: the residuals of each quantity are regressed on each
numeric condition by weighted least squares (statsmodels ``WLS``, weights ``1/u^2``) and a
slope whose p-value is below ``alpha`` is stated in words.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats

from kgvision.errors import UserError

KEY = ["test", "condition", "quantity"]

# quantities a bench test reports, in the order a report shows them
QUANTITIES = {
    "bounce": ["H1_mm", "e"],
    "slope": ["angle_deg", "mu"],
    "pile": ["angle_deg", "angle_left_deg", "angle_right_deg"],
    "throw": ["distance_mm"],
    "roll": ["roll_onset_deg"],
}
# conditions that define a group of repeats, per test
CONDITION_COLUMNS = {
    "bounce": ["surface", "release_height_mm"],
    "slope": ["orientation"],
    "pile": [],
    "throw": ["rpm"],
    "roll": ["surface"],
}


def condition_key(row: pd.Series | dict, test: str) -> str:
    """A readable, stable key such as ``surface=steel;release_height_mm=350``."""
    parts = []
    for c in CONDITION_COLUMNS.get(test, []):
        v = row.get(c) if hasattr(row, "get") else None
        if v is None or (isinstance(v, float) and math.isnan(v)) or v == "":
            continue
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        parts.append(f"{c}={v}")
    return ";".join(parts) if parts else "all"


def parse_condition(key: str) -> dict:
    """Inverse of :func:`condition_key`; numeric values come back as floats."""
    out: dict = {}
    if key in ("", "all"):
        return out
    for part in key.split(";"):
        k, _, v = part.partition("=")
        try:
            out[k] = float(v)
        except ValueError:
            out[k] = v
    return out


def observables_from_measurements(meas: pd.DataFrame, *, source: str | None = None) -> pd.DataFrame:
    """Group per-run measurements into observables: mean, std, n and combined uncertainty.

    ``meas`` has one row per run (``kg measure``'s ``measurements.csv`` or virtual records'
    ``to_row()``). The uncertainty of the mean is ``sqrt(s^2/n + mean(u_i^2)/n)``: repeat
    scatter plus the per-run measurement uncertainty averaged over the runs (GUM 5.1.2, taking
    the per-run errors as independent). With one run the scatter term is unknown and only the
    measurement uncertainty remains; such observables carry ``n = 1``.
    """
    if "test" not in meas.columns:
        raise UserError("measurement table: column 'test' is missing")
    rows = []
    df = meas if source is None else meas[meas.get("source", source) == source]
    if "flags" in df.columns:
        df = df[~df["flags"].astype(object).fillna("").astype(str).str.contains("failed")]
    for test, g in df.groupby("test"):
        g = g.copy()
        g["condition"] = [condition_key(r, test) for _, r in g.iterrows()]
        for cond, gc in g.groupby("condition"):
            for q in QUANTITIES.get(test, []):
                if q not in gc.columns:
                    continue
                x = pd.to_numeric(gc[q], errors="coerce").dropna()
                if x.empty:
                    continue
                n = len(x)
                s = float(x.std(ddof=1)) if n > 1 else 0.0
                uq = pd.to_numeric(gc.get(q + "_u", pd.Series(dtype=float)), errors="coerce")
                um2 = float(np.nanmean(uq ** 2)) if uq.notna().any() else 0.0
                u = math.sqrt(s * s / n + um2 / n)
                rows.append({"test": test, "condition": cond, "quantity": q,
                             "mean": float(x.mean()), "std": s, "n": n, "u": u})
    return pd.DataFrame(rows, columns=KEY + ["mean", "std", "n", "u"])


@dataclass(frozen=True)
class CompareResult:
    table: pd.DataFrame       # one row per observable (see compare())
    trends: pd.DataFrame      # one row per (quantity, condition variable) tested

    @property
    def failing(self) -> pd.DataFrame:
        return self.table[self.table["flag"]]


def compare(measured: pd.DataFrame, predicted: pd.DataFrame, *, alpha: float = 0.05,
            u_floor_rel: float = 0.0, with_trends: bool = True) -> CompareResult:
    """Put measured observables beside predictions and flag significant differences.

    Parameters
    ----------
    measured : DataFrame with ``test, condition, quantity, mean, u`` (and ``std, n``).
    predicted : DataFrame with ``test, condition, quantity, predicted`` and optionally
        ``predicted_u`` (standard error over repeat runs).
    alpha : two-sided level of the flag.
    u_floor_rel : relative floor on the combined uncertainty, for quantities measured without
        any scatter estimate (one run, zero vision uncertainty).
    with_trends : compute the residual trends (False: an empty ``trends``).

    Returns
    -------
    CompareResult with ``table`` columns: test, condition, quantity, measured_mean,
    measured_u, n, predicted, predicted_u, error, rel_error, z, flag.
    """
    for name, df, cols in (("measured", measured, KEY + ["mean", "u"]),
                           ("predicted", predicted, KEY + ["predicted"])):
        missing = [c for c in cols if c not in df.columns]
        if missing:
            raise UserError(f"{name} table: missing column(s) {', '.join(missing)}")
    p = predicted.copy()
    if "predicted_u" not in p.columns:
        p["predicted_u"] = 0.0
    m = measured.rename(columns={"mean": "measured_mean", "u": "measured_u"})
    t = m.merge(p[KEY + ["predicted", "predicted_u"]], on=KEY, how="inner")
    for c in ("measured_mean", "measured_u", "predicted", "predicted_u"):
        t[c] = pd.to_numeric(t[c], errors="coerce").astype(float)
    t["error"] = t["predicted"] - t["measured_mean"]
    t["rel_error"] = t["error"] / t["measured_mean"].where(t["measured_mean"] != 0, np.nan)
    u = np.sqrt(t["measured_u"] ** 2 + t["predicted_u"].fillna(0.0) ** 2)
    u = np.maximum(u, u_floor_rel * t["measured_mean"].abs())
    t["z"] = t["error"] / u.where(u > 0, np.nan)
    zc = stats.norm.ppf(1 - alpha / 2)
    t["flag"] = t["z"].abs() > zc
    cols = KEY + ["measured_mean", "measured_u"] + (["n"] if "n" in t.columns else []) + \
        ["predicted", "predicted_u", "error", "rel_error", "z", "flag"]
    t = t[cols].reset_index(drop=True)
    # a fit calls compare hundreds of times and needs only the table
    tr = residual_trends(t, alpha=alpha) if with_trends else pd.DataFrame()
    return CompareResult(table=t, trends=tr)


def quantity_unit(q: str) -> str:
    """The unit of a quantity from its name (``distance_mm``, ``t_at_400mm``, ``angle_deg``)."""
    if q.startswith("t_at_"):
        return "s"
    if q.endswith("mm"):
        return "mm"
    if q.endswith("_deg"):
        return "deg"
    return ""


def residual_trends(table: pd.DataFrame, *, alpha: float = 0.05) -> pd.DataFrame:
    """Regress each quantity's residuals on each numeric condition variable (WLS).

    Returns one row per (test, quantity, condition variable) with slope, its standard error,
    p-value, n and a plain statement; a significant trend (p < alpha) is worded as a finding.
    """
    import statsmodels.api as sm

    rows = []
    for (test, q), g in table.groupby(["test", "quantity"]):
        conds = pd.DataFrame([parse_condition(c) for c in g["condition"]], index=g.index)
        for var in conds.columns:
            x = pd.to_numeric(conds[var], errors="coerce")
            ok = x.notna() & g["error"].notna()
            if ok.sum() < 3 or x[ok].nunique() < 2:
                continue
            u = np.sqrt(g["measured_u"] ** 2 + g["predicted_u"].fillna(0) ** 2)[ok]
            w = 1.0 / np.maximum(u.to_numpy(), 1e-12) ** 2
            X = sm.add_constant(x[ok].to_numpy(float))
            res = sm.WLS(g["error"][ok].to_numpy(float), X, weights=w).fit()
            slope, se, pv = float(res.params[1]), float(res.bse[1]), float(res.pvalues[1])
            unit = quantity_unit(q)
            if pv < alpha:
                way = "grows" if slope > 0 else "falls"
                stmt = (f"the {test} {q} error (model - lab) {way} with {var}: "
                        f"slope {slope:+.4g} {unit} per unit of {var}, p = {pv:.2g}")
            else:
                stmt = f"no significant trend of the {test} {q} error with {var} (p = {pv:.2g})"
            rows.append({"test": test, "quantity": q, "condition": var, "slope": slope,
                         "slope_se": se, "p_value": pv, "n": int(ok.sum()),
                         "significant": pv < alpha, "statement": stmt})
    return pd.DataFrame(rows, columns=["test", "quantity", "condition", "slope", "slope_se",
                                       "p_value", "n", "significant", "statement"])
