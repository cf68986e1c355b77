"""Measure the quick DEM's sensitivities for the identifiability plan (no lab needed).

Central differences of every planned observable in each of the six contact parameters at
the DEM campaign's start values (pipelines/data/campaign_dem.toml), +-10 % of each
parameter's box, on common seeds (the same seed and release tilt on both sides), and each
observable's trial scatter from three seeds at the start values. Writes
pipelines/data/sensitivity_dem_quick.csv (test, condition, observable, parameter,
per_unit, noise_sd, n_runs, source) which ``pipelines.identifiability.plan_identifiability``
reads before any campaign run.

    NUMBA_NUM_THREADS=1 PYTHONPATH=$PWD python3 bench/sensitivity_prior.py [--tests slope,bounce,throw]

The pile's rows come from the stacking design of docs/virtual_tests.md (12 quick piles, R^2
0.94 / 0.91) and are written by this script as constants with that source. Last line: the
figure (rows written) and the CPU other processes used (kgsim.sysload).
"""
from __future__ import annotations

import argparse
import math
import sys
import os
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from kgsim.experiments import Params, simulate  # noqa: E402
from pipelines.campaign.config import load_campaign  # noqa: E402
from pipelines.campaign.observables import bounce_extras  # noqa: E402

OUT = ROOT / "pipelines" / "data" / "sensitivity_dem_quick.csv"

# (test, condition for the CSV, conditions for simulate, observables, parameters, seeds)
PLAN = {
    "slope": [(f"orientation={o}", {"orientation": o}, ["angle_deg"], None, (0, 1, 2))
              for o in ("transverse", "longitudinal", "oblique")],
    "bounce": [(f"surface={s};release_height_mm=350", {"surface": s, "release_height_mm": 350},
                ["H1_mm", "rebound_spin_deg_s"], None, (0, 1, 2)) for s in ("steel", "stalk")],
    "throw": [("rpm=500", {"rpm": 500}, ["distance_mm", "launch_speed_mps", "launch_angle_deg"],
               ["stalk_steel_csf", "stalk_steel_crf", "stalk_steel_cr"], (0, 1))],
    # the rolling onset (kgsim.experiments.roll): a steel-plate trial has no stalk-stalk
    # contact and a rails trial no steel one, so only its own pair's three parameters enter
    "roll": [("surface=steel", {"surface": "steel"}, ["roll_onset_deg"],
              ["stalk_steel_crf", "stalk_steel_csf", "stalk_steel_cr"], (0, 1, 2)),
             ("surface=stalk", {"surface": "stalk"}, ["roll_onset_deg"],
              ["stalk_stalk_crf", "stalk_stalk_csf", "stalk_stalk_cr"], (0, 1, 2, 3, 4, 5))],
}
# the rolling onset is measured where the stalk rolls: its static friction above the onset's
# tangent (0.45-0.62 on steel, 0.44-0.50 on rails over the boxes); at the campaign's start
# (0.40) it slides first. The roll rows are taken at these static frictions
ROLL_AT = {"stalk_steel_csf": 0.65, "stalk_stalk_csf": 0.60}
TILTS = (-20.0, 5.0, 25.0)       # bounce release tilts (deg), one per seed, replayed on both sides

# the stacking design of docs/virtual_tests.md ("The design (12 runs ...)"): coded slopes per
# half-range over the DEM box; residual about the surface as the trial scatter
PILE_SRC = "docs/virtual_tests.md stacking design (12 quick DEM piles), coded slope / half-range"
PILE = [("angle_deg", {"stalk_stalk_csf": 7.3 / 0.20, "stalk_stalk_crf": 3.7 / 0.095,
                       "stalk_steel_crf": 4.6 / 0.15}, 2.6),
        ("funnel_empty_s", {"stalk_stalk_csf": 0.109 / 0.20, "stalk_stalk_crf": 0.023 / 0.095,
                            "stalk_steel_crf": 0.065 / 0.15}, 0.026)]


