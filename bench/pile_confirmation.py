"""The quick stacking step on the DEM sample lab: does the quick stacking step's calibrated set reproduce the
lab's pile angle within 0.5 deg, with what interval, and how close do the three stacking
parameters come to the truth with the photo's angle alone and with what else the media give?

    taskset -c 1 env NUMBA_NUM_THREADS=1 python3 bench/pile_confirmation.py [LAB] [-o OUT]
    NUMBA_NUM_THREADS=1 python3 bench/pile_confirmation.py --variants angle --workers 2 \
        --confirm-seeds 32 --refine-rounds 4 --until shown      # the 0.5 deg, shown

The lab is ``sample_media/dem`` (its truth in params.json: stalk-stalk csf 0.42, crf 0.10,
stalk-steel crf 0.12). Its pile photos are measured by ``kgvision.measure.pile`` (the angle:
mean over the photos of each photo's flank mean; the height ratio from each photo's profile,
scale-free); the other three parameters are set to the truth (as if the slope and bounce
steps had found them). Lab variants (``--variants``):

* ``angle``: the photos' mean angle (what ``kg calibrate`` uses);
* ``profile``: + the heap's height ratio from the same photos;
* ``funnel``: + the funnel's emptying time (a video of the funnel would give it; taken from
  the sample's own simulation, ``--funnel-s``, +-1/240 s).

``--until shown`` keeps adding rounds of ``--confirm-seeds`` fresh replicates (at most
``--refine-rounds`` more) until the pooled 95 % interval of the mean angle at the calibrated
set lies inside the lab's angle +- 0.5 deg (``pipelines.campaign.stacking.pooled_level``).

One run store serves every variant, so the design is simulated once; the confirmation
replicates (``confirm_seeds`` of the campaign's quick table) and any correction round run per
variant. The last line: the confirmation of the angle-only variant (difference and its CI).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

FACTORS = ("stalk_stalk_csf", "stalk_stalk_crf", "stalk_steel_crf")


def lab_pile(lab: Path) -> dict:
    """The lab's pile observables from its photos (one row per photo)."""
    import cv2
    from kgvision.measure.pile import measure_pile
    from pipelines.campaign.stacking import height_ratio
    runs = pd.read_csv(lab / "runs.csv", dtype=str, keep_default_na=False)
    ang, ratio, flanks = [], [], []
    for r in runs[runs["test"] == "pile"].itertuples():
        m = measure_pile(cv2.imread(str(lab / r.media), cv2.IMREAD_COLOR))
        if not m:
            continue
        ang.append(m.angle_deg)
        flanks += [m.angle_left_deg, m.angle_right_deg]
        ratio.append(height_ratio(m.profile_x, m.profile_h))
    return {"angle": np.array(ang), "ratio": np.array(ratio), "flanks": np.array(flanks)}


def dem_lab_piles(truth: dict, k: int, out: Path, workers: int) -> dict:
    """A lab of ``k`` DEM piles at the true set, each one's value the mean over its views
    (a lab photographing each pile from all sides, photos grouped by pile_id), through the
    campaign's runner and store (seeds 5000 + i)."""
    from pipelines.campaign.runner import Runner
    from pipelines.campaign.spec import RunSpec
    from pipelines.campaign.store import ResultStore
    from pipelines.lab_bench import LabDEMBench
    specs = [RunSpec("pile", {}, dict(truth), 5000 + i, {"quick": True}) for i in range(k)]
    with Runner(LabDEMBench(), ResultStore(out / "runs.sqlite"), workers=workers,
                progress=False) as r:
        res = r.run(specs, "lab piles")
    ang = [x.get("angle_views_mean_deg", math.nan) if isinstance(x, dict) else math.nan
           for x in res]
    ang = np.array([v for v in ang if v is not None and math.isfinite(v)], float)
    print(f"DEM lab at the truth: {len(ang)} of {k} piles, views-mean angles "
          f"{np.round(np.sort(ang), 1).tolist()}", flush=True)
    # no photos here: the flanks and the height ratio are not measured
    return {"angle": ang, "ratio": np.full(len(ang), math.nan), "flanks": np.array([math.nan])}


