"""Acceptance sweeps of the virtual bench tests beside the paper's tables (scripts, not tests).

    python3 bench/virtual_sweeps.py bounce [--repeats N]   # Table 3 (stalk-steel CR sweep)
    python3 bench/virtual_sweeps.py slope                  # Table 2 / Eq. 2 (CSF sweep)
    python3 bench/virtual_sweeps.py pile [--rolling cdt] [--n 200] [--quick]
    python3 bench/virtual_sweeps.py throw [--n 24] [--quick] # Table 9

Each prints a table and ends with one summary line; results are also written as JSON to
``--out`` (default ``out/virtual_tests``).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import numpy as np

from kgsim.experiments import simulate
from kgsim.experiments._params import Params
from kgsim.experiments.bounce import BounceConfig, run_bounce
from kgsim.experiments.pile import PileConfig, QUICK, run_pile

# the paper's numbers (pipelines/data/paper_tables.json; repeated: kgsim must not import
# pipelines)
T3_CR = (0.40, 0.45, 0.50, 0.55, 0.60, 0.65, 0.70)
T3_H1 = (44.23, 50.36, 59.83, 70.64, 86.15, 95.51, 114.10)
T2_CSF = (0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55)
EQ2 = (7.6856, 46.36, 4.0672)          # y1 = a x^2 + b x + c (deg)
T9_RPM = (400, 500, 600, 700)
T9_BENCH = (603.24, 664.70, 1324.21, 1381.75)
T9_SIM = (624.10, 719.63, 1207.35, 1526.31)


def bounce_table(repeats: int = 10, H0: float = 350.0, orientation: str = "random") -> dict:
    """Stalk-steel CR sweep at H0 = 350 mm (paper: CSF, CRF and stalk-stalk CR set to 0; here
    friction 0 as well): mean H1 over random orientations, and the one-sphere value e^2 H0."""
    rows = []
    from kgsim.shapes import sphere_template
    for cr, paper in zip(T3_CR, T3_H1):
        p = Params(stalk_steel_cr=cr, stalk_steel_csf=0.0, stalk_steel_crf=0.0,
                   stalk_stalk_csf=0.0, stalk_stalk_crf=0.0)
        h1 = []
        for s in range(repeats):
            r = run_bounce(BounceConfig(H0_mm=H0, orientation=orientation), p, seed=s)
            if r:
                h1.append(r.H1_mm)
        sph = run_bounce(BounceConfig(H0_mm=H0, orientation="horizontal"), p, seed=0,
                         template=sphere_template(0.0045))
        h1 = np.array(h1)
        rows.append({"cr": cr, "paper_H1_mm": paper, "sim_H1_mm": float(h1.mean()),
                     "sim_H1_sd_mm": float(h1.std(ddof=1)), "n": len(h1),
                     "sim_H1_median_mm": float(np.median(h1)),
                     "sphere_H1_mm": sph.H1_mm, "e2H0_mm": cr * cr * H0})
    print(f"{'CR':>5} {'paper':>8} {'stalk mean':>10} {'sd':>6} {'median':>7} {'sphere':>7} {'e^2 H0':>7}")
    for r in rows:
        print(f"{r['cr']:5.2f} {r['paper_H1_mm']:8.2f} {r['sim_H1_mm']:10.2f} {r['sim_H1_sd_mm']:6.1f} "
              f"{r['sim_H1_median_mm']:7.1f} {r['sphere_H1_mm']:7.1f} {r['e2H0_mm']:7.1f}")
    return {"rows": rows}


def slope_sweep() -> dict:
    rows = []
    for csf in T2_CSF:
        p = Params(stalk_steel_csf=csf)
        ang = []
        for o in ("transverse", "longitudinal", "oblique"):
            r = simulate("slope", {"orientation": o}, p, seed=0, quick=True)
            ang.append(r.angle_deg if r else math.nan)
        a, b, c = EQ2
        rows.append({"csf": csf, "sim_angle_deg": ang, "atan_mu_deg": math.degrees(math.atan(csf)),
                     "paper_eq2_deg": a * csf * csf + b * csf + c})
    print(f"{'CSF':>5} {'transv':>7} {'longit':>7} {'obliq':>7} {'atan mu':>8} {'Eq.2':>7}")
    for r in rows:
        print(f"{r['csf']:5.2f} " + " ".join(f"{v:7.3f}" for v in r["sim_angle_deg"])
              + f" {r['atan_mu_deg']:8.3f} {r['paper_eq2_deg']:7.3f}")
    return {"rows": rows}


def pile_run(rolling: str = "cdt", n: int | None = None, quick: bool = False, seed: int = 0,
             cache_dir=None) -> dict:
    cfg = QUICK if quick else PileConfig()
    if n:
        import dataclasses
        cfg = dataclasses.replace(cfg, n_stalks=n)
    t0 = time.perf_counter()
    r = run_pile(cfg, Params(rolling_model=rolling), seed=seed, cache_dir=cache_dir)
    wall = time.perf_counter() - t0
    p = r.provenance if r else r.details
    out = {"rolling": rolling, "n_stalks": cfg.n_stalks, "wall_s": wall,
           **{k: p.get(k) for k in ("n_spheres", "n_on_plate", "fill_cached", "fill_s", "run_s",
                                     "sim_time_s", "at_rest", "ke_end_J",
                                     "drift_after_rest_mm", "engine")}}
    if r:
        out.update(angle_left_deg=r.angle_left_deg, angle_right_deg=r.angle_right_deg,
                   angle_deg=r.angle_deg, angle_deg_u=r.angle_deg_u, flags=list(r.flags),
                   views=p["views"], front_view=p["front_view"])
        img = p["image"]
        final = p["final_state"]
    else:
        out["error"] = r.message
        img = p.get("image")
    print(json.dumps(out, default=str))
    return out | {"_image": img, "_final": final if r else None}


def throw_table(n: int | None = None, quick: bool = False, seed: int = 0) -> dict:
    rows = []
    for rpm, b, s in zip(T9_RPM, T9_BENCH, T9_SIM):
        cond = {"rpm": rpm}
        if n:
            cond["n_stalks"] = n
        t0 = time.perf_counter()
        r = simulate("throw", cond, Params(), seed=seed, quick=quick)
        wall = time.perf_counter() - t0
        row = {"rpm": rpm, "paper_bench_mm": b, "paper_sim_mm": s, "wall_s": wall}
        if r:
            per = [q["distance_mm"] for q in r.provenance["per_stalk"]]
            row.update(distance_mm=r.distance_mm, distance_mm_u=r.distance_mm_u,
                       launch_speed_mps=r.launch_speed_mps, launch_angle_deg=r.launch_angle_deg,
                       n_thrown=r.provenance["n_thrown"], n_stalks=r.provenance["n_stalks"],
                       per_stalk_median_mm=float(np.nanmedian(per)))
        else:
            row["error"] = r.message
        rows.append(row)
        print(json.dumps(row, default=str), flush=True)
    return {"rows": rows}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="bench/virtual_sweeps.py")
    ap.add_argument("what", choices=("bounce", "slope", "pile", "throw"))
    ap.add_argument("--repeats", type=int, default=10)
    ap.add_argument("--rolling", default="cdt")
    ap.add_argument("--orientation", default="random")
    ap.add_argument("--n", type=int, default=None)
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="out/virtual_tests")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    from kgsim.sysload import busy_cpu_s
    b0, c0, t0 = busy_cpu_s(), sum(os.times()[:4]), time.perf_counter()
    if a.what == "bounce":
        res = bounce_table(a.repeats, orientation=a.orientation)
    elif a.what == "slope":
        res = slope_sweep()
    elif a.what == "pile":
        res = pile_run(a.rolling, a.n, a.quick, a.seed)
        img = res.pop("_image", None)
        fin = res.pop("_final", None)
        if fin is not None:
            np.savez(out / f"pile_{a.rolling}_{res['n_stalks']}_s{a.seed}_final.npz", **fin)
        if img is not None:
            import cv2
            cv2.imwrite(str(out / f"pile_{a.rolling}_{res['n_stalks']}_s{a.seed}.png"), img)
    else:
        res = throw_table(a.n, a.quick, a.seed)
    tag = f"{a.what}" + (f"_{a.rolling}_{a.n}" if a.what == "pile" else "") + \
        (f"_{a.orientation}" if a.what == "bounce" else "")
    (out / f"{tag}.json").write_text(json.dumps(res, indent=1, default=str))
    own = sum(os.times()[:4]) - c0
    print(f"{a.what}: done in {time.perf_counter() - t0:.1f} s (other processes used "
          f"{max(0.0, busy_cpu_s() - b0 - own):.0f} CPU s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
