"""Accuracy of the observables beyond the paper's (docs/lab_format.md) against truth.

Three sources of truth, each measured as ``kg measure`` does (``kgvision.lab.measure_lab``):

* synthetic bounce and pile trials of ``kgvision.synth`` (random cameras and nuisances; the
  bounce truth is the exact motion seen by the ideal camera, the pile truth the exact
  profile read at the photo's pixel columns);
* synthetic funnel-outlet videos (``kgvision.synth._funnel``) of random outflow curves, the
  truth the time at which 95 % of the stalks have left;
* with ``--lab DIR``, a DEM-made lab (``kg synth DIR --from-dem``), the truth its truth.csv.

Prints per observable: n, bias, rms and worst error, mean stated u and the worst |error|/u.
The last line is the summary with the CPU other processes used meanwhile.

    python3 bench/extras_accuracy.py --trials 8
    python3 bench/extras_accuracy.py --trials 0 --lab /tmp/demlab
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

COLS = ("release_tilt_deg", "rebound_vx_mps", "H2_mm", "e2", "height_mm", "base_width_mm",
        "height_ratio", "flank_left_h25_mm", "flank_left_h50_mm", "flank_left_h75_mm",
        "flank_right_h25_mm", "flank_right_h50_mm", "flank_right_h75_mm", "funnel_empty_s")


def table(meas: pd.DataFrame, truth: pd.DataFrame, source: str) -> list[dict]:
    m = meas.merge(truth, on="run_id", suffixes=("", "_true"))
    rows = []
    for c in COLS:
        if c not in m.columns or c + "_true" not in m.columns:
            continue
        d = pd.to_numeric(m[c], errors="coerce") - pd.to_numeric(m[c + "_true"], errors="coerce")
        have_t = pd.to_numeric(m[c + "_true"], errors="coerce").notna()
        ok = d.notna()
        if not have_t.any():
            continue
        u = pd.to_numeric(m[c + "_u"], errors="coerce")[ok]
        d = d[ok]
        rows.append({"source": source, "observable": c, "truth_n": int(have_t.sum()),
                     "measured_n": int(ok.sum()),
                     "bias": d.mean() if len(d) else math.nan,
                     "rms": math.sqrt((d ** 2).mean()) if len(d) else math.nan,
                     "worst": d.abs().max() if len(d) else math.nan,
                     "mean_u": u.mean() if len(d) else math.nan,
                     "worst_z": (d.abs() / u).max() if len(d) else math.nan})
    return rows


def synthetic(n: int, seed: int, keep: Path | None) -> list[dict]:
    from kgvision import synth
    from kgvision.lab import measure_lab
    from kgvision.synth._lab import PAPER_BOUNCE_E
    rng = np.random.default_rng([seed, 15])
    runs = []
    for i in range(n):
        surface = ("steel", "stalk")[i % 2]
        h = (300, 350, 400)[i % 3]
        runs.append(synth.BounceRun(f"bounce_{i:02d}", surface=surface, release_height_mm=h,
                                    H0_mm=float(h + rng.normal(0, 3)),
                                    e=float(PAPER_BOUNCE_E[surface][h] + rng.normal(0, 0.02)),
                                    shape=synth.random_shape(rng), media="avi"))
        runs.append(synth.PileRun(f"pile_{i:02d}", angle_left_deg=float(rng.uniform(22, 30)),
                                  angle_right_deg=float(rng.uniform(22, 30))))
    with tempfile.TemporaryDirectory() as tmp:
        out = keep or Path(tmp)
        truth = synth.write_lab(out, runs, seed=seed)
        meas = measure_lab(out).table()
    return table(meas, truth, "synthetic")


def funnels(n: int, seed: int) -> list[dict]:
    from kgvision.measure.funnel import measure_funnel
    from kgvision.synth._funnel import FunnelCamera, exit_times, render_funnel_video
    rng = np.random.default_rng([seed, 16])
    rows = []
    for i in range(n):
        T, pw = float(rng.uniform(0.6, 2.2)), float(rng.uniform(0.8, 1.6))
        t = np.arange(0, T + 2.0, 0.02)
        f = np.clip(t / T, 0, 1) ** pw
        cam = FunnelCamera(height_px=int(rng.integers(80, 150)),
                           exit_speed_mps=float(rng.uniform(0.1, 0.4)),
                           fps=float(rng.choice([120.0, 250.0, 500.0])))
        res = measure_funnel(render_funnel_video(exit_times(t, f, int(rng.integers(150, 500))),
                                                 cam, rng), cam.fps)
        rows.append({"run_id": f"funnel_{i:02d}",
                     "funnel_empty_s": res[0] if res else math.nan,
                     "funnel_empty_s_u": res[1] if res else math.nan,
                     "true": float(np.interp(0.95, f, t))})
    df = pd.DataFrame(rows)
    return table(df.drop(columns="true"),
                 pd.DataFrame({"run_id": df.run_id, "funnel_empty_s": df["true"]}), "synthetic")


def dem_lab(path: Path) -> list[dict]:
    from kgvision.lab import measure_lab
    truth = pd.read_csv(path / "truth.csv")
    return table(measure_lab(path).table(), truth, f"DEM lab {path.name}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=8, help="synthetic bounce and pile trials")
    ap.add_argument("--funnels", type=int, default=8, help="synthetic funnel videos")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--lab", type=Path, default=None, help="a DEM-made lab folder")
    ap.add_argument("--keep", type=Path, default=None, help="keep the synthetic lab here")
    args = ap.parse_args(argv)
    from kgsim.sysload import busy_cpu_s
    b0, c0 = busy_cpu_s(), sum(os.times()[:4])
    rows = []
    if args.trials:
        rows += synthetic(args.trials, args.seed, args.keep)
    if args.funnels:
        rows += funnels(args.funnels, args.seed)
    if args.lab is not None:
        if not (args.lab / "truth.csv").is_file():
            print(f"extras_accuracy: {args.lab} has no truth.csv; skipped")
        else:
            rows += dem_lab(args.lab)
    pd.set_option("display.width", 200)
    df = pd.DataFrame(rows)
    if not df.empty:
        print(df.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    other = max(0.0, busy_cpu_s() - b0 - (sum(os.times()[:4]) - c0))
    zmax = float(df["worst_z"].max()) if not df.empty else math.nan
    print(f"extras_accuracy: {len(df)} observable rows, worst |error|/u {zmax:.2f}; "
          f"other processes used {other:.0f} CPU s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
