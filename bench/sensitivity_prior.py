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
    "bounce": [("surface=steel;release_height_mm=350", {"surface": "steel", "release_height_mm": 350},
                ["H1_mm", "rebound_spin_deg_s"], None, (0, 1, 2)),
               # the stalk row: its rebound's horizontal speed too (not the second bounce: two
               # of sixteen drops at one tilt made one), only the stalk-stalk pair's three
               # parameters (a stalk-row drop has no steel contact), twelve seeds and +-25 %
               # of the box for the differences (a drop scatters 24 mm of H1 from where it
               # lands on the crest: +-10 % on six seeds left H1's slope in the restitution
               # at 195 +- 64 per unit, the spin's at 3844 +- 2300)
               ("surface=stalk;release_height_mm=350", {"surface": "stalk", "release_height_mm": 350},
                ["H1_mm", "rebound_spin_deg_s", "rebound_vx_mps"],
                ["stalk_stalk_cr", "stalk_stalk_csf", "stalk_stalk_crf"], tuple(range(12)))],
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
# the stalk row's scatter at one tilt, and the correlation of its observables from one drop to
# the next (NOISE_CORR_OUT): sixteen seeds (three give an sd to +-50 %)
STALK_NOISE_SEEDS = tuple(range(10, 26))
# the replayed tilt's measurement error moves every observable of a drop at once, by its slope
# in the tilt (a row ``parameter = release_tilt_deg``, per degree: central differences of
# +-TILT_STEP on common seeds at the difference seeds' tilts)
TILT_STEP = 1.0
NOISE_CORR_OUT = ROOT / "pipelines" / "data" / "noise_corr_dem_quick.csv"