NOISE_SEEDS = (10, 11, 12)   # trial scatter at one tilt (the campaign replays the lab's tilts)


def values(test, cond, params, seed, obs):
    c = dict(cond)
    if test == "bounce":
        # the differences average over tilts; the scatter is at one tilt (the drop point on
        # the row, drawn from the seed, is what a replayed drop does not share with the lab)
        c["orientation"] = (TILTS[0] if seed in NOISE_SEEDS else TILTS[seed % len(TILTS)], 0.0)
    rec = simulate(test, c, Params.from_dict(params), seed=seed, quick=True)
    if not rec:
        return {o: math.nan for o in obs}
    row = rec.to_row()
    if test == "bounce":
        row.update(bounce_extras(rec))
    return {o: float(row.get(o, math.nan)) for o in obs}


def main(argv=None):
    from kgsim.sysload import busy_cpu_s
    b0 = busy_cpu_s()
    own0 = sum(os.times()[:4])          # this process and its children
    ap = argparse.ArgumentParser()
    ap.add_argument("--tests", default="slope,bounce,throw,roll")
    a = ap.parse_args(argv)
    camp = load_campaign(ROOT / "pipelines" / "data" / "campaign_dem.toml")
    start, bounds = camp.start(), camp.bounds()
    rows = []
    t0 = time.perf_counter()
    for test in a.tests.split(","):
        for cname, cond, obs, pars, seeds in PLAN[test]:
            pars = pars or list(start)
            start = dict(camp.start(), **(ROLL_AT if test == "roll" else {}))
            base = [values(test, cond, start, s, obs)
                    for s in (NOISE_SEEDS if test == "bounce" else seeds)]
            noise = {o: float(np.nanstd([b[o] for b in base], ddof=1)) for o in obs}
            for p in pars:
                h = 0.1 * (bounds[p][1] - bounds[p][0])
                lo_, hi_ = max(bounds[p][0], start[p] - h), min(bounds[p][1], start[p] + h)
                d = {o: [] for o in obs}
                for s in seeds[:2]:
                    up = values(test, cond, {**start, p: hi_}, s, obs)
                    dn = values(test, cond, {**start, p: lo_}, s, obs)
                    for o in obs:
                        d[o].append((up[o] - dn[o]) / (hi_ - lo_))
                for o in obs:
                    rows.append({"test": test, "condition": cname, "observable": o,
                                 "parameter": p, "per_unit": float(np.nanmean(d[o])),
                                 "noise_sd": noise[o], "n_runs": 2 * len(d[o]) + len(seeds),
                                 "source": "bench/sensitivity_prior.py (quick DEM, central "
                                           "differences +-10 % of the box on common seeds)"})
                print(f"{test} {cname} {p}: " + ", ".join(
                    f"{o} {np.nanmean(d[o]):.4g}/unit (sd {noise[o]:.3g})" for o in obs),
                    flush=True)
    for o, g, sd in PILE:
        for p, v in g.items():
            rows.append({"test": "pile", "condition": "", "observable": o, "parameter": p,
                         "per_unit": v, "noise_sd": sd, "n_runs": 12, "source": PILE_SRC})
    df = pd.DataFrame(rows)
    if OUT.is_file():       # keep the rows of tests not rerun
        old = pd.read_csv(OUT, keep_default_na=False)
        df = pd.concat([old[~old["test"].isin(df["test"].unique())], df], ignore_index=True)
    df.to_csv(OUT, index=False)
    wall = time.perf_counter() - t0
    # what the machine was busy with beyond this process since the start (process_time
    # alone counts this process's imports before it and none of its workers)
    other = max(0.0, busy_cpu_s() - b0 - (sum(os.times()[:4]) - own0))
    print(f"sensitivity rows {len(df)} written to {OUT.name} in {wall:.0f} s; CPU used by other "
          f"processes {other:.0f} s over the run")


if __name__ == "__main__":
    main()
