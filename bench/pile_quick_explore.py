"""Explore quick stacking configurations: one pile per call, printed as one line.

    PYTHONPATH=. python bench/pile_quick_explore.py n=150 lift=100 csf=0.393 crf=0.072 seed=0

Keys (default: kgsim.experiments.pile.QUICK): n (stalks), base (fixed-base radius, mm; 0 =
flat plate), soft (shear-modulus scale), dtf (Rayleigh fraction), out (outlet height, mm), od
(outlet diameter, mm), half (plate half width, mm), lift (mm/s) / from (mm) (lifting funnel),
skin (mm), views, csf / crf / scrf (stalk-stalk static, rolling; stalk-steel rolling
friction), seed.
The last line is the pile angle (deg).
"""
from __future__ import annotations

import dataclasses
import sys
import time

from kgsim.experiments import Params
from kgsim.experiments.pile import QUICK, run_pile


def main(argv):
    kv = dict(a.split("=", 1) for a in argv)
    keys = {"n": ("n_stalks", int), "base": ("base_radius_mm", float),
            "soft": ("stiffness_scale", float), "dtf": ("dt_fraction", float),
            "out": ("outlet_above_plate_mm", float), "od": ("funnel_outlet_diameter_mm", float),
            "half": ("plate_half_mm", float), "max": ("max_s", float), "ke": ("rest_ke_J", float),
            "skin": ("skin_mm", float), "views": ("views", int),
            "lift": ("lift_speed_mm_s", float), "from": ("lift_from_mm", float)}
    c = dataclasses.replace(QUICK, **{f: t(kv[k]) for k, (f, t) in keys.items() if k in kv})
    p = Params(stalk_stalk_csf=float(kv.get("csf", 0.393)),
               stalk_stalk_crf=float(kv.get("crf", 0.072)),
               stalk_steel_crf=float(kv.get("scrf", 0.144)))
    t0 = time.perf_counter()
    r = run_pile(c, p, seed=int(kv.get("seed", 0)))
    wall = time.perf_counter() - t0
    if not r:
        pr = r.details
        print("FAILED", r, {k: pr.get(k) for k in ("n_on_plate", "n_fell_off", "n_in_funnel",
                                                     "sim_time_s", "run_s")})
        if kv.get("png") and "image" in pr:
            import cv2
            cv2.imwrite(kv["png"], pr["image"])
        print("nan")
        return
    pr = r.provenance
    eng = pr["engine"]
    views = " ".join(f"{v['angle_left_deg']:.1f}/{v['angle_right_deg']:.1f}" for v in pr["views"])
    print(f"{kv} views_mean {pr['angle_views_mean_deg']:.2f} angle {r.angle_deg:.2f} u {r.angle_deg_u:.2f} L {r.angle_left_deg:.1f} "
          f"R {r.angle_right_deg:.1f} top {max(r.profile_h):.0f}mm on {pr['n_on_plate']} "
          f"fell {pr['n_fell_off']} funnel {pr['n_in_funnel']} rest {pr['at_rest']} "
          f"t_sim {pr['sim_time_s']:.2f} steps {eng['steps']} dt {eng['dt_s'] * 1e6:.1f}us "
          f"fill {pr['fill_s']:.1f}s run {pr['run_s']:.1f}s wall {wall:.1f}s "
          f"empty {pr['funnel_empty_s']:.2f}s drift {pr['drift_after_rest_mm']:.2f}mm flags {r.flags}")
    print("views", views)
    if kv.get("png"):
        import cv2
        cv2.imwrite(kv["png"], pr["image"])
    print(f"{r.angle_deg:.2f}")


if __name__ == "__main__":
    main(sys.argv[1:])
