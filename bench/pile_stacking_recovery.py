"""How close the quick stacking step comes to the truth, with the photo's angle alone and with
what other media would add (a video of the funnel: its emptying time; the heap's
height-to-width ratio from the photo's profile).

    PYTHONPATH=. python bench/pile_stacking_recovery.py OUT

The lab pile is the DEM's own (quick, seed 0, the paper's calibrated set); the other three
parameters are set to the truth (as if the slope and bounce steps had calibrated them). One
store serves the three variants, so the design is simulated once. Prints the true against
recovered table with intervals and the number of simulations; the last line is the largest
|recovered - true| with the angle alone.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pandas as pd

from kgsim.experiments import Params, simulate
from pipelines.render_lab.from_dem import DemPileProfile
from pipelines.campaign import load_campaign, run_campaign
from pipelines.campaign.stacking import pile_row
from pipelines.calibration import default_campaign
from pipelines.lab_bench import LabDEMBench

TRUTH = Params()
FACTORS = ("stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf")


def main(out):
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rec = simulate("pile", {}, TRUTH, seed=0, quick=True)
    row = pile_row(rec)
    photos = [0.5 * (p.angle_left_deg + p.angle_right_deg) for p in DemPileProfile.views_of(rec)]
    n = len(photos)
    angle = {"test": "pile", "observable": "angle_deg", "condition": "",
             "mean": float(np.mean(photos)), "std": float(np.std(photos, ddof=1)), "n": n}
    # a video at 240 fps times the funnel to +-1 frame
    funnel = {"test": "pile", "observable": "funnel_empty_s", "condition": "",
              "mean": row["funnel_empty_s"], "std": 1 / 240, "n": 1}
    ratio = {"test": "pile", "observable": "height_ratio", "condition": "",
             "mean": row["height_ratio"], "std": 0.01, "n": 1}
    raw = load_campaign(default_campaign()).raw
    raw["steps"] = [s for s in raw["steps"] if s["name"] == "stacking"]
    for k, p in raw["parameters"].items():
        if k not in FACTORS:
            p["start"] = getattr(TRUTH, k)
    sim = LabDEMBench()
    rows = []
    for name, lab in (("photo angle", [angle]), ("angle + funnel time", [angle, funnel]),
                      ("angle + funnel time + height ratio", [angle, funnel, ratio])):
        res = run_campaign(pd.DataFrame(lab), sim, raw, out_dir=out, quick=True, workers=1,
                           progress=False)
        rounds = res.tables["1_stacking_confirm_rounds"]
        cal = rounds[rounds["calibrated_set"]].iloc[0]
        for f in FACTORS:
            p = res.parameters[f]
            rows.append({"lab": name, "parameter": f, "true": getattr(TRUTH, f),
                         "recovered": p.value, "low95": p.interval[0], "high95": p.interval[1],
                         "pinned": p.pinned_by_data, "n_simulations": res.n_simulations,
                         "lab_angle": angle["mean"],
                         "confirm_mean": cal["sim_mean"],
                         "confirm_ci95": (cal["sim_ci95_low"], cal["sim_ci95_high"]),
                         "confirm_n": cal["n_sim"]})
        res.tables["1_stacking_optimum"].to_csv(out / f"optimum_{len(lab)}.csv", index=False)
    t = pd.DataFrame(rows)
    t.to_csv(out / "recovery.csv", index=False)
    print(f"lab pile: angle {angle['mean']:.2f} +- {angle['std'] / math.sqrt(n):.2f} deg "
          f"({n} photos), funnel {row['funnel_empty_s']:.3f} s, height ratio "
          f"{row['height_ratio']:.3f}")
    print(t.round(3).to_string(index=False))
    a = t[t["lab"] == "photo angle"]
    print(f"{float(np.max(np.abs(a['recovered'] - a['true']))):.3f}")


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/pile_recovery")
