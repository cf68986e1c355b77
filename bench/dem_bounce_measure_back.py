"""A DEM lab's bounces measured back (``kg measure`` recovers
the DEM's own H1 within the kgvision targets, median 0.5 mm, worst 1.5 mm).

Writes the bounce part of the quick DEM lab (``pipelines.render_lab.from_dem.write_dem_lab``: 6
steel and 24 stalk-row drops from 350 mm, the paper's calibrated set), measures it with
``kgvision.lab.measure_lab`` and compares each run with truth.csv (the DEM's own analysis of
its exact centroid). A drop flagged as not measurable by either side (the vision's record or
the DEM's own analysis, ``dem_flags.csv``) is counted, not scored. Prints one row per run
off by more than 0.3 mm, then per surface the median and worst ``|H1 vision - H1 DEM|`` over
the unflagged drops and the flagged counts; the last line is the worst over all surfaces
against the target.

    python3 bench/dem_bounce_measure_back.py --seed 1 --out /tmp/dembounce_s1
    python3 bench/dem_bounce_measure_back.py --seed 1 --out /tmp/dembounce_s1 --reuse-lab
"""
from __future__ import annotations

import argparse
import json
import math
import pickle
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

# flags that make a drop "not measurable" (docs/lab_format.md, bounce conventions); the scale
# flags of the grid and release_not_seen do not: they do not make H1 ill-defined
UNMEASURABLE = ("gravity_mismatch", "poor_parabola_fit", "no_free_rebound", "long_contact",
                "failed")


def _unmeasurable(flags) -> bool:
    fl = str(flags or "")
    return any(f in fl for f in UNMEASURABLE)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="/tmp/dembounce")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--steel-trials", type=int, default=None)
    ap.add_argument("--stalk-trials", type=int, default=None)
    ap.add_argument("--reuse-lab", action="store_true", help="measure OUT again if it exists")
    ap.add_argument("--reanalyse", action="store_true",
                    help="no rendering, no tracking: the stored tracks (vision) and motions "
                         "(DEM) of OUT analysed again with the current analyse_track")
    a = ap.parse_args(argv)

    import pandas as pd

    import pipelines.render_lab.from_dem as FD
    from kgvision.io import check_lab
    from kgvision.lab import measure_lab

    out = Path(a.out)
    t0 = time.perf_counter()
    if not ((a.reuse_lab or a.reanalyse) and (out / "truth.csv").is_file()):
        trials = dict(FD.QUICK_BOUNCE_TRIALS)
        if a.steel_trials:
            trials["steel"] = a.steel_trials
        if a.stalk_trials:
            trials["stalk"] = a.stalk_trials
        FD.QUICK_BOUNCE_TRIALS = trials
        keep = {}
        dem_runs = FD.dem_runs

        def capture(*args, **kw):
            r = dem_runs(*args, **kw)
            keep["runs"], keep["recs"] = r[0], r[2]
            return r
        FD.dem_runs = capture
        FD.write_dem_lab(out, tests=("bounce",), quick=True, seed=a.seed)
        FD.dem_runs = dem_runs
        # the DEM's own flags and motions, for the comparison and for diagnosis
        rows = [{"run_id": r.run_id, "dem_flags": ";".join(r.flags)} for r in keep["recs"] if r]
        pd.DataFrame(rows).to_csv(out / "dem_flags.csv", index=False)
        with open(out / "dem_motions.pkl", "wb") as fh:
            pickle.dump({r.run_id: r.motion for r in keep["runs"]}, fh)
        fails = [str(r) for r in keep["recs"] if not r]
        (out / "dem_failures.json").write_text(json.dumps(fails, indent=1))
    t_lab = time.perf_counter() - t0
    problems = check_lab(out)
    t1 = time.perf_counter()
    if a.reanalyse:
        tab, truth, dem = _reanalyse(out)
    else:
        res = measure_lab(out, keep_details=True)
        with open(out / "tracks.pkl", "wb") as fh:
            pickle.dump({k: v.get("track") for k, v in res.details.items()}, fh)
        tab = res.table()
        # the scale of every run, failed ones too (the analysis can be rerun on their tracks)
        import kgvision.io as kio
        from kgvision.measure import find_grid_scale
        rows = []
        for run in res.runs:
            det = res.details.get(run.run_id, {})
            if "background" not in det:
                continue
            g = find_grid_scale(det["background"], run.num("grid_mm"))
            if g:
                fps = run.num("fps")
                fps = fps if math.isfinite(fps) else kio.media_info(run.media).fps
                rows.append({"run_id": run.run_id, "fps": fps, "mm_per_px": g.mm_per_px,
                    "mm_per_px_u": g.mm_per_px_u})
        sc = pd.DataFrame(rows)
        tab.merge(sc, on="run_id", how="left").to_csv(out / "measured.csv", index=False)
        truth = pd.read_csv(out / "truth.csv")
        # the DEM's own analysis now (truth.csv is what it gave when the lab was written)
        tab2, truth2, dem = _reanalyse(out, vision=False)
        stale = (truth.set_index("run_id")["H1_mm"] - truth2.set_index("run_id")["H1_mm"]).abs()
        if (stale > 1e-6).any():
            print(f"truth.csv differs from the DEM's current analysis on {(stale > 1e-6).sum()} "
                  f"runs (up to {stale.max():.3f} mm): scored against the current analysis")
        truth = truth2
    t_meas = time.perf_counter() - t1
    m = tab.merge(truth, on="run_id", suffixes=("", "_true")).merge(dem, on="run_id",
                                                                     how="left")
    m["flags"] = m["flags"].fillna("").astype(str)
    m["dem_flags"] = m["dem_flags"].fillna("").astype(str)
    m["d"] = m["H1_mm"] - m["H1_mm_true"]
    m["flag_vision"] = m["flags"].map(_unmeasurable) | m["H1_mm"].isna()
    m["flag_dem"] = m["dem_flags"].map(_unmeasurable)
    m.to_csv(out / "measure_back.csv", index=False)
    print(f"lab {t_lab:.0f} s, measure {t_meas:.0f} s; kg check: "
          f"{'no problem' if not problems else problems}")
    print(f"{'run_id':<28} {'H1 vision':>9} {'H1 DEM':>8} {'diff':>8}  flags (vision | DEM)")
    for _, r in m.iterrows():
        if not (abs(r["d"]) <= 0.3) or r["flag_vision"] or r["flag_dem"]:
            print(f"{r['run_id']:<28} {r['H1_mm']:>9.2f} {r['H1_mm_true']:>8.2f} "
                  f"{r['d']:>+8.2f}  {r['flags']} | {r['dem_flags']}")
    worst_all = 0.0
    summary = {}
    for surf, g in m.groupby("surface"):
        flagged = g["flag_vision"] | g["flag_dem"]
        ok = g[~flagged]
        d = ok["d"].abs()
        worst_all = max(worst_all, float(d.max()) if len(d) else float("nan"))
        summary[surf] = {"n": int(len(g)), "flagged": int(flagged.sum()),
                         "flagged_vision": int(g["flag_vision"].sum()),
                         "flagged_dem": int(g["flag_dem"].sum()),
                         "flagged_both": int((g["flag_vision"] & g["flag_dem"]).sum()),
                         "median_mm": float(d.median()), "worst_mm": float(d.max()),
                         "over_0.3": int((d > 0.3).sum()),
                         "all_median_mm": float(g["d"].abs().median()),
                         "all_worst_mm": float(g["d"].abs().max())}
        s = summary[surf]
        print(f"{surf:<6} {s['n']} drops, flagged {s['flagged']} (vision {s['flagged_vision']}, "
              f"DEM {s['flagged_dem']}, both {s['flagged_both']}); unflagged: median "
              f"{s['median_mm']:.3f} mm, worst {s['worst_mm']:.3f} mm, {s['over_0.3']} > 0.3 mm; "
              f"all drops: median {s['all_median_mm']:.3f}, worst {s['all_worst_mm']:.2f} mm")
    (out / "measure_back.json").write_text(json.dumps(summary, indent=1))
    med = max(s["median_mm"] for s in summary.values())
    met = worst_all <= 1.5 and med <= 0.5
    print(f"seed {a.seed}: unflagged H1 worst {worst_all:.3f} mm, median (worst surface) "
          f"{med:.3f} mm against 1.5 / 0.5 mm: {'met' if met else 'NOT met'}")
    return 0


