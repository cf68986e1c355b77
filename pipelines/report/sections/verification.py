"""The report's section "Verification: bench against simulation"."""
from __future__ import annotations

import pandas as pd

from .. import _figures as F
from .._artifacts import ArtifactError
from .._html import note
from ._common import Missing, Ctx, _png


# ================================================================ 4. verification
def verification(ctx: Ctx) -> str:
    a = ctx.art
    conf = _confirmation(ctx) if not a.exists("verification.csv") else None
    if not a.exists("verification.csv") and not a.exists("trajectories.csv") and conf is None:
        raise Missing(["verification.csv", "trajectories.csv"], "kg calibrate")
    out = []
    v, err = ctx.soft(a.csv, "verification.csv")
    out.append(err)
    if v is None and conf is not None:
        v = conf
        out.append('<p class="meta">No verification.csv: the table is calibration.json\'s '
                   "confirmation runs (simulation at the calibrated parameters against the "
                   "lab, per step and condition).</p>")
    if v is not None:
        v = v.copy()
        b = pd.to_numeric(v["bench"], errors="coerce")
        sim = pd.to_numeric(v["simulation"], errors="coerce")
        v["recomputed_pct"] = 100 * (sim - b).abs() / b.abs()
        if "rel_error_pct" not in v.columns:
            v["rel_error_pct"] = v.pop("recomputed_pct")
            out.append(note("verification.csv has no rel_error_pct column: computed as "
                            "100 |simulation - bench| / |bench|.", "missing"))
        out.append(ctx.doc.table(v, "verification", "Bench against simulation at the "
                                 "calibrated parameters (as the paper's Table 9); recomputed_pct"
                                 " = 100 |simulation - bench| / bench, as a check."))
    elif not err:
        ctx.absent.append("verification.csv")
    t, err = ctx.soft(a.csv, "trajectories.csv")
    out.append(err)
    if t is not None and "x_mm" in t.columns and t["x_mm"].notna().any():
        out.append(_trajectories(ctx, t))
    elif t is not None:
        out.append("<p>No throw trajectories in this lab folder.</p>")
    elif not err:
        ctx.absent.append("trajectories.csv")
    return "".join(out)


def _confirmation(ctx: Ctx) -> pd.DataFrame | None:
    """calibration.json's ``confirmation`` list as a verification table, or None."""
    try:
        cal = ctx.art.json("calibration.json") if ctx.art.exists("calibration.json") else None
    except ArtifactError:
        return None
    rows = (cal or {}).get("confirmation")
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        return None
    c = pd.DataFrame(rows)
    if not {"lab_mean", "sim_mean"} <= set(c.columns):
        return None
    out = pd.DataFrame({"test": c.get("test"), "condition": c.get("condition"),
                        "quantity": c.get("observable"), "bench": c["lab_mean"],
                        "simulation": c["sim_mean"]})
    for k in ("rel_error_pct", "lab_u", "sim_std", "n_sim", "step"):
        if k in c.columns:
            out[k] = c[k]
    return out


def _trajectories(ctx: Ctx, t: pd.DataFrame) -> str:
    out = []
    t = t.copy()
    m = None
    if ctx.art.exists("measurements.csv"):
        try:
            m = ctx.art.csv("measurements.csv")
        except ArtifactError:
            m = None
    if "test" not in t.columns and m is not None:
        t = t.merge(m[["run_id", "test"]].drop_duplicates("run_id"), on="run_id", how="left")
    throws = t[t["test"].astype(str) == "throw"] if "test" in t.columns else t
    ycol = "y_mm" if "y_mm" in t.columns else ("height_mm" if "height_mm" in t.columns else None)
    if len(throws) and ycol is not None:
        if "rpm" not in throws.columns and m is not None and "rpm" in m.columns:
            throws = throws.merge(m[["run_id", "rpm"]].drop_duplicates("run_id"), on="run_id",
                                  how="left")
        group = "rpm" if "rpm" in throws.columns and throws["rpm"].notna().any() else None
        has_sim = "source" in throws.columns and (throws["source"].astype(str) == "sim").any()
        out.append(_png(ctx, F.trajectory_figure(throws, group, ycol),
                        "Throw trajectories: lab points (open circles) against simulated "
                        "flights (lines) at each plate speed (as the paper's Fig. 14)."
                        if has_sim else "Throw trajectories measured in the lab, per plate "
                        "speed; trajectories.csv holds no simulated flight (source 'sim')."))
    if "test" in t.columns and "height_mm" in t.columns and "t_s" in t.columns:
        bo = t[t["test"].astype(str) == "bounce"]
        if len(bo):
            out.append(_png(ctx, _bounce_figure(bo), "Bounce: height of the stalk's centroid "
                            "against time, lab and simulation."))
    if not out:
        return ""
    return (ctx.h3("verification-trajectories", "Trajectories") + '<div class="row">'
            + "".join(out) + "</div>")


def _bounce_figure(bo: pd.DataFrame):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(layout="constrained", figsize=(5.6, 3.8))
    src = bo["source"].astype(str) if "source" in bo.columns else pd.Series("lab", bo.index)
    colors = {"lab": "#1f5fa8", "sim": "#c0392b"}
    for s in dict.fromkeys(src):
        ids = list(dict.fromkeys(bo.loc[src == s, "run_id"]))[:4]
        for j, rid in enumerate(ids):
            r = bo[bo["run_id"] == rid].sort_values("t_s")
            ax.plot(r["t_s"], r["height_mm"], "-" if s == "sim" else ".",
                    color=colors.get(s, "#555"), lw=1.2, ms=3, alpha=0.85,
                    label=s if j == 0 else None)
    ax.set_xlabel(F.label("t_s", "time"))
    ax.set_ylabel(F.label("height_mm", "height of centroid"))
    F._style(ax)
    ax.legend(fontsize=8, frameon=False)
    return fig
