"""The paper's bounce sweeps in the DEM, with the lab's parabola definition of H1:
Table 3 (stalk-steel restitution 0.40-0.70 on the steel plate, stalk-steel and stalk-stalk
friction and rolling friction 0, as the paper sets them) and Table 4 (stalk-stalk restitution
0.30-0.60 on the stalk row, stalk-stalk friction and rolling friction 0, stalk-steel 0.372 and
0.656 as in the paper), both from H0 = 350 mm, beside the paper's simulated H1 and the one
sphere's e^2 H0.

Each drop's exact centroid series is stored (``OUT/series/*.npz``), so ``--reanalyse`` reads
the table again with the current definition (``kgsim.experiments.bounce.lab_analysis``)
without simulating. A drop the analysis cannot measure or flags as not measurable
(docs/lab_format.md, bounce conventions) is counted, not averaged.

    python3 bench/bounce_tables.py --table 3 --repeats 12 --out out/bounce_tables
    python3 bench/bounce_tables.py --table 4 --repeats 12 --out out/bounce_tables
    python3 bench/bounce_tables.py --table 3 --reanalyse --out out/bounce_tables

Last line: the stalk's mean H1 at the lowest and highest level of each orientation against
the paper's.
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

import numpy as np  # noqa: E402

# the paper's Tables 3 and 4 (pipelines/data/paper_tables.json)
TABLES = {3: {"factor": "stalk_steel_cr", "surface": "steel", "section": "bounce_stalk_steel"},
          4: {"factor": "stalk_stalk_cr", "surface": "stalk", "section": "bounce_stalk_stalk"}}
UNMEASURABLE = ("gravity_mismatch", "poor_parabola_fit", "no_free_rebound", "long_contact")


def _params(table: int, level: float):
    from kgsim.experiments import Params
    if table == 3:
        return Params(stalk_steel_cr=level, stalk_steel_csf=0.0, stalk_steel_crf=0.0,
                      stalk_stalk_csf=0.0, stalk_stalk_crf=0.0)
    return Params(stalk_stalk_cr=level, stalk_stalk_csf=0.0, stalk_stalk_crf=0.0,
                  stalk_steel_csf=0.372, stalk_steel_cr=0.656)


def _simulate(table, level, orientation, seed, path: Path):
    from kgsim.experiments.bounce import BounceConfig, run_bounce
    cfg = BounceConfig(H0_mm=350.0, surface=TABLES[table]["surface"], orientation=orientation)
    r = run_bounce(cfg, _params(table, level), seed=seed)
    pv = r.provenance if r else r.details
    if "x_mm" not in pv:
        return False
    t = np.asarray(r.t_s if r else pv["t_s"])
    ang = np.asarray(r.orientation_deg if r else pv["orientation_deg"])
    np.savez_compressed(path, t_s=t, x_mm=np.asarray(pv["x_mm"]), z_mm=np.asarray(pv["z_mm"]),
                        angle_deg=ang, first_touch_H1=pv.get("first_touch", {}).get("H1_mm",
                                                                                   math.nan))
    return True


def _analyse(path: Path) -> dict:
    from kgsim.experiments.bounce import lab_analysis
    d = np.load(path)
    lab = lab_analysis(d["t_s"], d["x_mm"] / 1000, d["z_mm"] / 1000, d["angle_deg"])
    lab["first_touch_H1"] = float(d["first_touch_H1"])
    return lab


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--table", type=int, choices=(3, 4), default=3)
    ap.add_argument("--repeats", type=int, default=12, help="drops per level and orientation")
    ap.add_argument("--orientations", default="level,random")
    ap.add_argument("--out", default="out/bounce_tables")
    ap.add_argument("--reanalyse", action="store_true", help="stored series only, no simulation")
    a = ap.parse_args(argv)

    from kgsim.experiments import Params  # noqa: F401
    from kgsim.experiments.bounce import BounceConfig, run_bounce
    from kgsim.shapes import sphere_template

    paper = json.loads((ROOT / "pipelines/data/paper_tables.json").read_text())
    sec = paper[TABLES[a.table]["section"]]
    levels, paper_h1 = sec["sim_cr_levels"], sec["sim_bounce_mm"]
    orients = [o.strip() for o in a.orientations.split(",") if o.strip()]
    out = Path(a.out)
    sdir = out / "series"
    sdir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    rows = []
    for lev, ph1 in zip(levels, paper_h1):
        row = {"cr": lev, "paper_H1_mm": ph1, "e2H0_mm": lev * lev * 350.0}
        for o in orients:
            h1, ft, flagged, failed = [], [], 0, 0
            for s in range(a.repeats):
                f = sdir / f"t{a.table}_{lev:.2f}_{o}_{s}.npz"
                if not f.is_file():
                    if a.reanalyse or not _simulate(a.table, lev, o, s, f):
                        failed += 1
                        continue
                lab = _analyse(f)
                if "error" in lab:
                    failed += 1
                elif any(fl in UNMEASURABLE for fl in lab["flags"]):
                    flagged += 1
                else:
                    h1.append(lab["H1_mm"])
                    ft.append(lab["first_touch_H1"])
            h1 = np.asarray(h1)
            row[o] = {"mean": float(h1.mean()) if len(h1) else math.nan,
                      "sd": float(h1.std(ddof=1)) if len(h1) > 1 else math.nan,
                      "median": float(np.median(h1)) if len(h1) else math.nan,
                      "n": int(len(h1)), "flagged": flagged, "failed": failed,
                      "first_touch_mean": float(np.nanmean(ft)) if len(ft) else math.nan}
        if not a.reanalyse or (out / f"t{a.table}_sphere_{lev:.2f}.json").is_file():
            fs = out / f"t{a.table}_sphere_{lev:.2f}.json"
            if not fs.is_file():
                cfg = BounceConfig(H0_mm=350.0, surface=TABLES[a.table]["surface"],
                                   orientation="horizontal")
                sph = run_bounce(cfg, _params(a.table, lev), seed=0,
                                 template=sphere_template(0.0045))
                fs.write_text(json.dumps({"H1_mm": sph.H1_mm if sph else math.nan,
                                          "H0_mm": sph.H0_mm if sph else math.nan}))
            row["sphere_H1_mm"] = json.loads(fs.read_text())["H1_mm"]
        rows.append(row)
        print(f"{lev:.2f} paper {ph1:7.2f} " + "  ".join(
            f"{o}: {row[o]['mean']:6.1f} +- {row[o]['sd']:5.1f} (n {row[o]['n']}, flagged "
            f"{row[o]['flagged']}, failed {row[o]['failed']}; first touch "
            f"{row[o]['first_touch_mean']:.1f})" for o in orients)
              + f"  sphere {row.get('sphere_H1_mm', math.nan):6.1f}  e2H0 {row['e2H0_mm']:6.1f}",
              flush=True)
    (out / f"table{a.table}.json").write_text(json.dumps(rows, indent=1))
    print(f"{time.perf_counter() - t0:.0f} s")
    lo, hi = rows[0], rows[-1]
    print(f"Table {a.table}: paper {lo['paper_H1_mm']:.1f} -> {hi['paper_H1_mm']:.1f} mm; "
          + ", ".join(f"{o} {lo[o]['mean']:.1f} -> {hi[o]['mean']:.1f} mm" for o in orients))
    return 0


if __name__ == "__main__":
    sys.exit(main())
