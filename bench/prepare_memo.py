#!/usr/bin/env python3
"""Scene._prepare's memo timed: short run_steps calls and DEM impacts with the step set-up
kept between calls and with it redone on every call (what every call did before the memo).

    python3 bench/prepare_memo.py [--impacts 16] [--calls 4000]

Two workloads, each run both ways one after the other in this process (the memo defeated by
clearing ``Scene._prep_key`` before each call): ``run_steps(1)`` calls on a stalk over a steel
plate (the per-call overhead: set-up, argument list, kernel dispatch, sphere update), and
``pipelines.models._impact`` (the diagnosis's DEM impact of a stalk on the steel plate and on
the stalk row, a callback every 0.2 ms, the tests' and ``kg diagnose``'s bounce model), over
tilts 0, 20, 40, 60 deg. Every final state and impact result of the two ways is compared (they
must be equal bit for bit). Last line: ``prepare_memo call_us_fresh=<> call_us_memo=<>
impacts=<n> impact_s_fresh=<> impact_s_memo=<> speed=<fresh/memo, impacts> identical=<yes|no>
other_cpu_s=<CPU other processes used meanwhile>``.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--impacts", type=int, default=16)
    ap.add_argument("--calls", type=int, default=4000)
    a = ap.parse_args()
    from kgsim import Scene
    from kgsim.experiments import Params
    from kgsim.experiments import _engine as E
    from kgsim.sysload import busy_cpu_s
    from pipelines import models as M

    fresh_calls = {"on": False}
    real_prepare = Scene._prepare

    def prepare(self):
        if fresh_calls["on"]:
            self._prep_key = None       # the set-up redone on this call
        return real_prepare(self)
    Scene._prepare = prepare

    def stalk_on_plate():
        b = E.Bench(Params(), templates=[E.template("medium")], dt_fraction=0.02)
        b.plate(centre=(0, 0, 0), normal=(0, 0, 1), half_size=(0.15, 0.15))
        b.add_clump(E.template("medium"), (0.0, 0.0, 0.02), (1.0, 0.0, 0.0, 0.0))
        return b.scene

    p = Params()
    cases = [(s, t) for t in (0.0, 20.0, 40.0, 60.0) for s in ("steel", "stalk")]
    cases = (cases * (a.impacts // len(cases) + 1))[:a.impacts]
    M._impact("stalk", 10.0, p, 2.6, "medium", 0.05, 0.5)      # numba's code loaded, untimed
    b0, c0 = busy_cpu_s(), sum(os.times()[:2])
    call_us, imp_s, states, impacts = {}, {}, {}, {}
    for fresh in (True, False, True, False):     # twice each way, alternating
        fresh_calls["on"] = fresh
        sc = stalk_on_plate()
        sc.run_steps(1)
        t0 = time.perf_counter()
        for _ in range(a.calls):
            sc.run_steps(1)
        call_us[fresh] = min(call_us.get(fresh, 1e9), (time.perf_counter() - t0) / a.calls * 1e6)
        states[fresh] = np.concatenate([sc.a[k].ravel() for k in ("b_pos", "b_q", "b_vel", "b_L")])
        t0 = time.perf_counter()
        impacts[fresh] = [M._impact(s, t, p, 2.6, "medium", 0.05, 0.5) for s, t in cases]
        imp_s[fresh] = min(imp_s.get(fresh, 1e9), time.perf_counter() - t0)
    own = sum(os.times()[:2]) - c0
    other = max(0.0, busy_cpu_s() - b0 - own)
    Scene._prepare = real_prepare
    same = np.array_equal(states[True], states[False]) and impacts[True] == impacts[False]
    print(f"run_steps(1): {call_us[True]:.1f} us a call with the set-up on every call, "
          f"{call_us[False]:.1f} us with the memo")
    print(f"{a.impacts} DEM impacts (pipelines.models._impact): {imp_s[True]:.2f} s with the "
          f"set-up on every call, {imp_s[False]:.2f} s with the memo")
    print(f"prepare_memo call_us_fresh={call_us[True]:.1f} call_us_memo={call_us[False]:.1f} "
          f"impacts={a.impacts} impact_s_fresh={imp_s[True]:.2f} impact_s_memo={imp_s[False]:.2f} "
          f"speed={imp_s[True] / max(imp_s[False], 1e-9):.2f} identical={'yes' if same else 'no'} "
          f"other_cpu_s={other:.1f}")
    return 0 if same else 1


if __name__ == "__main__":
    sys.exit(main())
