"""The report's section "Calibrated parameters"."""
from __future__ import annotations

import pandas as pd

from .. import _figures as F
from .._artifacts import ArtifactError
from ._common import Missing, Ctx, _png, _float


# ================================================================ 5. final parameters
def parameters(ctx: Ctx) -> str:
    a = ctx.art
    if not a.exists("calibration.json"):
        raise Missing(["calibration.json"], "kg calibrate")
    cal = a.json("calibration.json")
    params = cal.get("parameters")
    if not isinstance(params, dict) or not params:
        raise ArtifactError("calibration.json", "no 'parameters' object "
                            "({name: {value, uncertainty, interval, pinned_by_data}})")
    truth, err = ctx.soft(a.json, "truth_params.json")
    tv = _truth_values(truth) if truth is not None else {}
    rows = []
    for n, p in params.items():
        p = p if isinstance(p, dict) else {"value": p}
        iv = p.get("interval") or [None, None]
        if not isinstance(iv, (list, tuple)) or len(iv) != 2 or any(
                v is not None and _float(v) is None for v in iv):
            raise ArtifactError("calibration.json", f"parameter {n!r}: 'interval' must be "
                                f"[low, high], found {iv!r}")
        if p.get("value") is not None and _float(p.get("value")) is None:
            raise ArtifactError("calibration.json", f"parameter {n!r}: 'value' must be a "
                                f"number, found {p.get('value')!r}")
        row = {"parameter": n, "value": _float(p.get("value")),
               "uncertainty": _float(p.get("uncertainty")),
               "interval_low": _float(iv[0]), "interval_high": _float(iv[1]),
               "pinned_by_data": p.get("pinned_by_data")}
        if p.get("source"):
            row["source"] = p.get("source")
        if tv:
            t = tv.get(n)
            row["truth"] = t
            row["value_minus_truth"] = None if t is None or row["value"] is None \
                else row["value"] - t
            lo, hi = row["interval_low"], row["interval_high"]
            row["truth_in_interval"] = (None if t is None or lo is None or hi is None
                                        else bool(lo <= t <= hi))
        rows.append(row)
    df = pd.DataFrame(rows)
    out = [err]
    if truth is None and not err:
        out.append('<p class="meta">No truth_params.json: the lab is not synthetic, so there '
                   "is no truth to show beside the calibrated values.</p>")
    out.append(ctx.doc.table(df, "parameters", "calibration.json: the calibrated parameters "
                             "(one standard uncertainty; interval as calibration.json gives it)"
                             + ("; truth from truth_params.json." if tv else ".")))
    nan = float("nan")
    fig = F.parameters_figure(
        list(df["parameter"]), df["value"].astype(float).fillna(nan),
        [x if x is not None else (v - u if v is not None and u is not None else nan)
         for x, v, u in zip(df["interval_low"], df["value"], df["uncertainty"])],
        [x if x is not None else (v + u if v is not None and u is not None else nan)
         for x, v, u in zip(df["interval_high"], df["value"], df["uncertainty"])], tv)
    out.append(_png(ctx, fig, "Calibrated parameters with their intervals"
                    + (" and the truth (crosses)." if tv else ".")))
    others = cal.get("other_calibrators")
    if isinstance(others, dict) and others:
        rows = []
        main = cal.get("method", "main")
        for n, p in params.items():
            r = {"parameter": n, f"{main}_value": _float((p or {}).get("value"))
                 if isinstance(p, dict) else _float(p)}
            for k, o in others.items():
                op = (o.get("parameters") or {}).get(n) if isinstance(o, dict) else None
                r[f"{k}_value"] = _float(op.get("value")) if isinstance(op, dict) else None
                r[f"{k}_uncertainty"] = _float(op.get("uncertainty")) \
                    if isinstance(op, dict) else None
            if n in tv:
                r["truth"] = tv[n]
            rows.append(r)
        nsim = {"parameter": "n_simulations", f"{main}_value": _float(cal.get("n_simulations"))}
        for k, o in others.items():
            nsim[f"{k}_value"] = _float(o.get("n_simulations")) if isinstance(o, dict) else None
        rows.append(nsim)
        out.append("<h4>Other calibrators</h4>")
        out.append(ctx.doc.table(pd.DataFrame(rows), "parameters_other_calibrators",
                                 "calibration.json other_calibrators: the same lab calibrated "
                                 "another way, and the number of simulations each needed."))
    return "".join(out)


def _truth_values(truth: dict) -> dict:
    t = truth.get("parameters", truth) if isinstance(truth.get("parameters"), dict) else truth
    out = {}
    for k, v in t.items():
        if isinstance(v, dict):
            v = v.get("value")
        if _float(v) is not None:
            out[k] = _float(v)
    return out
