"""How stable is the pile-angle measurement on lumpy DEM piles? (docs/pile_measurement.md)

Simulates quick piles (the paper's bench, 200 stalks; ``kgsim.experiments.pile.QUICK``) at
one parameter set on several seeds, caches each pile's final sphere centres and radii as .npz
(``--cache``; a second call re-measures without simulating), and measures each pile the way
the simulation and a DEM lab do:

* the photo estimator of the stacking step (``angle_views_mean_deg``): each of 16 views'
  disc silhouette measured, its profile re-photographed (``DemPileProfile.from_profile``),
  the mean over the views of each photo's flank mean; its seed scatter;
* the front view's photo angle (one photo of one pile, what a lab takes), its seed scatter;
* stability against small changes of the silhouette: the camera turned by 2 deg steps over
  0-40 deg, the median and largest change of a flank's angle between neighbouring views;
* a DEM lab's photos (``kgvision.synth.render_pile``: stalk texture, light, JPEG) measured
  against the pile code on the exact silhouette (the DEM lab's truth): median and worst over
  the flanks.

``--measure-from FILE`` measures with another version of ``kgvision/measure/pile.py`` (the
RANSAC envelope's numbers of docs/pile_measurement.md: a copy of that version of the file).

    taskset -c 1 env NUMBA_NUM_THREADS=1 python3 bench/pile_measure_stability.py --seeds 0-5

Last line: seed sd of the photo estimator, front-view sd, median azimuth step change, lab
photo median / worst.
"""
from __future__ import annotations

import argparse
import importlib.util
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _seeds(text):
    out = []
    for part in text.split(","):
        a, _, b = part.partition("-")
        out += list(range(int(a), int(b) + 1)) if b else [int(a)]
    return out


def load_states(seeds, params, cache, label):
    from kgsim import experiments as X
    cache.mkdir(parents=True, exist_ok=True)
    states = {}
    for s in seeds:
        f = cache / f"{label}_s{s}.npz"
        if not f.exists():
            t0 = time.perf_counter()
            rec = X.simulate("pile", {}, params, seed=s, quick=True)
            fs = (rec.provenance or {}).get("final_state") if rec else None
            if fs is None:
                print(f"seed {s}: the simulation failed ({getattr(rec, 'message', '')})")
                continue
            np.savez(f, centres=fs["centres"], radii=fs["radii"],
                     funnel_empty_s=rec.provenance["funnel_empty_s"])
            print(f"seed {s}: simulated in {time.perf_counter() - t0:.0f} s", flush=True)
        d = np.load(f)
        states[s] = (d["centres"], d["radii"])
    return states


def measure_view(centres, radii, az):
    """(disc record, photo profile) of one view, as kgsim.experiments.pile.run_pile does."""
    from kgsim.experiments.pile import QUICK, pile_photo
    from kgvision.measure import pile as P
    from pipelines.render_lab.from_dem import DemPileProfile
    c = QUICK
    img, _, x0 = pile_photo(centres, radii, c, az)
    r = P.measure_pile(img, polarity=-1)
    if not r:
        return None, None
    px = (np.asarray(r.profile_x) + 0.5) * c.mm_per_px + x0
    ph = np.asarray(r.profile_h) * c.mm_per_px
    prof = DemPileProfile.from_profile(px, ph, c.mm_per_px, math.nan, math.nan)
    return r, prof