def main(argv=None):
    from pipelines.campaign import load_campaign, run_campaign
    from pipelines.calibration import default_campaign
    from pipelines.lab_bench import LabDEMBench
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("lab", nargs="?", default=str(ROOT / "sample_media" / "dem"))
    ap.add_argument("-o", "--out", default="/tmp/kgcal_pile_confirmation")
    ap.add_argument("--variants", default="angle,profile")
    ap.add_argument("--funnel-s", type=float, default=math.nan,
                    help="the lab pile's funnel emptying time (s) for the 'funnel' variant")
    ap.add_argument("--confirm-seeds", type=int, default=None,
                    help="replicates at the calibrated set (default: the campaign's)")
    ap.add_argument("--refine-rounds", type=int, default=None,
                    help="rounds after the first (default: the campaign's)")
    ap.add_argument("--until", choices=("within", "shown"), default=None,
                    help="stop when the mean is within 0.5 deg, or when its interval is")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--lab-piles", type=int, default=0, metavar="K",
                    help="instead of LAB's photos: a lab of K DEM piles at LAB's true set "
                         "(params.json), each photographed from all sides (the views' mean "
                         "per pile, pile_id), seeds 5000.. (never a campaign's)")
    a = ap.parse_args(argv)
    lab, out = Path(a.lab), Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    truth = json.loads((lab / "params.json").read_text())
    if a.lab_piles:
        m = dem_lab_piles(truth, a.lab_piles, out, a.workers)
    else:
        m = lab_pile(lab)
    n = len(m["angle"])
    rows = {"angle": {"test": "pile", "observable": "angle_deg", "condition": "",
                      "mean": float(m["angle"].mean()), "std": float(m["angle"].std(ddof=1)),
                      "n": n, "n_piles": 0 if a.lab_piles else 1},
            "profile": {"test": "pile", "observable": "height_ratio", "condition": "",
                        "mean": float(np.mean(m["ratio"])),
                        "std": float(np.std(m["ratio"], ddof=1)), "n": n},
            "funnel": {"test": "pile", "observable": "funnel_empty_s", "condition": "",
                       "mean": a.funnel_s, "std": 1 / 240, "n": 1}}
    print(f"lab pile: {n} photos, angle {rows['angle']['mean']:.2f} +- "
          f"{rows['angle']['std'] / math.sqrt(n):.2f} deg (photo sd {rows['angle']['std']:.2f}),"
          f" flanks {m['flanks'].min():.1f}-{m['flanks'].max():.1f} deg, height ratio "
          f"{rows['profile']['mean']:.3f} +- {rows['profile']['std'] / math.sqrt(n):.3f}",
          flush=True)
    raw = load_campaign(default_campaign()).raw
    raw["steps"] = [s for s in raw["steps"] if s["name"] == "stacking"]
    for k, p in raw["parameters"].items():
        if k not in FACTORS:
            p["start"] = truth[k]
    q = raw["steps"][0].setdefault("quick", {})
    if a.confirm_seeds:
        q["confirm_seeds"] = a.confirm_seeds
    if a.refine_rounds is not None:
        q["refine_rounds"] = a.refine_rounds
    if a.until:
        q["confirm_until"] = a.until
    sim = LabDEMBench()
    table, summary = [], []
    seen = 0
    for variant in a.variants.split(","):
        parts = ["angle"] + (["profile"] if variant in ("profile", "all") else []) + \
            (["funnel"] if variant in ("funnel", "all") else [])
        if "funnel" in parts and not math.isfinite(a.funnel_s):
            print(f"variant {variant}: needs --funnel-s; skipped")
            continue
        t0 = time.perf_counter()
        res = run_campaign(pd.DataFrame([rows[p] for p in parts]), sim, raw, out_dir=out,
                           quick=True, workers=a.workers, progress=False)
        new = res.n_simulations
        rounds = res.tables["1_stacking_confirm_rounds"]
        cal = rounds[rounds["calibrated_set"]].iloc[0]
        for w in res.warnings:
            if "(confirmation)" in w or "pin" in w:
                print(f"  [{variant}] {w}")
        summary.append({"variant": variant, "n_simulations": new,
                        "wall_s": time.perf_counter() - t0, "rounds": len(rounds),
                        **{k: cal[k] for k in ("n_sim", "sim_mean", "sim_std", "sim_ci95_low",
                                               "sim_ci95_high", "pooled_n", "pooled_mean",
                                               "pooled_ci95_low", "pooled_ci95_high",
                                               "rounds_consistency_p", "lab_mean", "lab_u",
                                               "difference", "difference_ci95_low",
                                               "difference_ci95_high", "within_tolerance",
                                               "shown_within_tolerance",
                                               "consistent_with_lab",
                                               "replicates_to_show_tol")}})
        for f in FACTORS:
            p = res.parameters[f]
            table.append({"variant": variant, "parameter": f, "true": truth[f],
                          "recovered": p.value, "error": p.value - truth[f],
                          "low95": p.interval[0], "high95": p.interval[1],
                          "truth_in_interval": p.interval[0] <= truth[f] <= p.interval[1],
                          "pinned": p.pinned_by_data})
        rounds.to_csv(out / f"confirm_rounds_{variant}.csv", index=False)
        res.tables["1_stacking_design"].to_csv(out / f"design_{variant}.csv", index=False)
        res.tables["1_stacking_confirm_runs"].to_csv(out / f"confirm_runs_{variant}.csv",
                                                     index=False)
        seen = new
    t = pd.DataFrame(table)
    s = pd.DataFrame(summary)
    t.to_csv(out / "recovery.csv", index=False)
    s.to_csv(out / "confirmation.csv", index=False)
    pd.set_option("display.width", 200)
    print(t.round(3).to_string(index=False))
    print(s.round(3).to_string(index=False))
    if len(s):
        r = s.iloc[0]
        print(f"pile_confirmation: {r['variant']}: {int(r['pooled_n'])} replicates in "
              f"{int(r['rounds'])} round(s), mean at the calibrated set {r['pooled_mean']:.2f} "
              f"[{r['pooled_ci95_low']:.2f}, {r['pooled_ci95_high']:.2f}] vs lab "
              f"{r['lab_mean']:.2f} (u {r['lab_u']:.2f}): difference {r['difference']:+.2f}, "
              f"within 0.5: {bool(r['within_tolerance'])}, interval inside lab +- 0.5: "
              f"{bool(r['shown_within_tolerance'])}; {int(seen)} simulations in the store")


if __name__ == "__main__":
    main()
