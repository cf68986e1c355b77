"""Coverage of the diagnosis' 95 % intervals on held-out labs it was not tuned on.

Labs from ``pipelines.heldout`` (an independent renderer: its own drag, jet, lift and
restitution physics and a filmed lab's errors) with seeds and camera set-ups the tests do not
use. Per group of observables (throw heights and times at the stations, throw distance,
bounce e):

* ``truth``: how often the measured value's 95 % interval (measured u: the vision's, the
  pooled track residuals, the pooled repeat scatter) holds the renderer's true value;
* ``predictive``: how often the 95 % interval of the diagnosed model's prediction (the
  measured u, the launch state's propagated covariance and the fitted model discrepancy) holds
  the measured value, for the model the diagnosis settles on (the baseline, or the effect it
  found). Bounce folders are scored for ``truth`` only (their DEM replay takes minutes).

Target: 90-98 % for each. The last line is the figure (the smallest and largest coverage),
with the CPU other processes used during the run (kgsim.sysload).

    PYTHONPATH=$PWD python3 bench/diagnosis_coverage.py [--seeds 3]
"""
from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np
import pandas as pd

Z95 = 1.959963984540054


def _predictive(table, traj, d, model, observed):
    from pipelines.compare import compare
    from pipelines.uncertainty import blocks_for, quantity_group

    if d.status == "found":
        r = d.ranked[0]
        t = compare(observed, model(r["refitted_baseline"], r["effect"], r["parameters"]),
                    with_trends=False).table
        em = r["error_model"]
    else:
        t = compare(observed, model(d.baseline["params"], None, {}), with_trends=False).table
        em = d.baseline["error_model"]
    b = blocks_for(t, model)
    sd = {g["group"]: g["discrepancy_sd"] for g in em["groups"]}
    out = []
    var = np.zeros(len(t))
    for ii, C in zip(b.idx, b.cov):
        var[ii] = np.diag(C)
    for i, row in t.iterrows():
        g = quantity_group(row["test"], row["quantity"])
        u = math.sqrt(var[i] + sd.get(g, 0.0) ** 2)
        err = row["predicted"] - row["measured_mean"]
        if math.isfinite(err):
            out.append({"group": g, "kind": "predictive", "covered": abs(err) <= Z95 * u})
    return out


def _truth(observed, truth):
    from pipelines.uncertainty import quantity_group

    out = []
    tr = truth.set_index("run_id")
    for _, row in observed.iterrows():
        g = quantity_group(row["test"], row["quantity"])
        if row["test"] == "throw":
            rid = row["condition"].split("run=")[-1]
            if rid not in tr.index or row["quantity"] not in tr.columns:
                continue
            true = tr.loc[rid, row["quantity"]]
        else:
            h = float(row["condition"].split("release_height_mm=")[-1])
            ids = [r for r in tr.index if r.startswith(f"bounce_steel_{h:g}_")]
            true = tr.loc[ids, "e"].mean()
        if np.isfinite(true):
            out.append({"group": g, "kind": "truth",
                        "covered": abs(row["mean"] - true) <= Z95 * row["u"]})
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3, help="seeds per effect and set-up")
    a = ap.parse_args(argv)
    from kgsim.experiments import Params
    from kgsim.sysload import busy_cpu_s
    from pipelines.diagnosis import run_diagnosis
    from pipelines.heldout import heldout_lab
    from pipelines.models import lab_model

    b0, c0, w0 = busy_cpu_s(), time.process_time(), time.perf_counter()
    rows = []
    for effect in (None, "drag", "jet", "lift", "restitution"):
        for setup in "abc":
            for k in range(a.seeds):
                seed = 500 + 10 * k
                tests = ("bounce",) if effect == "restitution" else ("throw",)
                table, traj, truth = heldout_lab(effect, setup, seed, tests)
                observed, _ = lab_model((table, traj), Params())
                got = _truth(observed, truth)
                status = ""
                if effect != "restitution":
                    d, obs, model, _ = run_diagnosis(table, traj, Params())
                    got += _predictive(table, traj, d, model, obs)
                    status = d.status
                for g in got:
                    g.update(effect=effect or "none", setup=setup, seed=seed)
                rows += got
                print(f"  {effect or 'none':<12} set-up {setup} seed {seed}: {status or '-':<16}"
                      f" {len(got)} intervals", flush=True)
    df = pd.DataFrame(rows)
    tab = (df.groupby(["group", "kind"])["covered"].agg(["mean", "size"])
           .rename(columns={"mean": "coverage", "size": "n"}).reset_index())
    tab["coverage_pct"] = 100 * tab["coverage"]
    print()
    print(tab[["group", "kind", "n", "coverage_pct"]].to_string(
        index=False, float_format=lambda x: f"{x:.1f}"))
    own = time.process_time() - c0
    other = max(0.0, busy_cpu_s() - b0 - own)
    lo, hi = tab["coverage_pct"].min(), tab["coverage_pct"].max()
    ok = "within" if 90 <= lo and hi <= 98 else "OUTSIDE"
    print(f"coverage of 95 % intervals on held-out labs: {lo:.1f}-{hi:.1f} % over "
          f"{len(tab)} groups ({ok} the 90-98 % target; {time.perf_counter() - w0:.0f} s, own "
          f"CPU {own:.0f} s, other processes {other:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
