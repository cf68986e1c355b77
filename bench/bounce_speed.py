#!/usr/bin/env python3
"""Virtual drops (and throws) stepped exactly in the engine and with free flight: time and
the same records.

    python3 bench/bounce_speed.py                 # 20 drops, 2 throws
    python3 bench/bounce_speed.py --drops 40 --throws 0

Each drop is ``kgsim.experiments.run_bounce`` run twice in this process, one after the other:
``BounceConfig(free_flight=False, row_body="per_stalk")`` (the engine steps the whole 0.27 s
fall and 0.40 s after contact, a Python callback reads each 5000 Hz sample, the stalk row is
nine fixed bodies) and the defaults ``free_flight=True, row_body="one"`` (the contact-free
stretches go through ``kgsim.freeflight``, the engine's own step without the contact search;
the row is one fixed body, so its stalks' touching neighbours leave the contact search). The drops cycle over the steel plate and the stalk row, release heights 300,
350, 400 mm, random and level orientations, seeds 0, 1, ... A warm-up drop of each kind and
path runs first, untimed (numba's compiled code is loaded then). Throws are
``run_throw(config_for("throw", {"rpm": ...}, quick=True))`` with ``free_flight`` off and on.

For every record pair it compares the measured values (H0, H1, e, release, contact and apex
times, the first-touch heights, the extra observables: second bounce H2 and e2, rebound
horizontal speed and spin, release tilt) and the recorded series (t, height, axis angle,
centroid x and z); for throws the distance, launch speed and angle, every stalk's values and
its camera points. It prints each drop's times and largest difference, the largest difference
of each quantity, and on the last line: ``bounce_speed drops=<n> exact_s=<wall> free_s=<wall>
speed=<exact/free> [throws=<n> throw_speed=<exact/free>] max_rel_diff=<largest relative
difference of any value> other_cpu_s=<CPU other processes used meanwhile>``. Wall times
count on a quiet machine; a busy one shows in other_cpu_s.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

SCALARS = ("H0_mm", "H1_mm", "e", "t_release_s", "t_contact_s", "t_apex_s")
SERIES = ("t_s", "height_mm", "orientation_deg")
PROV_SERIES = ("x_mm", "z_mm")


def drop_cases(n: int):
    surfaces, heights, orients = ("steel", "stalk"), (300.0, 350.0, 400.0), ("random", "level")
    return [(surfaces[i % 2], heights[(i // 2) % 3], orients[(i // 6) % 2], i) for i in range(n)]


def rel(a, b) -> float:
    """Largest |a - b| / max(|a|, |b|, tiny) over the entries (0 where both are equal or NaN)."""
    a = np.atleast_1d(np.asarray(a, float))
    b = np.atleast_1d(np.asarray(b, float))
    if a.shape != b.shape:
        return math.inf
    both_nan = np.isnan(a) & np.isnan(b)
    d = np.abs(a - b)
    s = np.maximum(np.maximum(np.abs(a), np.abs(b)), 1e-300)
    r = np.where(both_nan | (a == b), 0.0, d / s)
    return float(np.max(r)) if r.size else 0.0


def bounce_values(rec) -> dict:
    """Everything a drop's record carries that a measurement uses, by name."""
    from pipelines.campaign.observables import bounce_extras
    if not rec:
        return {"failure": rec.message}
    pv = rec.provenance
    out = {k: getattr(rec, k) for k in SCALARS}
    out.update({f"first_touch.{k}": v for k, v in pv["first_touch"].items()})
    out.update({f"extra.{k}": v for k, v in bounce_extras(rec).items()})
    out.update({k: getattr(rec, k) for k in SERIES})
    out.update({f"prov.{k}": pv[k] for k in PROV_SERIES})
    out["flags"] = tuple(rec.flags)
    return out


def throw_values(rec) -> dict:
    if not rec:
        return {"failure": rec.message}
    out = {k: getattr(rec, k) for k in ("distance_mm", "distance_mm_u", "launch_speed_mps",
                                        "launch_angle_deg", "x_mm", "y_mm", "t_s")}
    for i, p in enumerate(rec.provenance["per_stalk"]):
        for k in ("distance_mm", "launch_speed_mps", "launch_angle_deg", "n_points"):
            out[f"stalk{i}.{k}"] = p[k]
    out["flags"] = tuple(rec.flags)
    return out


