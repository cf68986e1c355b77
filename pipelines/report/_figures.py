"""The report's figures: pure functions from tables to matplotlib figures (Agg backend).

Every axis is labelled with its unit, taken from the column-name suffix convention of the suite
(``_mm``, ``_deg``, ``_s``, ``_mps``, ``_pct``; contact parameters and ``e``/``mu`` are
dimensionless).
"""
from __future__ import annotations

import math
import re

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

_SUFFIX_UNITS = (("_mm_per_px", "mm/px"), ("_mps", "m/s"), ("_mm", "mm"), ("_deg", "deg"),
                 ("_pct", "%"), ("_s", "s"), ("_px", "px"), ("_rpm", "rpm"))
_NAMED_UNITS = {"rpm": "rpm", "e": "–", "mu": "–", "t": "s", "distance": "mm"}


def unit_of(name: str) -> str:
    n = str(name)
    for suf, u in _SUFFIX_UNITS:
        if n.endswith(suf):
            return u
    return _NAMED_UNITS.get(n, "–")


def label(name: str, what: str | None = None) -> str:
    """Axis label ``"<name> (<unit>)"``, unit from the name's suffix."""
    n = str(name)
    u = unit_of(n)
    base = n
    for suf, uu in _SUFFIX_UNITS:
        if n.endswith(suf):
            base = n[: -len(suf)]
            break
    base = base.replace("_", " ")
    return f"{what or base} ({u})"


def _style(ax):
    ax.grid(True, color="#e3e6eb", lw=0.6)
    ax.set_axisbelow(True)
    for s in ("top", "right"):
        ax.spines[s].set_visible(False)


# ---------------------------------------------------------------- polynomial terms
_INTERCEPT = {"intercept", "const", "1", "b0", "beta0", "constant"}


def parse_term(term: str, factors: list[str]) -> tuple[int, ...] | None:
    """Exponents of one polynomial term over ``factors``, or None when it cannot be read.

    Accepts the paper's names (``X1``, ``X1X2``, ``X1^2``), statsmodels' formula names
    (``a:b``, ``I(a ** 2)``, ``Intercept``) and factor names in place of ``Xi``.
    """
    t = str(term).strip()
    exps = [0] * len(factors)
    if t.lower() in _INTERCEPT:
        return tuple(exps)
    # factor names -> Xi, longest first so that 'x' does not eat 'x2'
    for i, f in sorted(enumerate(factors), key=lambda p: -len(p[1])):
        if f and not re.fullmatch(r"[Xx]\d+", f):
            t = t.replace(f, f"X{i + 1}")
    t = t.replace("**", "^").replace("²", "^2").replace(" ", "")
    t = re.sub(r"^I\((.*)\)$", r"\1", t)
    t = t.replace(":", "").replace("*", "").replace("·", "")
    if len(factors) == 1:
        t = re.sub(r"(?<![A-Za-z0-9])x(?!\d)", "X1", t)
    pos = 0
    for m in re.finditer(r"X(\d+)(?:\^(\d+))?", t):
        if m.start() != pos:
            return None
        i = int(m.group(1)) - 1
        if not 0 <= i < len(factors):
            return None
        exps[i] += int(m.group(2) or 1)
        pos = m.end()
    if pos != len(t) or pos == 0:
        return None
    return tuple(exps)


def polynomial(coefficients, factors: list[str]):
    """A callable ``f(*arrays)`` from fit coefficients, or None if they cannot be read.

    ``coefficients`` is a dict of term -> value (see ``parse_term``), a dict of single letters
    ``a, b, c, ...`` (the paper's ``a*x^2 + b*x + c``: highest power first), or, for one factor,
    a list, highest power first (``numpy.polyfit``).
    """
    def num(v):
        try:
            f = float(v)
        except (TypeError, ValueError):
            return None
        return f if math.isfinite(f) else None

    if isinstance(coefficients, (list, tuple)) and len(factors) == 1:
        c = [num(v) for v in coefficients]
        if not c or None in c:
            return None
        return lambda x: np.polyval(c, np.asarray(x, float))
    if not isinstance(coefficients, dict) or not coefficients \
            or any(num(v) is None for v in coefficients.values()):
        return None
    keys = list(coefficients)
    if len(factors) == 1 and all(re.fullmatch(r"[a-h]", k) for k in keys):
        c = [float(coefficients[k]) for k in sorted(keys)]
        return lambda x: np.polyval(c, np.asarray(x, float))
    terms = []
    for k, v in coefficients.items():
        e = parse_term(k, factors)
        if e is None:
            return None
        terms.append((e, float(v)))

    def f(*xs):
        xs = [np.asarray(x, float) for x in xs]
        out = np.zeros(np.broadcast(*xs).shape)
        for e, v in terms:
            term = np.full(out.shape, v)
            for x, p in zip(xs, e):
                if p:
                    term = term * x ** p
            out = out + term
        return out
    return f


