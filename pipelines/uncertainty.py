"""The error model of a comparison: what the data say about their own uncertainty.

A verdict is only as good as the variances it divides by. The pixel error of the vision alone
is far too small for media the project did not render (tumbling silhouettes, lines placed by
hand, launch states read from a few frames), so every observable's variance here is the sum of

* the measurement's own u (the vision's, with the scatter of repeats where there are repeats),
* the track-fit residuals, pooled over the folder's throws (:func:`track_sigma`), which set
  the u of the station fits and of the launch state,
* the folder's lines and scale (GUM Type B, :func:`station_type_b`; for the distance in
  ``kgvision.measure.throw``, with the quadratic's lack of fit at the landing),
* the launch-state fit, propagated through the replay with its full covariance, so that the
  observables of one throw are correlated as they are (one launch error moves all of them;
  GUM, JCGM 100:2008, sec. 5.2),
* a model discrepancy estimated from the data: an additive variance per group of observables
  (test and kind of quantity), fitted jointly with the model by maximum likelihood, the simplest
  form of Kennedy & O'Hagan's discrepancy term (2001, J. R. Stat. Soc. B 63, 425, sec. 4.3,
  with a white-noise covariance): a hierarchical model in which the model's misfit is one more
  normal error whose size the data fix.

The Gaussian log-likelihood of a block with covariance ``S`` is
``-1/2 (r' S^-1 r + log det S + n log 2 pi)``; models are compared by BIC on it, with the
discrepancy variances counted as parameters (Schwarz 1978; Kass & Raftery 1995, sec. 4.1).

The predictive check (:func:`predictive_check`) asks whether the residuals keep a structure
the fitted error model does not produce: generalized least squares of the residuals of each
group on an offset and each condition variable (and the station along the flight), every
coefficient a t statistic that is N(0, 1) under the fitted model; the largest |t| is referred
to its distribution over the m coefficients tested (Sidak). This is the plug-in form of a
posterior predictive check (Gelman, Meng & Stern 1996, Statistica Sinica 6, 733), the
discrepancy measure being the worst trend.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import optimize, stats

from pipelines.compare import parse_condition


def track_sigma(traj: pd.DataFrame, deg: int = 4, min_points: int = 10) -> tuple[float, float]:
    """Pooled residual sd (mm) of the track points about a smooth fit of each run's x(t),
    y(t) (a polynomial of degree ``deg``: a flight with drag or a jet is smooth at that order
    over the camera's view), ``(sigma_x, sigma_y)``; NaN without enough points.

    Pooling over the folder (sum of squares over sum of degrees of freedom) gives a stable
    estimate where one throw's six launch frames leave three degrees of freedom."""
    ssx = ssy = dof = 0.0
    for _, g in traj.groupby("run_id"):
        g = g[np.isfinite(pd.to_numeric(g["t_s"], errors="coerce"))]
        g = g[np.isfinite(g["x_mm"]) & np.isfinite(g["y_mm"])]
        if len(g) < max(min_points, deg + 3):
            continue
        t = g["t_s"].to_numpy(float)
        t = (t - t.mean()) / max(t.std(), 1e-9)
        for col, acc in (("x_mm", "x"), ("y_mm", "y")):
            v = g[col].to_numpy(float)
            r = v - np.polyval(np.polyfit(t, v, deg), t)
            if acc == "x":
                ssx += float(r @ r)
            else:
                ssy += float(r @ r)
        dof += len(g) - deg - 1
    if dof <= 0:
        return math.nan, math.nan
    return math.sqrt(ssx / dof), math.sqrt(ssy / dof)


def station_type_b(h_mm: float, slope: float, x_mm: float, vx_mm_s: float,
                   mm_per_px: float) -> tuple[float, float]:
    """Variances of a station's height (mm^2) and time (s^2) from the folder's lines and
    scale (``kgvision.measure.throw.LINE_U_PX``, ``SCALE_U_REL``; GUM Type B, sec. 4.3).

    The height is read from the floor line: its placement moves it one for one. The station
    is placed from the outlet line: its error moves the point of the path read by ``slope``
    (dy/dx) in height and by 1 / vx in time. A scale error ``eps`` multiplies every length:
    the height read at the station moves by ``eps (h - slope x)``, the time by ``eps x / vx``.
    These errors are shared by the folder's throws; here they enter each observable's own
    variance (the marginal u an interval is built from)."""
    from kgvision.measure.throw import LINE_U_PX, SCALE_U_REL

    line = LINE_U_PX * mm_per_px
    vx = max(abs(vx_mm_s), 1.0)
    var_h = line ** 2 * (1.0 + slope ** 2) + (SCALE_U_REL * (h_mm - slope * x_mm)) ** 2
    var_t = (line / vx) ** 2 + (SCALE_U_REL * x_mm / vx) ** 2
    return var_h, var_t


def quantity_group(test: str, quantity: str) -> str:
    """The discrepancy group of an observable: its test and the kind of quantity."""
    if quantity.startswith("h_at_"):
        return f"{test}:h"
    if quantity.startswith("t_at_"):
        return f"{test}:t"
    return f"{test}:{quantity}"


def station_of(quantity: str) -> float:
    """The station x (mm) of ``h_at_400mm`` / ``t_at_400mm``, else NaN."""
    if quantity[:5] in ("h_at_", "t_at_") and quantity.endswith("mm"):
        try:
            return float(quantity[5:-2])
        except ValueError:
            return math.nan
    return math.nan


@dataclass
class Blocks:
    """The compare table cut into independent blocks (the observables of one throw, or one
    bounce condition), each with its covariance without the discrepancy."""

    idx: list              # row indices per block
    cov: list              # covariance per block (measurement + launch state)
    group: np.ndarray      # group id per row
    groups: list           # group names
    launch: list = None    # the launch state's part of each block's covariance
    _pad: tuple = None     # the blocks stacked (see _padded)


def blocks_for(table: pd.DataFrame, model=None) -> Blocks:
    """Blocks of ``table`` (a ``pipelines.compare.compare`` table). ``model`` may provide
    ``launch_covariance(condition, quantities) -> matrix`` (the launch state's part, correlated
    over a throw's observables); without it the predicted_u are independent."""
    names = [quantity_group(t, q) for t, q in zip(table["test"], table["quantity"])]
    groups = sorted(set(names))
    gid = np.array([groups.index(n) for n in names], int)
    um = table["measured_u"].to_numpy(float)
    up = table["predicted_u"].fillna(0.0).to_numpy(float)
    idx, cov, parts = [], [], []
    launch = getattr(model, "launch_covariance", None)
    for cond, g in table.groupby("condition", sort=False):
        ii = g.index.to_numpy()
        qs = list(g["quantity"])
        C = None
        if launch is not None:
            C = launch(cond, qs)
        if C is None:
            C = np.diag(up[ii] ** 2)
        C = np.nan_to_num(np.asarray(C, float), nan=0.0, posinf=0.0, neginf=0.0)
        idx.append(ii)
        parts.append(np.asarray(C, float))
        cov.append(np.diag(np.nan_to_num(um[ii], nan=0.0) ** 2) + parts[-1])
    return Blocks(idx, cov, gid, groups, parts)


def launch_adjusted(table: pd.DataFrame, b: Blocks, s2: np.ndarray) -> pd.DataFrame:
    """The compare table with each throw's prediction moved by the launch-state update the
    data call for (the linearized best launch state; what a fit of the launch with its prior
    would give): the residual ``D (P + D)^-1 r`` with ``P`` the launch part and ``D`` the rest
    of the block's covariance (the random-effect residual of a mixed model, e.g. Searle,
    Casella & McCulloch 1992, sec. 7.4). What an effect leaves unexplained, without the error
    of six launch frames that no effect can remove."""
    r = _residual(table)
    out = r.copy()
    for ii, C, P in zip(b.idx, b.cov, b.launch or [None] * len(b.idx)):
        if P is None or not np.any(P):
            continue
        D = C - P + np.diag(s2[b.group[ii]])
        out[ii] = D @ np.linalg.solve(P + D, r[ii])
    t = table.copy()
    ok = np.isfinite(t["predicted"].to_numpy(float))
    t.loc[ok, "predicted"] = (t["measured_mean"] + out)[ok]
    t["error"] = t["predicted"] - t["measured_mean"]
    t["rel_error"] = t["error"] / t["measured_mean"].where(t["measured_mean"] != 0, np.nan)
    return t


def _residual(table: pd.DataFrame) -> np.ndarray:
    r = (table["predicted"] - table["measured_mean"]).to_numpy(float)
    return np.where(np.isfinite(r), r, 0.0)


def _padded(b: Blocks):
    """The blocks stacked to one size (padding: unit variance, zero residual, which adds
    nothing to the quadratic form or the log-determinant), for batched Cholesky factors."""
    if getattr(b, "_pad", None) is None:
        K = max(len(ii) for ii in b.idx)
        B = len(b.idx)
        Cp = np.zeros((B, K, K))
        Ip = np.full((B, K), -1, int)
        for k, (ii, C) in enumerate(zip(b.idx, b.cov)):
            n = len(ii)
            Cp[k, :n, :n] = C
            Ip[k, :n] = ii
        Gp = np.where(Ip >= 0, b.group[np.maximum(Ip, 0)], -1)
        b._pad = (Cp, Ip, Gp)
    return b._pad


def _factor(b: Blocks, s2: np.ndarray):
    Cp, Ip, Gp = _padded(b)
    d = np.where(Gp >= 0, np.append(s2, 0.0)[Gp], 1.0)
    S = Cp + d[:, :, None] * np.eye(Cp.shape[1])[None]
    try:
        L = np.linalg.cholesky(S)
    except np.linalg.LinAlgError:
        tr = np.maximum(np.trace(S, axis1=1, axis2=2), 1.0)
        L = np.linalg.cholesky(S + 1e-12 * tr[:, None, None] * np.eye(Cp.shape[1])[None])
    return L, Ip


def loglik(table: pd.DataFrame, b: Blocks, s2: np.ndarray) -> float:
    """Gaussian log-likelihood of the residuals with discrepancy variances ``s2`` per group."""
    r = _residual(table)
    L, Ip = _factor(b, s2)
    rp = np.where(Ip >= 0, r[np.maximum(Ip, 0)], 0.0)
    w = np.linalg.solve(L, rp[:, :, None])[:, :, 0]
    n = int(np.sum(Ip >= 0))
    return float(-0.5 * np.sum(w * w) - np.sum(np.log(np.diagonal(L, axis1=1, axis2=2)))
                 - 0.5 * n * math.log(2 * math.pi))


def whiten(table: pd.DataFrame, b: Blocks, s2: np.ndarray, X: np.ndarray | None = None):
    """Residuals (and a design ``X``) multiplied by the inverse Cholesky factor per block."""
    r = _residual(table)
    L, Ip = _factor(b, s2)
    ok = Ip >= 0
    rp = np.where(ok, r[np.maximum(Ip, 0)], 0.0)
    w = np.zeros_like(r)
    w[Ip[ok]] = np.linalg.solve(L, rp[:, :, None])[:, :, 0][ok]
    if X is None:
        return w
    wx = np.zeros_like(X, dtype=float)
    Xp = np.where(ok[:, :, None], X[np.maximum(Ip, 0)], 0.0)
    wx[Ip[ok]] = np.linalg.solve(L, Xp)[ok]
    return w, wx


def fit_discrepancy(table: pd.DataFrame, b: Blocks) -> tuple[np.ndarray, float]:
    """Maximum-likelihood discrepancy variances per group, ``(s2, loglik)``.

    Optimized on ``s = sqrt(s2)`` in units of each group's median u (bounded below by 0, so
    s2 = 0 is reachable: the boundary of Self & Liang 1987)."""
    ng = len(b.groups)
    um = np.sqrt(np.array([np.median([C[k, k] for ii, C in zip(b.idx, b.cov)
                                      for k, i in enumerate(ii) if b.group[i] == g] or [1.0])
                           for g in range(ng)]))
    um = np.where(um > 0, um, 1.0)
    r = _residual(table)
    x0 = np.array([min(3.0, math.sqrt(max(np.mean(r[b.group == g] ** 2) / um[g] ** 2 - 1, 0.01)))
                   for g in range(ng)])

    def nll(s):
        return -loglik(table, b, (s * um) ** 2)
    res = optimize.minimize(nll, x0, method="L-BFGS-B", bounds=[(0.0, 1e4)] * ng)
    s = res.x
    # the boundary: s = 0 per group if it does at least as well
    for g in range(ng):
        s0 = s.copy()
        s0[g] = 0.0
        if nll(s0) <= nll(s) + 1e-9:
            s = s0
    return (s * um) ** 2, -nll(s)


@dataclass
class Check:
    p: float                  # Sidak p of the worst |t|
    t: float                  # the worst t
    group: str
    variable: str             # "offset" or a condition variable
    slope: float              # the coefficient (unit of the quantity, per unit of variable)
    mean_error: float         # the group's mean residual (model - lab)
    m: int                    # coefficients tested
    statement: str


def _variables(table: pd.DataFrame) -> pd.DataFrame:
    conds = pd.DataFrame([parse_condition(c) for c in table["condition"]], index=table.index)
    conds = conds.apply(pd.to_numeric, errors="coerce")
    conds = conds.loc[:, conds.notna().any()]
    conds["station_mm"] = [station_of(q) for q in table["quantity"]]
    return conds


def predictive_check(table: pd.DataFrame, b: Blocks, s2: np.ndarray) -> Check:
    """The largest trend the residuals keep under the fitted error model (see module doc)."""
    from pipelines.compare import quantity_unit

    conds = _variables(table)
    r = _residual(table)
    best = None
    m = 0
    for g, gname in enumerate(b.groups):
        rows = np.flatnonzero(b.group == g)
        if len(rows) < 2:
            continue
        # restrict each block to the group's rows (the marginal of a normal is normal)
        sub_idx, sub_cov = [], []
        for ii, C in zip(b.idx, b.cov):
            keep = np.isin(ii, rows)
            if keep.any():
                sub_idx.append(ii[keep])
                sub_cov.append(C[np.ix_(keep, keep)])
        sub_b = Blocks(sub_idx, sub_cov, b.group, b.groups)
        vars_ = ["offset"] + [c for c in conds.columns
                              if conds[c].iloc[rows].notna().all() and
                              conds[c].iloc[rows].nunique() >= 3]
        q = table["quantity"].iloc[rows[0]]
        for v in vars_:
            X = np.zeros((len(table), 1 if v == "offset" else 2))
            X[rows, 0] = 1.0
            if v != "offset":
                x = conds[v].to_numpy(float)
                X[rows, 1] = x[rows] - np.mean(x[rows])
            w, wx = _whiten_rows(r, sub_b, s2, X, rows)
            if not (np.all(np.isfinite(w)) and np.all(np.isfinite(wx))):
                continue
            beta, *_ = np.linalg.lstsq(wx, w, rcond=None)
            cov = np.linalg.pinv(wx.T @ wx)
            j = 0 if v == "offset" else 1
            t = float(beta[j] / math.sqrt(max(cov[j, j], 1e-300)))
            m += 1
            if best is None or abs(t) > abs(best[0]):
                best = (t, gname, v, float(beta[j]), float(np.mean(r[rows])), q)
    if best is None:
        return Check(1.0, 0.0, "", "", 0.0, 0.0, 0, "too few observables to check")
    t, gname, v, slope, mean_err, q = best
    p1 = 2 * stats.norm.sf(abs(t))
    p = float(1 - (1 - p1) ** m) if p1 > 1e-12 else float(m * p1)
    test, kind = gname.split(":", 1)
    what = {"h": "heights at the stations", "t": "times at the stations"}.get(kind, kind)
    unit = quantity_unit(q)
    if v == "offset":
        st = (f"the model's {test} {what} lie {'above' if mean_err > 0 else 'below'} the lab's "
              f"by {abs(mean_err):.3g} {unit} on average")
    else:
        st = (f"the model's {test} {what} error (model - lab) "
              f"{'grows' if slope > 0 else 'falls'} with {v} by {slope:+.3g} {unit} per unit "
              f"of {v} (mean error {mean_err:+.3g} {unit})")
    return Check(p, t, gname, v, slope, mean_err, m, st + f", t = {t:.1f}")


def _whiten_rows(r, b: Blocks, s2, X, rows):
    """Whitened residuals and design of the ``rows`` (one group) under blocks ``b``
    restricted to them."""
    import pandas as _pd
    t = _pd.DataFrame({"predicted": r, "measured_mean": np.zeros_like(r)})
    w, wx = whiten(t, b, s2, X)
    return w[rows], wx[rows]


def per_test_u(table: pd.DataFrame, b: Blocks, s2: np.ndarray) -> list[dict]:
    """Per group: the median measured u, the launch-state part, the fitted discrepancy sd and
    the median total u (what a 95 % interval of one observable is built from)."""
    out = []
    um = table["measured_u"].to_numpy(float)
    for g, gname in enumerate(b.groups):
        tot, launch = [], []
        for ii, C in zip(b.idx, b.cov):
            for k, i in enumerate(ii):
                if b.group[i] == g:
                    tot.append(C[k, k] + s2[g])
                    launch.append(max(C[k, k] - um[i] ** 2, 0.0))
        out.append({"group": gname, "n": int(np.sum(b.group == g)),
                    "measured_u": float(np.median(um[b.group == g])),
                    "launch_u": float(np.sqrt(np.median(launch))) if launch else 0.0,
                    "discrepancy_sd": float(math.sqrt(s2[g])),
                    "total_u": float(np.sqrt(np.median(tot))) if tot else math.nan})
    return out


# ------------------------------------------------------------------ coverage intervals

def _p_within(h: float, sigma: float, a: float) -> float:
    """P(|X + Y| <= h) for X ~ N(0, sigma^2) and Y rectangular on [-a, a] (independent):
    the mean over Y of Phi((h - y)/sigma) - Phi((-h - y)/sigma), in closed form with
    int Phi(t) dt = t Phi(t) + phi(t)."""
    if a <= 0:
        return float(2 * stats.norm.cdf(h / sigma) - 1) if sigma > 0 else float(h >= 0)
    if sigma <= 0:
        return min(h / a, 1.0)

    def F(t):                                    # antiderivative of Phi
        return t * stats.norm.cdf(t) + stats.norm.pdf(t)

    s = sigma
    # int_{-a}^{a} Phi((h - y)/s) dy = s [F((h + a)/s) - F((h - a)/s)], and the same with -h
    return float(s * (F((h + a) / s) - F((h - a) / s) - F((-h + a) / s) + F((-h - a) / s))
                 / (2 * a))


def coverage_halfwidth(sigma: float, a: float, p: float = 0.95) -> float:
    """Half-width of the shortest coverage interval of probability ``p`` for an output that
    is the sum of a normal term (standard uncertainty ``sigma``) and a rectangular one
    (half-width ``a``): the GUM Supplement 1 way (JCGM 101:2008, 5.3 and 7.7: the output's
    distribution from those of the inputs, here their convolution in closed form, and the
    interval from it; symmetric and unimodal, so the shortest interval is the
    probabilistically symmetric one), not ``1.96 u``, which holds for a normal output only.
    Between ``1.96 sigma`` (``a = 0``) and ``p a`` (``sigma = 0``; 1.645 u for the
    rectangle alone, u = a / sqrt(3))."""
    sigma, a = abs(float(sigma)), abs(float(a))
    if not (math.isfinite(sigma) and math.isfinite(a)):
        return math.nan
    if sigma == 0 and a == 0:
        return 0.0
    hi = 1.959963984540054 * sigma + a
    return float(optimize.brentq(lambda h: _p_within(h, sigma, a) - p, 0.0, hi + 1e-12,
                                 xtol=1e-12 * max(hi, 1e-300)))
