"""A DEM lab measured back: write it, check it, measure it, compare with the DEM's truth.

    python3 bench/dem_lab_measure_back.py [--quick] [--seed N] [--tests bounce,slope,...]

(= ``kg synth OUT --from-dem``, then ``kg check`` and ``kg measure``). Prints one JSON row per
run (measured, true, difference) and ends with one summary line; the result is also written as
JSON to ``--out`` (default ``out/virtual_tests``).
"""
from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import pandas as pd

from kgvision.io import check_lab
from kgvision.lab import measure_lab

from pipelines.render_lab.from_dem import write_dem_lab


def demlab(out_dir, quick: bool = True, seed: int = 0, tests=("bounce", "slope", "pile", "throw")) -> dict:
    """Write a DEM lab (``from_dem.write_dem_lab``), check it, measure it with kgvision and
    compare the measurements with the DEM's truth."""
    t0 = time.perf_counter()
    truth = write_dem_lab(out_dir, tests, quick=quick, seed=seed)
    t_write = time.perf_counter() - t0
    problems = check_lab(out_dir)
    res = measure_lab(out_dir)
    meas = res.table()
    cols = ["H1_mm", "e", "angle_deg", "angle_left_deg", "angle_right_deg", "distance_mm", "mu"]
    m = meas.merge(truth, on="run_id", suffixes=("_meas", "_true"))
    rows = []
    for _, r in m.iterrows():
        row = {"run_id": r["run_id"], "test": r["test"]}
        for c in cols:
            if f"{c}_true" in r and pd.notna(r.get(f"{c}_true")) and f"{c}_meas" in r:
                row[c] = (float(r[f"{c}_meas"]), float(r[f"{c}_true"]),
                          float(r[f"{c}_meas"] - r[f"{c}_true"]))
        rows.append(row)
        print(json.dumps(row), flush=True)
    for f in res.failures:
        print(json.dumps({"failed": f.run_id, "why": f.message}))
    out = {"problems": [str(p) for p in problems], "n_runs": len(truth),
           "n_measured": len(res.records), "failures": [str(f) for f in res.failures],
           "rows": rows, "write_s": t_write}
    print(f"check: {len(problems)} problems; measured {len(res.records)} of {len(truth)}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench/dem_lab_measure_back.py")
    ap.add_argument("--tests", default="bounce,slope,pile,throw")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/virtual_tests")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from kgsim.sysload import busy_cpu_s
    b0, c0, t0 = busy_cpu_s(), sum(os.times()[:4]), time.perf_counter()
    res = demlab(out / "lab", a.quick, a.seed, tuple(a.tests.split(",")))
    (out / "demlab.json").write_text(json.dumps(res, indent=1, default=str))
    own = sum(os.times()[:4]) - c0
    print(f"demlab: {res['n_measured']} of {res['n_runs']} runs measured, done in "
          f"{time.perf_counter() - t0:.1f} s (other processes used "
          f"{max(0.0, busy_cpu_s() - b0 - own):.0f} CPU s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