def lab_photo_errors(prof, seed):
    """A DEM lab's photo of the profile measured against the profile's own angles."""
    from kgvision import synth
    from kgvision.measure import pile as P
    from pipelines.render_lab.from_dem import _dem_pile_camera
    if not np.isfinite(prof.angle_left_deg):
        return [math.nan, math.nan]
    img = synth.render_pile(prof, _dem_pile_camera(prof), synth.run_rng(seed, "pile"))
    m = P.measure_pile(img)
    if not m:
        return [math.inf, math.inf]
    return [m.angle_left_deg - prof.angle_left_deg, m.angle_right_deg - prof.angle_right_deg]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-5")
    ap.add_argument("--params", default="paper",
                    help="'paper' (the calibrated set 0.393/0.072/0.144) or a JSON file")
    ap.add_argument("--cache", default="/tmp/kgcal_pile_states")
    ap.add_argument("--views", type=int, default=16)
    ap.add_argument("--sweep-seeds", type=int, default=2,
                    help="piles turned by 2 deg steps over 0-40 deg")
    ap.add_argument("--lab-seeds", type=int, default=3, help="piles photographed as a DEM lab")
    ap.add_argument("--measure-from", default=None,
                    help="another kgvision/measure/pile.py to measure with")
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    if a.measure_from:
        import kgvision.measure.pile as P
        spec = importlib.util.spec_from_file_location("pile_alt", a.measure_from)
        alt = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(alt)
        P.measure_pile = alt.measure_pile
    params = {} if a.params == "paper" else json.loads(Path(a.params).read_text())
    label = "paper" if a.params == "paper" else Path(a.params).stem
    states = load_states(_seeds(a.seeds), params, Path(a.cache), label)
    rows, lab_err, steps, failed = [], [], [], 0
    for i, (s, (c, r)) in enumerate(states.items()):
        per = []
        for k in range(a.views):
            rec, prof = measure_view(c, r, 180.0 * k / a.views)
            if rec is None:
                failed += 1
                continue
            per.append((k, prof))
            if i < a.lab_seeds:
                lab_err += lab_photo_errors(prof, 1000 * s + k)
        photo = np.array([[p.angle_left_deg, p.angle_right_deg] for _, p in per])
        front = photo[0].mean() if per and per[0][0] == 0 else math.nan
        vm = float(np.nanmean(photo.mean(axis=1)))
        rows.append((s, vm, front, len(per)))
        print(f"seed {s}: views mean {vm:.2f} deg, front view {front:.2f} deg, "
              f"{len(per)}/{a.views} views measured", flush=True)
        if i < a.sweep_seeds:
            prev = None
            for az in np.arange(0.0, 40.1, 2.0):
                _, prof = measure_view(c, r, az)
                cur = None if prof is None else np.array([prof.angle_left_deg,
                                                          prof.angle_right_deg])
                if prev is not None and cur is not None:
                    # a view whose flanks cannot be fitted counts as the largest change
                    steps += list(np.nan_to_num(np.abs(cur - prev), nan=90.0))
                prev = cur
    vm = np.array([x[1] for x in rows])
    fr = np.array([x[2] for x in rows])
    pairs = np.array(lab_err, float).reshape(-1, 2) if len(lab_err) else np.empty((0, 2))
    # the record's angle_deg is the mean of its two flanks: the kgvision target's quantity
    pe = np.abs(pairs.mean(axis=1))
    pe = pe[np.isfinite(pe)]
    le = np.abs(np.array(lab_err, float))
    le = le[np.isfinite(le)] if len(le) else le
    st = np.array(steps)
    res = {"seeds": [x[0] for x in rows], "views_mean_deg": vm.tolist(),
           "front_deg": fr.tolist(), "views_failed": failed,
           "views_mean_sd": float(np.std(vm, ddof=1)), "front_sd": float(np.nanstd(fr, ddof=1)),
           "az_step_median": float(np.median(st)) if len(st) else math.nan,
           "az_step_p90": float(np.percentile(st, 90)) if len(st) else math.nan,
           "az_step_max": float(st.max()) if len(st) else math.nan,
           "lab_median": float(np.median(le)) if len(le) else math.nan,
           "lab_worst": float(le.max()) if len(le) else math.nan, "lab_n": int(len(le)),
           "lab_angle_median": float(np.median(pe)) if len(pe) else math.nan,
           "lab_angle_worst": float(pe.max()) if len(pe) else math.nan,
           "lab_angle_n": int(len(pe))}
    print(f"photo estimator over seeds: mean {vm.mean():.2f}, sd {res['views_mean_sd']:.2f} "
          f"deg; front view mean {np.nanmean(fr):.2f}, sd {res['front_sd']:.2f} deg; "
          f"{failed} views failed")
    print(f"2-deg turns: flank change median {res['az_step_median']:.2f}, 90 % "
          f"{res['az_step_p90']:.2f}, max {res['az_step_max']:.2f} deg")
    print(f"lab photos vs the DEM's own silhouette: median {res['lab_median']:.3f}, worst "
          f"{res['lab_worst']:.2f} deg over {res['lab_n']} flanks; photo angle (mean of its "
          f"flanks) median {res['lab_angle_median']:.3f}, worst {res['lab_angle_worst']:.2f} deg "
          f"over {res['lab_angle_n']} photos")
    if a.json:
        Path(a.json).write_text(json.dumps(res, indent=1))
    print(f"pile_measure_stability: views-mean sd {res['views_mean_sd']:.2f} deg, front sd "
          f"{res['front_sd']:.2f} deg, 2-deg step median {res['az_step_median']:.2f} deg, lab "
          f"median {res['lab_median']:.3f} / worst {res['lab_worst']:.2f} deg")


if __name__ == "__main__":
    main()