def values(test, cond, params, seed, obs):
    c = dict(cond)
    if test == "bounce":
        # the differences average over tilts; the scatter is at one tilt (the drop point on
        # the row, drawn from the seed, is what a replayed drop does not share with the lab)
        t = TILTS[0] if seed >= NOISE_SEEDS[0] else TILTS[seed % len(TILTS)]
        c["orientation"] = (t + c.pop("_tilt_shift", 0.0), 0.0)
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
    ap.add_argument("--only", default="", help="rerun only the conditions whose name holds "
                    "this text (e.g. surface=stalk); the other rows are kept")
    a = ap.parse_args(argv)
    camp = load_campaign(ROOT / "pipelines" / "data" / "campaign_dem.toml")
    start, bounds = camp.start(), camp.bounds()
    rows, corr_rows, rerun = [], [], set()
    t0 = time.perf_counter()
    for test in a.tests.split(","):
        for cname, cond, obs, pars, seeds in PLAN[test]:
            if a.only and a.only not in cname:
                continue
            rerun.add((test, cname))
            pars = pars or list(start)
            start = dict(camp.start(), **(ROLL_AT if test == "roll" else {}))
            nseeds = seeds
            if test == "bounce":
                nseeds = STALK_NOISE_SEEDS if cond["surface"] == "stalk" else NOISE_SEEDS
            base = [values(test, cond, start, s, obs) for s in nseeds]
            noise = {o: float(np.nanstd([b[o] for b in base], ddof=1)) for o in obs}
            if len(obs) > 1 and len(nseeds) > 3:
                B = pd.DataFrame(base)[obs]
                C = B.corr(min_periods=4)       # pairwise: a second bounce some drops lack
                for i, oa in enumerate(obs):
                    for ob in obs[i + 1:]:
                        both = int((B[oa].notna() & B[ob].notna()).sum())
                        corr_rows.append({"test": test, "condition": cname, "observable_a": oa,
                                          "observable_b": ob, "corr": float(C.loc[oa, ob]),
                                          "n_runs": both,
                                          "source": "bench/sensitivity_prior.py (quick DEM, "
                                          "one drop to the next at one tilt and the start "
                                          "values)"})
                print(f"{test} {cname} per-trial correlation:\n{C.round(2)}", flush=True)
            if test == "bounce":
                d = {o: [] for o in obs}
                for s in seeds:
                    up = values(test, {**cond, "_tilt_shift": TILT_STEP}, start, s, obs)
                    dn = values(test, {**cond, "_tilt_shift": -TILT_STEP}, start, s, obs)
                    for o in obs:
                        d[o].append((up[o] - dn[o]) / (2 * TILT_STEP))
                for o in obs:
                    # the rms slope over the tilts (the tilt error's variance is its square)
                    sl = np.array(d[o], float)
                    sl = sl[np.isfinite(sl)]
                    rows.append({"test": test, "condition": cname, "observable": o,
                                 "parameter": "release_tilt_deg",
                                 "per_unit": float(np.sqrt(np.mean(sl ** 2))) if len(sl) else math.nan,
                                 "noise_sd": noise[o], "n_runs": 2 * len(sl),
                                 "source": "bench/sensitivity_prior.py (quick DEM, rms slope "
                                           "in the release tilt per degree, +-1 deg on common "
                                           "seeds at tilts -20, 5, 25)"})
            wide = test == "bounce" and cond["surface"] == "stalk"
            for p in pars:
                h = (0.25 if wide else 0.1) * (bounds[p][1] - bounds[p][0])
                lo_, hi_ = max(bounds[p][0], start[p] - h), min(bounds[p][1], start[p] + h)
                d = {o: [] for o in obs}
                for s in (seeds if test == "bounce" and cond["surface"] == "stalk" else seeds[:2]):
                    up = values(test, cond, {**start, p: hi_}, s, obs)
                    dn = values(test, cond, {**start, p: lo_}, s, obs)
                    for o in obs:
                        d[o].append((up[o] - dn[o]) / (hi_ - lo_))
                for o in obs:
                    rows.append({"test": test, "condition": cname, "observable": o,
                                 "parameter": p, "per_unit": float(np.nanmean(d[o])),
                                 "noise_sd": noise[o], "n_runs": 2 * len(d[o]) + len(nseeds),
                                 "source": "bench/sensitivity_prior.py (quick DEM, central "
                                           f"differences +-{25 if wide else 10} % of the box "
                                           "on common seeds)"})
                # the difference's standard error over its seeds (how well it is known)
                print(f"{test} {cname} {p}: " + ", ".join(
                    f"{o} {np.nanmean(d[o]):.4g} +- "
                    f"{np.nanstd(d[o], ddof=1) / math.sqrt(max(np.isfinite(d[o]).sum(), 1)):.2g}"
                    f"/unit (sd {noise[o]:.3g})" for o in obs), flush=True)
    if not a.only:
        rerun.add(("pile", ""))
        for o, g, sd in PILE:
            for p, v in g.items():
                rows.append({"test": "pile", "condition": "", "observable": o, "parameter": p,
                             "per_unit": v, "noise_sd": sd, "n_runs": 12, "source": PILE_SRC})
    df = pd.DataFrame(rows)
    for path, new in ((OUT, df), (NOISE_CORR_OUT, pd.DataFrame(corr_rows))):
        if path.is_file():       # keep the rows of benches not rerun
            old = pd.read_csv(path, keep_default_na=False)
            keep = [(t, c) not in rerun for t, c in zip(old["test"], old["condition"])]
            new = pd.concat([old[keep], new], ignore_index=True)
        if len(new):
            new.to_csv(path, index=False)
    wall = time.perf_counter() - t0
    # what the machine was busy with beyond this process since the start (process_time
    # alone counts this process's imports before it and none of its workers)
    other = max(0.0, busy_cpu_s() - b0 - (sum(os.times()[:4]) - own0))
    print(f"sensitivity rows {len(df)} written to {OUT.name} in {wall:.0f} s; CPU used by other "
          f"processes {other:.0f} s over the run")


if __name__ == "__main__":
    main()