# ---------------------------------------------------------------- figures
def fit_figure(design: pd.DataFrame, x: str, y: str, f=None, *, measured=None, inverted=None,
               inverted_u=None, equation: str = "", r2=None, title: str = ""):
    """Simulated response against one parameter, the fitted curve, and the inversion point
    (the paper's Figs. 6 to 8)."""
    fig, ax = plt.subplots(layout="constrained", figsize=(6.2, 4.0))
    xs = pd.to_numeric(design[x], errors="coerce").to_numpy()
    ys = pd.to_numeric(design[y], errors="coerce").to_numpy()
    ax.plot(xs, ys, "o", color="#1f5fa8", ms=6, label="simulated runs", zorder=3)
    lo, hi = np.nanmin(xs), np.nanmax(xs)
    if inverted is not None and math.isfinite(inverted):
        lo, hi = min(lo, inverted), max(hi, inverted)
    if f is not None:
        grid = np.linspace(lo, hi, 200)
        lab = "fit" + (f": {equation}" if equation else "")
        if r2 is not None:
            lab += f"  (R² = {r2:.4g})"
        ax.plot(grid, f(grid), "-", color="#333", lw=1.4, label=lab)
    if measured is not None and math.isfinite(measured):
        ax.axhline(measured, color="#c0392b", ls="--", lw=1.1, label=f"bench value {measured:.4g}")
    if inverted is not None and math.isfinite(inverted):
        yv = measured if measured is not None else (f(inverted) if f else np.nan)
        xerr = inverted_u if inverted_u is not None and math.isfinite(inverted_u) else None
        ax.errorbar([inverted], [yv], xerr=xerr, fmt="*", color="#c0392b", ms=14, capsize=4,
                    zorder=4, label=f"inversion: {x} = {inverted:.4g}"
                    + (f" ± {xerr:.2g}" if xerr else ""))
        ax.axvline(inverted, color="#c0392b", ls=":", lw=0.9)
    ax.set_xlabel(label(x))
    ax.set_ylabel(label(y))
    if title:
        ax.set_title(title, fontsize=11)
    _style(ax)
    ax.legend(fontsize=7.5, loc="upper left", frameon=True, framealpha=0.92, edgecolor="#ddd")
    return fig


def contour_figure(f, factors: list[str], bounds: dict, optimum: dict, response: str):
    """Response-surface contours for each pair of factors, the others held at the optimum
    (the paper's Fig. 13), with the optimum marked."""
    k = len(factors)
    pairs = [(i, j) for i in range(k) for j in range(i + 1, k)][:3]
    fig, axes = plt.subplots(1, len(pairs), figsize=(4.6 * len(pairs), 4.0), squeeze=False,
                             layout="constrained")
    centre = [optimum.get(n, np.mean(bounds[n])) for n in factors]
    for ax, (i, j) in zip(axes[0], pairs):
        gi = np.linspace(*bounds[factors[i]], 80)
        gj = np.linspace(*bounds[factors[j]], 80)
        A, B = np.meshgrid(gi, gj)
        args = [np.full_like(A, c) for c in centre]
        args[i], args[j] = A, B
        Z = f(*args)
        cs = ax.contourf(A, B, Z, levels=14, cmap="viridis")
        cl = ax.contour(A, B, Z, levels=cs.levels[::2], colors="white", linewidths=0.6)
        ax.clabel(cl, fontsize=7, fmt="%.3g")
        fig.colorbar(cs, ax=ax, shrink=0.85).set_label(label(response), fontsize=8)
        if factors[i] in optimum and factors[j] in optimum:
            ax.plot(optimum[factors[i]], optimum[factors[j]], "*", color="#ff4d4d", ms=15,
                    mec="white", label="optimum")
            ax.legend(fontsize=8, loc="upper right")
        ax.set_xlabel(label(factors[i]))
        ax.set_ylabel(label(factors[j]))
        others = [n for m, n in enumerate(factors) if m not in (i, j)]
        if others:
            ax.set_title(", ".join(f"{n} = {optimum.get(n, centre[factors.index(n)]):.3g}"
                                   for n in others), fontsize=9)
    return fig


