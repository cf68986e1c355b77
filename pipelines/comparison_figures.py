"""The figures of ``kg compare`` (``comparison.compare_folder`` writes them to ``OUT/figures``):
parity, residuals against each condition, throw overlays, bounce series, the ledger."""
from __future__ import annotations

from pathlib import Path


def write_figures(folder: Path, res, model, traj) -> list[Path]:
    """Parity, residual-vs-condition, throw overlays and bounce series PNGs in ``folder``."""
    import matplotlib
    matplotlib.use("Agg")
    folder.mkdir(parents=True, exist_ok=True)
    out = [parity_plot(res.table, folder / "parity.png")]
    out += residual_plots(res.table, folder)
    if model.throws:
        out.append(throw_overlays(model, traj, folder / "throw_overlays.png"))
    if model.bounce:
        out.append(bounce_series(model, traj, folder / "bounce_series.png"))
    return out


def ledger_plot(led, path):
    """RMS relative error per model version, in the order the versions were compared: the
    mean over conditions per test and over all tests, with the version's label."""
    import matplotlib.pyplot as plt

    from pipelines.ledger import summary

    sm = summary(led)
    fig, ax = plt.subplots(figsize=(5.5, 3.2))
    x = range(len(sm))
    for test, g in led.groupby("test"):
        m = g.groupby("version", sort=False)["error"].mean().reindex(sm["version"])
        ax.plot(x, 100 * m.to_numpy(float), "o-", lw=1, ms=4, label=f"{test}")
    ax.plot(x, 100 * sm["error"].to_numpy(float), "s-", color="k", lw=2, label="all tests")
    ax.set_xticks(list(x))
    ax.set_xticklabels([f"{v}\n{lab}" for v, lab in zip(sm["version"], sm["label"])],
                       fontsize=7)
    ax.set_ylabel("RMS relative error, %")
    ax.set_ylim(bottom=0)
    ax.set_title("ledger: error per model version", fontsize=9)
    ax.legend(fontsize=7)
    return _save(fig, path)


def parity_plot(t, path, title="Model against measurement"):
    """Predicted against measured per quantity family, scaled to the measured value, with
    one-standard-uncertainty bars; flagged observables in red."""
    import matplotlib.pyplot as plt
    import numpy as np

    fam = t["quantity"].str.replace(r"_at_\d+mm", "_at_x", regex=True)
    groups = list(dict.fromkeys(fam))
    fig, axes = plt.subplots(1, len(groups), figsize=(3.2 * len(groups), 3.2), squeeze=False)
    for ax, g in zip(axes[0], groups):
        d = t[fam == g]
        m, p = d["measured_mean"].to_numpy(float), d["predicted"].to_numpy(float)
        for flag, col in ((False, "tab:blue"), (True, "tab:red")):
            s = d["flag"].to_numpy(bool) == flag
            ax.errorbar(m[s], p[s], xerr=d["measured_u"].to_numpy(float)[s],
                        yerr=d["predicted_u"].fillna(0).to_numpy(float)[s], fmt="o", ms=3,
                        color=col, lw=0.8, label="flagged" if flag else "within u")
        lo, hi = np.nanmin([m.min(), np.nanmin(p)]), np.nanmax([m.max(), np.nanmax(p)])
        ax.plot([lo, hi], [lo, hi], "k-", lw=0.6)
        ax.set_title(g, fontsize=9)
        ax.set_xlabel("measured")
        ax.set_ylabel("predicted")
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    return _save(fig, path)


def residual_plots(t, folder):
    """z-score of each observable against each numeric condition variable."""
    import matplotlib.pyplot as plt
    import pandas as pd

    from pipelines.compare import parse_condition

    conds = pd.DataFrame([parse_condition(c) for c in t["condition"]], index=t.index)
    paths = []
    for var in conds.columns:
        x = pd.to_numeric(conds[var], errors="coerce")
        if x.notna().sum() < 2:
            continue
        fig, ax = plt.subplots(figsize=(5, 3.2))
        fam = t["quantity"].str.replace(r"_at_\d+mm", "_at_x", regex=True)
        for g in dict.fromkeys(fam):
            s = (fam == g) & x.notna()
            ax.plot(x[s], t["z"][s], "o", ms=3, label=g)
        ax.axhline(0, color="k", lw=0.6)
        ax.set_xlabel(var)
        ax.set_ylabel("z = (model - lab) / u")
        ax.legend(fontsize=7)
        fig.tight_layout()
        p = folder / f"residual_vs_{var}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        paths.append(p)
    return paths


