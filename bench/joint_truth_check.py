"""A DEM-made lab's observables against fresh DEM runs at its truth, and the joint
calibration's surrogates beside them: which side is wrong when a calibration misses.

For a lab made by ``kg synth LAB --from-dem`` (its ``dem_params.json`` holds the truth) and
the folder ``kg calibrate LAB -o CAL --campaign joint`` wrote: replays each bounce surface's
drops at the truth through the calibration's own bench (``pipelines.lab_bench.LabDEMBench``,
the lab's measured release tilts from ``CAL/measurements.csv`` and ``trajectories.csv``), runs
``--piles`` piles at the truth on fresh seeds, and prints per observable the lab's mean and
``u`` (``CAL/lab_summary.csv``), the fresh runs' mean, and the surrogate at the estimate
(``CAL/tables/gp_fit.csv``). A lab mean far from the fresh runs is a model/lab mismatch (or a
measurement bias: the DEM's own values are in ``LAB/truth.csv``); fresh runs near the lab but
a surrogate far from both is the surrogate. Last line: the largest |lab - fresh| / u and the
CPU other processes used (``kgsim.sysload``).

    python3 bench/joint_truth_check.py LAB CAL --piles 2
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

PARAMS = ("stalk_steel_csf", "stalk_steel_cr", "stalk_stalk_cr", "stalk_stalk_csf",
          "stalk_stalk_crf", "stalk_steel_crf")
BOUNCE_OBS = ("H1_mm", "rebound_vx_mps", "rebound_spin_deg_s")
PILE_OBS = {"angle_deg": "angle_views_mean_deg", "funnel_empty_s": "funnel_empty_s"}


def main(argv=None) -> int:
    import numpy as np
    import pandas as pd

    from kgsim.sysload import busy_cpu_s
    from pipelines.campaign.spec import RunSpec
    from pipelines.lab_bench import LabDEMBench, release_tilts

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("lab")
    ap.add_argument("cal")
    ap.add_argument("--piles", type=int, default=2, help="fresh piles at the truth")
    ap.add_argument("--seed", type=int, default=7700, help="first seed of the fresh runs")
    a = ap.parse_args(argv)
    lab, cal = Path(a.lab), Path(a.cal)
    need = [lab / "dem_params.json", cal / "measurements.csv", cal / "lab_summary.csv"]
    missing = [str(p) for p in need if not p.is_file()]
    if missing:
        print(f"joint_truth_check: missing {', '.join(missing)} (a --from-dem lab and its "
              "kg calibrate folder); nothing to check")
        return 0
    t0, busy0, own0 = time.perf_counter(), busy_cpu_s(), time.process_time()
    truth = {k: float(v) for k, v in json.loads((lab / "dem_params.json").read_text())
             ["params"].items() if k in PARAMS}
    meas = pd.read_csv(cal / "measurements.csv")
    traj = cal / "trajectories.csv"
    tilts = release_tilts(meas, pd.read_csv(traj)) if traj.is_file() else ()
    bench = LabDEMBench(bounce_tilts=tuple(tilts))
    summ = pd.read_csv(cal / "lab_summary.csv", keep_default_na=False)
    fit = cal / "tables" / "gp_fit.csv"
    fit = pd.read_csv(fit, keep_default_na=False) if fit.is_file() else None
    rows = []

    def lab_row(test, obs, cond_has):
        s = summ[(summ.test == test) & (summ.observable == obs)]
        s = s[s.condition.astype(str).str.contains(cond_has, regex=False)]
        if s.empty:
            return math.nan, math.nan
        r = s.iloc[0]
        u = math.sqrt(float(r["std"]) ** 2 / max(float(r["n"]), 1.0)
                      + float(r.get("u_instr", 0.0) or 0.0) ** 2)
        return float(r["mean"]), u

    def surrogate(test, obs, cond_has):
        if fit is None:
            return math.nan
        s = fit[(fit.test == test) & (fit.observable == obs)]
        s = s[s.condition.astype(str).str.contains(cond_has, regex=False)]
        return float(s.iloc[0]["surrogate"]) if len(s) else math.nan

    for surf, h0, tt in tilts:
        cond = {"surface": surf, "release_height_mm": float(h0)}
        res = [bench(RunSpec("bounce", cond, truth, i, {"quick": True}))
               for i in range(len(tt))]     # seed i replays tilt i (LabDEMBench.tilt_for)
        for o in BOUNCE_OBS:
            v = np.array([r.get(o, math.nan) for r in res], float)
            m, u = lab_row("bounce", o, f"surface={surf}")
            rows.append((f"bounce {surf} {o}", m, u, float(np.nanmean(v)),
                         int(np.isfinite(v).sum()), surrogate("bounce", o, f"surface={surf}")))
    piles = []
    for i in range(a.piles):
        try:
            piles.append(bench(RunSpec("pile", {}, truth, a.seed + i, {"quick": True})))
        except RuntimeError as exc:        # a jammed funnel: not a pile test
            print(f"pile seed {a.seed + i}: {exc}")
    for o, so in PILE_OBS.items():
        v = np.array([p.get(so, math.nan) for p in piles], float)
        m, u = lab_row("pile", o, "")
        rows.append((f"pile {o}", m, u, float(np.nanmean(v)) if len(v) else math.nan,
                     int(np.isfinite(v).sum()), surrogate("pile", o, "")))
    print(f"{'observable':34s} {'lab':>10s} {'u':>8s} {'fresh@truth':>12s} {'n':>3s} "
          f"{'surrogate@est':>14s}")
    worst = 0.0
    for name, m, u, f, n, s in rows:
        print(f"{name:34s} {m:10.4g} {u:8.3g} {f:12.4g} {n:3d} {s:14.4g}")
        if u > 0 and math.isfinite(f) and math.isfinite(m):
            worst = max(worst, abs(m - f) / u)
    # the machine's busy CPU less this process's own
    other = max(busy_cpu_s() - busy0 - (time.process_time() - own0), 0.0)
    print(f"largest |lab - fresh runs at the truth| / u: {worst:.2f} "
          f"({time.perf_counter() - t0:.0f} s; other processes used {other:.0f} CPU s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