def parity_figure(cmp: pd.DataFrame):
    """Predicted against measured, one panel per quantity, with both uncertainties."""
    key = (cmp["test"].astype(str) + " " if "test" in cmp else "") + cmp["quantity"].astype(str)
    panels = list(dict.fromkeys(key))
    n = len(panels)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.7 * cols, 3.6 * rows), squeeze=False,
                             layout="constrained")
    for ax, pname in zip(axes.flat, panels):
        d = cmp[key == pname]
        q = str(d["quantity"].iloc[0])
        m = pd.to_numeric(d["measured_mean"], errors="coerce")
        p = pd.to_numeric(d["predicted"], errors="coerce")
        mu = pd.to_numeric(d["measured_u"], errors="coerce") if "measured_u" in d else None
        pu = pd.to_numeric(d["predicted_u"], errors="coerce") if "predicted_u" in d else None
        flag = d["flag"].map(_truthy) if "flag" in d else pd.Series(False, index=d.index)
        for sel, col, lab in ((~flag, "#1f5fa8", "within uncertainty"),
                              (flag, "#c0392b", "flagged")):
            if sel.any():
                ax.errorbar(m[sel], p[sel], xerr=None if mu is None else mu[sel].fillna(0),
                            yerr=None if pu is None else pu[sel].fillna(0), fmt="o", ms=5,
                            color=col, capsize=3, lw=1, label=lab)
        allv = np.concatenate([m.dropna().to_numpy(), p.dropna().to_numpy()])
        if allv.size:
            lo, hi = allv.min(), allv.max()
            pad = 0.08 * (hi - lo if hi > lo else abs(hi) or 1)
            ax.plot([lo - pad, hi + pad], [lo - pad, hi + pad], "-", color="#888", lw=0.8,
                    label="y = x")
        ax.set_xlabel(label(q, f"measured {_base(q)}"))
        ax.set_ylabel(label(q, f"predicted {_base(q)}"))
        ax.set_title(pname, fontsize=10)
        _style(ax)
        ax.legend(fontsize=7, frameon=False)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    return fig


def residual_figure(cmp: pd.DataFrame, conditions: list[str], rel: pd.Series):
    """Relative error (%) against each condition, one panel per condition."""
    n = len(conditions)
    cols = min(n, 4)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(3.7 * cols, 3.3 * rows), squeeze=False,
                             layout="constrained")
    qs = list(dict.fromkeys(cmp["quantity"]))
    colors = plt.get_cmap("tab10")
    for ax, c in zip(axes.flat, conditions):
        vals = cmp[c]
        num = pd.to_numeric(vals, errors="coerce")
        categorical = num.isna().sum() > vals.isna().sum()
        if categorical:
            cats = sorted(vals.dropna().astype(str).unique())
            xpos = vals.astype(str).map({k: i for i, k in enumerate(cats)})
        for qi, q in enumerate(qs):
            sel = (cmp["quantity"] == q) & vals.notna()
            if not sel.any():
                continue
            xv = xpos[sel] + (qi - len(qs) / 2) * 0.06 if categorical else num[sel]
            ax.plot(xv, rel[sel], "o", color=colors(qi % 10), ms=5, label=str(q))
        ax.axhline(0, color="#888", lw=0.8)
        if categorical:
            ax.set_xticks(range(len(cats)))
            ax.set_xticklabels(cats)
            ax.set_xlabel(f"{c} (category)")
        else:
            ax.set_xlabel(label(c))
        ax.set_ylabel("relative error (%)")
        _style(ax)
        ax.legend(fontsize=7, frameon=False)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    return fig