def _reanalyse(out: Path, vision: bool = True):
    """(vision table, DEM truth, DEM flags) by the current analysis of the stored tracks
    (``tracks.pkl``; scale and frame rate from ``measured.csv``) and DEM motions."""
    import numpy as np
    import pandas as pd

    from kgsim.experiments.bounce import lab_analysis
    from kgvision.measure.bounce import Track, analyse_track
    motions = pickle.load(open(out / "dem_motions.pkl", "rb"))
    truth, dem = [], []
    for rid, mo in motions.items():
        k = mo.t_s >= mo.t_release_s - 1e-9          # the 30 ms pad before the release
        lab = lab_analysis(mo.t_s[k] - mo.t_release_s, mo.x_mm[k] / 1000, mo.y_mm[k] / 1000,
                           mo.angle_deg[k])
        truth.append({"run_id": rid, "H0_mm": lab.get("H0_mm", np.nan),
                      "H1_mm": lab.get("H1_mm", np.nan), "e": lab.get("e", np.nan)})
        dem.append({"run_id": rid, "dem_flags": ";".join(lab.get("flags", ("failed",)))})
    truth, dem = pd.DataFrame(truth), pd.DataFrame(dem)
    if not vision:
        return None, truth, dem
    meas = pd.read_csv(out / "measured.csv")
    tracks = pickle.load(open(out / "tracks.pkl", "rb"))
    rows = []
    for _, m in meas.iterrows():
        if not np.isfinite(m["mm_per_px"]):
            rows.append({"run_id": m["run_id"], "surface": m["surface"], "H1_mm": np.nan,
                         "flags": "failed"})
            continue
        x, y, ang, found, border = tracks[m["run_id"]]
        tr = Track(list(x), list(y), list(ang), list(found), list(border))
        rec = analyse_track(tr, float(m["fps"]), float(m["mm_per_px"]),
                            float(m["mm_per_px_u"]), m["run_id"])
        row = {"run_id": m["run_id"], "surface": m["surface"]}
        if rec:
            row.update(H0_mm=rec.H0_mm, H1_mm=rec.H1_mm, e=rec.e, flags=";".join(rec.flags))
        else:
            row.update(H0_mm=np.nan, H1_mm=np.nan, e=np.nan, flags=f"failed: {rec.message}")
        rows.append(row)
    return pd.DataFrame(rows), truth, dem


if __name__ == "__main__":
    sys.exit(main())