def throw_overlays(model, traj, path, n_max=8):
    """Measured points against the model's flight from the same measured launch state; the gap
    between them shaded."""
    import matplotlib.pyplot as plt
    import numpy as np

    from pipelines.models import _effects_list, flight

    obs = model.throws[:n_max]
    fig, ax = plt.subplots(figsize=(7, 3.6))
    effects = _effects_list(model.base, None, {})
    for i, o in enumerate(obs):
        g = traj[traj["run_id"] == o.run_id]
        c = f"C{i % 10}"
        ax.plot(g["x_mm"], g["y_mm"], "o", ms=2.5, color=c, label=f"{o.run_id} lab")
        tr = flight(effects, o.x0, o.y0, o.vx, o.vy, t0=o.t0, z_end_mm=-o.drop_mm)
        ax.plot(tr[:, 1], tr[:, 2], "-", color=c, lw=1)
        xm = g["x_mm"].to_numpy(float)
        ym = g["y_mm"].to_numpy(float)
        ok = (xm >= tr[0, 1]) & (xm <= tr[-1, 1])
        ax.fill_between(xm[ok], ym[ok], np.interp(xm[ok], tr[:, 1], tr[:, 2]), color=c,
                        alpha=0.25, lw=0)
    ax.axhline(-obs[0].drop_mm if obs else 0, color="k", lw=0.6, ls=":")
    ax.set_xlabel("x from the outlet, mm")
    ax.set_ylabel("y, mm")
    ax.set_title("throws: lab points, model flight from the measured launch (gap shaded)",
                 fontsize=9)
    ax.legend(fontsize=6, ncol=2)
    return _save(fig, path)


def bounce_series(model, traj, path):
    """Measured height-time series of each bounce beside the model's fall and rebound (free
    flight to the first touch, then the rise to the DEM's rebound apex)."""
    import matplotlib.pyplot as plt
    import numpy as np

    from pipelines.models import _effects_list, bounce_e_tilts

    fig, ax = plt.subplots(figsize=(6, 3.6))
    p = model.params_for({})
    effects = _effects_list(p, None, {})
    b = traj[traj["test"] == "bounce"]
    for i, c in enumerate(model.bounce):
        col = f"C{i % 10}"
        runs = [r for r in b["run_id"].unique()
                if f"_{c.surface}_" in r and f"_{c.H0_mm:g}_" in r]
        for r in runs[:1]:
            g = b[b["run_id"] == r]
            h = g["height_mm"].to_numpy(float)
            t = g["t_s"].to_numpy(float)
            ax.plot(t, h, ".", ms=2, color=col, label=f"lab {c.surface} {c.H0_mm:g} mm")
            # the model's e for the condition's drops at their measured tilts (as the
            # comparison's), its rebound height from e = sqrt(H1 / H0)
            e, _ = bounce_e_tilts(c, p, effects)
            H1 = e * e * c.H0_mm
            # model: fall from the release to the touch, rise to H1 (free flight, g only),
            # the touch placed where the lab's height first reaches the surface
            near = np.flatnonzero(h < 0.02 * c.H0_mm + 1.0)
            if not len(near):
                continue
            tc = t[int(near[0])]
            tf = np.linspace(tc - np.sqrt(2 * c.H0_mm / 1000 / 9.81), tc, 50)
            v1 = np.sqrt(2 * 9.81 * H1 / 1000)
            tr = np.linspace(tc, tc + 2 * v1 / 9.81, 50)
            ax.plot(np.r_[tf, tr], np.r_[c.H0_mm - 0.5 * 9.81 * (tf - tf[0]) ** 2 * 1000,
                                         (v1 * (tr - tc) - 0.5 * 9.81 * (tr - tc) ** 2) * 1000],
                    "-", color=col, lw=1)
    ax.set_xlabel("t, s")
    ax.set_ylabel("height, mm")
    ax.set_title("bounces: lab (points) and model (lines)", fontsize=9)
    ax.legend(fontsize=6)
    return _save(fig, path)


def _save(fig, path):
    """Lay the figure out, write it as a PNG at 90 dpi, close it; returns ``path``."""
    import matplotlib.pyplot as plt
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