def trajectory_figure(traj: pd.DataFrame, group: str | None, ycol: str):
    """Throw trajectories: lab points against simulated flights (the paper's Fig. 14)."""
    fig, ax = plt.subplots(layout="constrained", figsize=(6.4, 4.2))
    colors = plt.get_cmap("tab10")
    groups = list(dict.fromkeys(traj[group].dropna())) if group else [None]
    for gi, g in enumerate(groups):
        d = traj if g is None else traj[traj[group] == g]
        col = colors(gi % 10)
        gl = "" if g is None else f"{group} = {_num(g)}"
        for src, dd in d.groupby(d["source"] if "source" in d else pd.Series("lab", d.index)):
            first = True
            for _, r in dd.groupby("run_id"):
                r = r.sort_values("t_s") if "t_s" in r else r
                kw = dict(color=col, label=f"{src} {gl}".strip() if first else None)
                if str(src) == "sim":
                    ax.plot(r["x_mm"], r[ycol], "-", lw=1.6, **kw)
                else:
                    ax.plot(r["x_mm"], r[ycol], "o", ms=3.2, mfc="none", mew=0.9, **kw)
                first = False
    ax.set_xlabel(label("x_mm", "horizontal distance from outlet"))
    ax.set_ylabel(label(ycol, "height" if ycol != "y_mm" else "height above outlet"))
    _style(ax)
    ax.legend(fontsize=7, frameon=False, ncol=2)
    return fig


def ledger_figure(ledger: pd.DataFrame, unit: str = "%"):
    """Error per model version (the ledger): one thin line per test, the mean in bold."""
    versions = list(dict.fromkeys(ledger["version"].astype(str)))
    xpos = {v: i for i, v in enumerate(versions)}
    err = pd.to_numeric(ledger["error"], errors="coerce")
    d = ledger.assign(_x=ledger["version"].astype(str).map(xpos), _e=err)
    fig, ax = plt.subplots(layout="constrained", figsize=(7.2, 3.8))
    if "test" in d:
        for t, g in d.groupby("test"):
            m = g.groupby("_x")["_e"].mean()
            ax.plot(m.index, m.values, "o-", lw=1, ms=4, alpha=0.8, label=f"{t} (mean)")
    m = d.groupby("_x")["_e"].mean()
    ax.plot(m.index, m.values, "s-", color="black", lw=2.4, ms=6, label="all tests (mean)")
    labels = versions
    if "effects" in ledger:
        eff = ledger.drop_duplicates("version").set_index(ledger["version"].astype(str)
                                                          .drop_duplicates())["effects"]
        labels = [f"{v}\n{_short(eff.get(v, ''))}" for v in versions]
    ax.set_xticks(range(len(versions)))
    ax.set_xticklabels(labels, fontsize=8)
    ax.set_xlabel("model version (effects on)")
    ax.set_ylabel(f"error ({unit})")
    ax.set_ylim(bottom=0)
    _style(ax)
    ax.legend(fontsize=7, frameon=False)
    return fig


def parameters_figure(names, values, lows, highs, truth: dict):
    """Calibrated parameters with their intervals, the truth beside them when known."""
    fig, ax = plt.subplots(layout="constrained", figsize=(7.0, 0.36 * len(names) + 1.0))
    y = np.arange(len(names))[::-1]
    v = np.asarray(values, float)
    lo = np.asarray(lows, float)
    hi = np.asarray(highs, float)
    xerr = np.vstack([np.where(np.isfinite(lo), v - lo, 0), np.where(np.isfinite(hi), hi - v, 0)])
    ax.errorbar(v, y, xerr=xerr, fmt="o", color="#1f5fa8", capsize=4, label="calibrated")
    tv = [truth.get(n, np.nan) for n in names]
    if np.isfinite(tv).any():
        ax.plot(tv, y, "x", color="#c0392b", ms=9, mew=2, label="truth")
    ax.set_yticks(y)
    ax.set_yticklabels(names, fontsize=9)
    ax.set_xlabel("parameter value (–)")
    _style(ax)
    ax.legend(fontsize=8, frameon=False, loc="lower right")
    return fig


def _short(s, n: int = 22) -> str:
    s = "" if s is None or (isinstance(s, float) and math.isnan(s)) else str(s)
    return s if len(s) <= n else s[: n - 1] + "…"


def _base(q: str) -> str:
    for suf, _ in _SUFFIX_UNITS:
        if str(q).endswith(suf):
            return str(q)[: -len(suf)].replace("_", " ")
    return str(q).replace("_", " ")


def _num(v):
    try:
        f = float(v)
        return str(int(f)) if f == int(f) else f"{f:g}"
    except (TypeError, ValueError):
        return str(v)


def _truthy(v) -> bool:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return False
    if isinstance(v, str):
        return v.strip().lower() not in ("", "0", "false", "no", "none", "nan", "ok")
    return bool(v)
