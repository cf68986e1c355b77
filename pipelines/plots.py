"""Figures for response surfaces and sweeps (matplotlib, Agg, no pyplot state).

Figures are built on :class:`matplotlib.figure.Figure` directly, so they never open a window
and need no backend switch; ``save_*`` functions write PNG files and return their paths.

Public API
----------
contour_figure, surface_figure, sweep_figure, save_rsm_figures
"""
from __future__ import annotations

import itertools
import re
from pathlib import Path
from typing import Mapping

import numpy as np
from matplotlib.figure import Figure

__all__ = ["contour_figure", "surface_figure", "sweep_figure", "save_rsm_figures"]


def _grid(fit, x: str, y: str, fixed: Mapping[str, float] | None, bounds, n: int):
    """Coded grid over factors x, y with the others held at ``fixed`` (coded, default 0)."""
    fixed = dict(fixed or {})
    bx = bounds.get(x) if bounds else None
    by = bounds.get(y) if bounds else None
    bx = bx or (float(fit.data[x].min()), float(fit.data[x].max()))
    by = by or (float(fit.data[y].min()), float(fit.data[y].max()))
    gx, gy = np.meshgrid(np.linspace(*bx, n), np.linspace(*by, n))
    z = np.zeros((gx.size, len(fit.factors)))
    for j, f in enumerate(fit.factors):
        if f == x:
            z[:, j] = gx.ravel()
        elif f == y:
            z[:, j] = gy.ravel()
        else:
            z[:, j] = float(fixed.get(f, 0.0))
    pred = fit.predict(z).reshape(gx.shape)
    ax_x, ax_y = gx, gy
    if fit.codings is not None:
        cod = {c.name: c for c in fit.codings}
        ax_x, ax_y = cod[x].to_actual(gx), cod[y].to_actual(gy)
    return ax_x, ax_y, pred


def _opt_point(fit, optimum, x, y):
    if optimum is None:
        return None
    src = optimum.actual if (fit.codings is not None and optimum.actual) else optimum.coded
    return src[x], src[y]


def contour_figure(fit, x: str, y: str, *, fixed: Mapping[str, float] | None = None,
                   optimum=None, bounds=None, n: int = 60, levels: int = 15) -> Figure:
    """Contour plot of a fitted surface over two factors.

    Parameters
    ----------
    fit : pipelines.rsm.RSMFit
    x, y : str
        Factors on the axes; the others are held at ``fixed`` (coded units; default the
        optimum's coordinates if given, else 0).
    optimum : pipelines.rsm.Optimum, optional
        Marked with a cross.
    bounds : mapping, optional
        Factor -> (low, high), coded; default the design's range.
    n, levels : int
        Grid size and number of contour levels.
    """
    if fixed is None and optimum is not None:
        fixed = optimum.coded
    gx, gy, pred = _grid(fit, x, y, fixed, bounds, n)
    fig = Figure(figsize=(5, 4), dpi=100)
    ax = fig.add_subplot()
    cs = ax.contourf(gx, gy, pred, levels=levels, cmap="viridis")
    ax.contour(gx, gy, pred, levels=levels, colors="k", linewidths=0.4)
    fig.colorbar(cs, ax=ax, label=fit.response)
    p = _opt_point(fit, optimum, x, y)
    if p is not None:
        ax.plot(*p, "x", color="red", ms=10, mew=2, label=f"optimum {optimum.predicted:.3g}")
        ax.legend(loc="upper right", fontsize=8)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_title(f"{fit.response} ({x}, {y})")
    fig.tight_layout()
    return fig


def surface_figure(fit, x: str, y: str, *, fixed: Mapping[str, float] | None = None,
                   optimum=None, bounds=None, n: int = 40) -> Figure:
    """3-D surface plot of a fitted surface over two factors (arguments as
    :func:`contour_figure`)."""
    if fixed is None and optimum is not None:
        fixed = optimum.coded
    gx, gy, pred = _grid(fit, x, y, fixed, bounds, n)
    fig = Figure(figsize=(5.5, 4.5), dpi=100)
    ax = fig.add_subplot(projection="3d")
    ax.plot_surface(gx, gy, pred, cmap="viridis", linewidth=0, antialiased=True, alpha=0.9)
    p = _opt_point(fit, optimum, x, y)
    if p is not None:
        ax.scatter([p[0]], [p[1]], [optimum.predicted], color="red", s=40, depthshade=False)
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    ax.set_zlabel(fit.response)
    return fig


def sweep_figure(fit, x=None, y=None, *, inversion=None) -> Figure:
    """A sweep fit (``pipelines.sweep.SweepFit``) with its points and the inversion marked."""
    fig = Figure(figsize=(5, 4), dpi=100)
    ax = fig.add_subplot()
    lo, hi = fit.x_range
    xs = np.linspace(lo, hi, 200)
    label = "fit" + (f", R^2 = {fit.r2:.4f}" if np.isfinite(fit.r2) else "")
    ax.plot(xs, fit(xs), "-", label=label)
    if x is not None and y is not None:
        ax.plot(x, y, "o", label="runs")
    if inversion is not None:
        ax.axhline(inversion.y_measured, color="grey", lw=0.8, ls="--")
        ax.errorbar([inversion.value], [inversion.y_measured], xerr=[inversion.u], fmt="s",
                    color="red", label=f"{fit.x_name} = {inversion.value:.4g} +/- "
                                       f"{inversion.u:.2g}")
    ax.set_xlabel(fit.x_name)
    ax.set_ylabel(fit.y_name)
    ax.legend(fontsize=8)
    fig.tight_layout()
    return fig


def save_rsm_figures(fit, out_dir, *, optimum=None, bounds=None) -> list[Path]:
    """Write a contour and a surface PNG for every pair of factors; return the paths."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for x, y in itertools.combinations(fit.factors, 2):
        for kind, make in (("contour", contour_figure), ("surface", surface_figure)):
            fig = make(fit, x, y, optimum=optimum, bounds=bounds)
            p = out / re.sub(r"[^A-Za-z0-9_.-]", "_", f"{kind}_{x}_{y}.png")
            fig.savefig(p)
            paths.append(p)
    return paths