def compare(a: dict, b: dict, worst: dict) -> float:
    """Largest relative difference of a record pair; each quantity's kept in ``worst``."""
    m = 0.0
    for k in sorted(set(a) | set(b)):
        if k not in a or k not in b:
            r = math.inf
        elif isinstance(a[k], (str, tuple)):
            r = 0.0 if a[k] == b[k] else math.inf
        else:
            r = rel(a[k], b[k])
        worst[k] = max(worst.get(k, 0.0), r)
        m = max(m, r)
    return m


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--drops", type=int, default=20)
    ap.add_argument("--throws", type=int, default=2)
    a = ap.parse_args()
    from kgsim.experiments import config_for
    from kgsim.experiments.bounce import BounceConfig, run_bounce
    from kgsim.experiments.throw import run_throw
    from kgsim.sysload import busy_cpu_s
    import dataclasses

    for surf in ("steel", "stalk"):        # warm-up: numba's compiled code loaded, untimed
        for ff in (False, True):
            run_bounce(BounceConfig(H0_mm=100.0, surface=surf, free_flight=ff,
                                    row_body="one" if ff else "per_stalk"), seed=99)
    b0 = busy_cpu_s()
    c0 = sum(os.times()[:2])
    worst: dict = {}
    tot = {False: 0.0, True: 0.0}
    biggest = 0.0
    for surf, H, ori, seed in drop_cases(a.drops):
        recs, wall = {}, {}
        for ff in (False, True):
            t0 = time.perf_counter()
            recs[ff] = run_bounce(BounceConfig(H0_mm=H, surface=surf, orientation=ori,
                                               free_flight=ff,
                                               row_body="one" if ff else "per_stalk"),
                                  seed=seed)
            wall[ff] = time.perf_counter() - t0
            tot[ff] += wall[ff]
        d = compare(bounce_values(recs[False]), bounce_values(recs[True]), worst)
        biggest = max(biggest, d)
        eng = recs[True].provenance["engine"]
        print(f"drop {surf:5s} {H:5.0f} mm {ori:6s} seed {seed:2d}: exact {wall[False]:6.2f} s, "
              f"free flight {wall[True]:5.2f} s ({eng['free_flight_steps']} of {eng['steps']} "
              f"steps in free flight); largest relative difference {d:.3g}", flush=True)
    ttot = {False: 0.0, True: 0.0}
    rpms = (400.0, 700.0, 500.0, 600.0)
    for i in range(a.throws):
        rpm = rpms[i % len(rpms)]
        cfg = config_for("throw", {"rpm": rpm}, quick=True)
        recs, wall = {}, {}
        for ff in (False, True):
            t0 = time.perf_counter()
            recs[ff] = run_throw(dataclasses.replace(cfg, free_flight=ff), seed=i)
            wall[ff] = time.perf_counter() - t0
            ttot[ff] += wall[ff]
        d = compare(throw_values(recs[False]), throw_values(recs[True]), worst)
        biggest = max(biggest, d)
        eng = recs[True].provenance["engine"]
        print(f"throw {rpm:.0f} rpm seed {i}: exact {wall[False]:6.2f} s, free flight "
              f"{wall[True]:5.2f} s ({eng['free_flight_steps']} of {eng['steps']} steps in free "
              f"flight); largest relative difference {d:.3g}", flush=True)
    own = sum(os.times()[:2]) - c0
    other = max(0.0, busy_cpu_s() - b0 - own)
    print("\nlargest relative difference by quantity (0 = identical):")
    for k, v in worst.items():
        print(f"  {k:32s} {v:.3g}")
    line = (f"bounce_speed drops={a.drops} exact_s={tot[False]:.2f} free_s={tot[True]:.2f} "
            f"speed={tot[False] / max(tot[True], 1e-9):.2f}")
    if a.throws:
        line += (f" throws={a.throws} throw_exact_s={ttot[False]:.2f} "
                 f"throw_free_s={ttot[True]:.2f} throw_speed={ttot[False] / max(ttot[True], 1e-9):.2f}")
    print(line + f" max_rel_diff={biggest:.3g} other_cpu_s={other:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
