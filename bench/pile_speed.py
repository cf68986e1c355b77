#!/usr/bin/env python3
"""One quick stacking-bench pile, this checkout against an older commit: time and same result.

    python3 bench/pile_speed.py                      # against 7b7bf20 (before the engine work)
    python3 bench/pile_speed.py --old <commit> --threads 2 --reps 3

Each pile is ``kgsim.experiments.simulate("pile", {}, Params(), seed=0, quick=True)`` in its
own process (one numba thread unless ``--threads``), with its filled funnel already cached
(each checkout fills it once first, untimed: a campaign fills a design's funnel once and runs
it many times). The older commit is taken out with ``git archive`` into a temporary folder.
The runs alternate old, new (and new with ``--threads``), ``--reps`` times. For each run the
process's CPU time and wall time are printed, with the pile's angle, its step count and a
hash of its record (angles, uncertainties, profile, final sphere centres, photo): the same
hash means the same result bit for bit. Where the hashes differ (an engine change that moves
round-off), the line says so and gives the angle difference; ``--seeds 1 2 3`` then runs one
pile of each further seed on both checkouts (untimed, each filling its own funnel) and prints
the mean angle difference against the seed-to-seed standard deviation: a change that only
moves round-off leaves the mean difference well inside that scatter.

Last line: ``pile_speed old_cpu_s=<median> new_cpu_s=<median> speed_cpu=<old/new>
speed_wall=<old/new> [speed_wall_threads=...] identical=<True|False> [speed_cpu_per_step=...
old_hash=... new_hash=... d_angle_deg=<new - old>] [seeds=... mean_d_angle_deg=... sd_angle_deg=...] other_cpu_s=<CPU
other processes used during the timed runs>``. A busy machine shows in other_cpu_s; wall ratios
count on a quiet one.
"""
from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CHILD = r'''
import hashlib, sys, time
import numpy as np
c0, w0 = time.process_time(), time.perf_counter()
from kgsim.experiments import Params, simulate
kw = {"threads": int(sys.argv[2])} if int(sys.argv[2]) > 1 else {}
rec = simulate("pile", {}, Params(), seed=int(sys.argv[3]), quick=True, cache_dir=sys.argv[1], **kw)
cpu, wall = time.process_time() - c0, time.perf_counter() - w0
pv = rec.provenance
h = hashlib.sha256()
for a in ([rec.angle_deg, rec.angle_left_deg, rec.angle_right_deg, rec.angle_deg_u],
          rec.profile_x, rec.profile_h, pv["final_state"]["centres"], pv["image"],
          pv["photo_angles_deg"]):
    h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
print(f"pile cpu_s={cpu:.3f} wall_s={wall:.3f} angle={rec.angle_deg!r} steps={pv['engine']['steps']} "
      f"fill_cached={pv['fill_cached']} hash={h.hexdigest()[:16]}")
'''


def run_child(tree: Path, cache: str, threads: int, seed: int = 0) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree), NUMBA_NUM_THREADS=str(max(threads, 1)))
    p = subprocess.run([sys.executable, "-c", CHILD, cache, str(threads), str(seed)], capture_output=True,
                       text=True, env=env, cwd=tree)
    if p.returncode != 0:
        raise SystemExit(f"pile run in {tree} failed:\n{p.stderr[-3000:]}")
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("pile ")][-1]
    return dict(kv.split("=", 1) for kv in line.split()[1:])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--old", default="7b7bf20", help="the commit to compare with (default 7b7bf20)")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1, help="also time this checkout with this many threads")
    ap.add_argument("--seeds", type=int, nargs="*", default=[],
                    help="further seeds run once on both checkouts (untimed): the angles' mean difference")
    args = ap.parse_args()
    from kgsim.sysload import busy_cpu_s
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "old"
        old.mkdir()
        arch = subprocess.run(["git", "-C", str(ROOT), "archive", args.old], capture_output=True)
        if arch.returncode != 0:
            print(f"pile_speed: cannot take commit {args.old} out of {ROOT} "
                  f"({arch.stderr.decode().strip()}); nothing to compare")
            return 0
        subprocess.run(["tar", "-x", "-C", str(old)], input=arch.stdout, check=True)
        runs = [("old", old, 1), ("new", ROOT, 1)] + ([("new_threads", ROOT, args.threads)] if args.threads > 1 else [])
        caches = {name: str(Path(tmp) / f"cache_{name}") for name, _, _ in runs}
        for name, tree, th in runs:      # fill each funnel once (and compile), untimed
            r = run_child(tree, caches[name], th)
            print(f"# warm-up {name}: fill_cached={r['fill_cached']} cpu_s={r['cpu_s']}", flush=True)
        res = {name: [] for name, _, _ in runs}
        other = 0.0
        for k in range(args.reps):
            for name, tree, th in runs:
                b0 = busy_cpu_s()
                r = run_child(tree, caches[name], th)
                other += max(0.0, busy_cpu_s() - b0 - float(r["cpu_s"]))
                res[name].append(r)
                print(f"  rep {k + 1} {name:11s} threads={th} cpu_s={r['cpu_s']:>7s} wall_s={r['wall_s']:>7s} "
                      f"angle={r['angle']} steps={r['steps']} hash={r['hash']}", flush=True)
        seeds = {"old": {0: float(res["old"][0]["angle"])}, "new": {0: float(res["new"][0]["angle"])}}
        for sd in args.seeds:
            for name, tree in (("old", old), ("new", ROOT)):
                r = run_child(tree, caches[name], 1, sd)
                seeds[name][sd] = float(r["angle"])
                print(f"  seed {sd} {name:3s} angle={r['angle']} steps={r['steps']} hash={r['hash']}", flush=True)
    med = {n: (statistics.median(float(r["cpu_s"]) for r in v), statistics.median(float(r["wall_s"]) for r in v))
           for n, v in res.items()}
    same = len({r["hash"] for v in res.values() for r in v}) == 1
    line = (f"pile_speed old_cpu_s={med['old'][0]:.2f} new_cpu_s={med['new'][0]:.2f} "
            f"speed_cpu={med['old'][0] / med['new'][0]:.2f} speed_wall={med['old'][1] / med['new'][1]:.2f}")
    if "new_threads" in med:
        line += f" speed_wall_threads{args.threads}={med['old'][1] / med['new_threads'][1]:.2f}"
    line += f" identical={same}"
    if not same:
        # another trajectory can need another number of steps to come to rest: CPU per step too
        st = {n: statistics.median(float(r["cpu_s"]) / int(r["steps"]) for r in res[n]) for n in ("old", "new")}
        line += (f" speed_cpu_per_step={st['old'] / st['new']:.2f} old_hash={res['old'][0]['hash']} new_hash={res['new'][0]['hash']}"
                 f" d_angle_deg={float(res['new'][0]['angle']) - float(res['old'][0]['angle']):+.4f}")
    if args.seeds:
        ks = sorted(seeds["old"])
        d = [seeds["new"][k] - seeds["old"][k] for k in ks]
        sd_old = statistics.stdev(seeds["old"][k] for k in ks)
        line += (f" seeds={','.join(map(str, ks))} mean_d_angle_deg={statistics.mean(d):+.3f}"
                 f" sd_angle_deg={sd_old:.3f}")
    print(line + f" other_cpu_s={other:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
