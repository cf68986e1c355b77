#!/usr/bin/env python3
"""One quick stacking-bench pile, this checkout against an older commit: time and same result.

    python3 bench/pile_speed.py                      # against 7b7bf20 (before the engine work)
    python3 bench/pile_speed.py --old <commit> --threads 2 --reps 3
    python3 bench/pile_speed.py --new <commit>       # a commit in place of this checkout

Each pile is ``kgsim.experiments.simulate("pile", {}, Params(), seed=0, quick=True)`` in its
own process (one numba thread unless ``--threads``), with its filled funnel already cached
(each checkout fills it once first, untimed: a campaign fills a design's funnel once and runs
it many times). The older commit (and ``--new``'s, else this checkout) is taken out with
``git archive`` into a temporary folder.
The runs alternate old, new (and new with ``--threads``), ``--reps`` times. For each run the
process's CPU time and wall time are printed, with the pile's angle, its step count and a
hash of its record (angles, uncertainties, profile, final sphere centres, photo): the same
hash means the same result bit for bit. Where the hashes differ (an engine change that moves
round-off), the line says so and gives the angle difference; ``--seeds 1 2 3`` then runs one
pile of each further seed on both checkouts (untimed, each filling its own funnel) and prints,
for the angle, the silhouette's height and its base width, the mean difference against the
seed-to-seed standard deviations and the p value of Welch's two-sample t test: a change that
only moves round-off leaves the mean difference well inside that scatter.

Last line: ``pile_speed old_cpu_s=<median> new_cpu_s=<median> speed_cpu=<old/new>
speed_wall=<old/new> [speed_wall_threads<N>=<old 1 thread / new N threads, wall>
new_threads_wall_gain=<new 1 thread / new N threads, wall> new_threads_cpu_cost=<N threads' CPU /
1 thread's> [old_threads_wall_gain=... old_threads_cpu_cost=... with --old-threads]]
identical=<True|False: every run, threaded ones included, gave the same record> [speed_cpu_per_step=...
old_hash=... new_hash=... d_angle_deg=<new - old>] [seeds=... mean_d_angle_deg=... sd_old_angle_deg=... sd_new_angle_deg=...
p_angle_deg=<Welch two-sample t test>, the same for height_mm and width_mm] other_cpu_s=<CPU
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
import inspect
from kgsim.experiments import Params, simulate
from kgsim.experiments import pile as _pile
th = int(sys.argv[2])
kw = {"threads": th} if th > 1 else {}
if th > 1 and "threads" not in inspect.signature(_pile.run_pile).parameters:
    # an engine from before run_pile(threads=): its Bench passes keywords on to Scene
    from kgsim.experiments import _engine as _E
    _init = _E.Bench.__init__
    def _init_threads(self, *a, **k):
        k.setdefault("threads", th)
        _init(self, *a, **k)
    _E.Bench.__init__ = _init_threads
    kw = {}
rec = simulate("pile", {}, Params(), seed=int(sys.argv[3]), quick=True, cache_dir=sys.argv[1], **kw)
cpu, wall = time.process_time() - c0, time.perf_counter() - w0
pv = rec.provenance
h = hashlib.sha256()
for a in ([rec.angle_deg, rec.angle_left_deg, rec.angle_right_deg, rec.angle_deg_u],
          rec.profile_x, rec.profile_h, pv["final_state"]["centres"], pv["image"],
          pv["photo_angles_deg"]):
    h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
# height and base width of the silhouette (mm): the record's, else from its profile (the
# columns above a tenth of the peak)
x, hh = np.asarray(rec.profile_x, float), np.asarray(rec.profile_h, float)
H = getattr(rec, "height_mm", float("nan"))        # older records have no height or width
H = H if np.isfinite(H) else float(np.nanmax(hh))
on = x[hh > 0.1 * np.nanmax(hh)]
W = getattr(rec, "base_width_mm", float("nan"))
W = W if np.isfinite(W) else (float(on.max() - on.min()) if len(on) else float("nan"))
print(f"pile cpu_s={cpu:.3f} wall_s={wall:.3f} angle={rec.angle_deg!r} steps={pv['engine']['steps']} "
      f"fill_cached={pv['fill_cached']} hash={h.hexdigest()[:16]} height_mm={H!r} width_mm={W!r}")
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
    ap.add_argument("--new", default=None,
                    help="a commit to time in place of this checkout (taken out like --old)")
    ap.add_argument("--reps", type=int, default=2)
    ap.add_argument("--threads", type=int, default=1, help="also time this checkout with this many threads")
    ap.add_argument("--old-threads", action="store_true",
                    help="with --threads, time the old commit on that many threads too")
    ap.add_argument("--seeds", type=int, nargs="*", default=[],
                    help="further seeds run once on both checkouts (untimed): the angles' mean difference")
    args = ap.parse_args()
    from kgsim.sysload import busy_cpu_s
    with tempfile.TemporaryDirectory() as tmp:
        trees = {}
        for name, commit in (("old", args.old), ("new", args.new)):
            if commit is None:
                trees[name] = ROOT
                continue
            trees[name] = Path(tmp) / name
            trees[name].mkdir()
            arch = subprocess.run(["git", "-C", str(ROOT), "archive", commit], capture_output=True)
            if arch.returncode != 0:
                print(f"pile_speed: cannot take commit {commit} out of {ROOT} "
                      f"({arch.stderr.decode().strip()}); nothing to compare")
                return 0
            subprocess.run(["tar", "-x", "-C", str(trees[name])], input=arch.stdout, check=True)
        old, new = trees["old"], trees["new"]
        runs = [("old", old, 1), ("new", new, 1)]
        if args.threads > 1:
            runs += ([("old_threads", old, args.threads)] if args.old_threads else []) + [("new_threads", new, args.threads)]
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
        seeds = {"old": {0: res["old"][0]}, "new": {0: res["new"][0]}}
        for sd in args.seeds:
            for name, tree in (("old", old), ("new", new)):
                r = run_child(tree, caches[name], 1, sd)
                seeds[name][sd] = r
                print(f"  seed {sd} {name:3s} angle={r['angle']} height_mm={float(r['height_mm']):.2f} "
                      f"width_mm={float(r['width_mm']):.2f} steps={r['steps']} hash={r['hash']}", flush=True)
    med = {n: (statistics.median(float(r["cpu_s"]) for r in v), statistics.median(float(r["wall_s"]) for r in v))
           for n, v in res.items()}
    same = len({r["hash"] for v in res.values() for r in v}) == 1
    line = (f"pile_speed old_cpu_s={med['old'][0]:.2f} new_cpu_s={med['new'][0]:.2f} "
            f"speed_cpu={med['old'][0] / med['new'][0]:.2f} speed_wall={med['old'][1] / med['new'][1]:.2f}")
    if "new_threads" in med:
        # each code on threads against itself on one thread: a threaded wall time is its own
        # figure, not a speed against the one-thread baseline
        line += (f" speed_wall_threads{args.threads}={med['old'][1] / med['new_threads'][1]:.2f}"
                 f" new_threads_wall_gain={med['new'][1] / med['new_threads'][1]:.2f}"
                 f" new_threads_cpu_cost={med['new_threads'][0] / med['new'][0]:.2f}")
    if "old_threads" in med:
        line += (f" old_threads_wall_gain={med['old'][1] / med['old_threads'][1]:.2f}"
                 f" old_threads_cpu_cost={med['old_threads'][0] / med['old'][0]:.2f}")
    line += f" identical={same}"
    if not same:
        # another trajectory can need another number of steps to come to rest: CPU per step too
        st = {n: statistics.median(float(r["cpu_s"]) / int(r["steps"]) for r in res[n]) for n in ("old", "new")}
        line += (f" speed_cpu_per_step={st['old'] / st['new']:.2f} old_hash={res['old'][0]['hash']} new_hash={res['new'][0]['hash']}"
                 f" d_angle_deg={float(res['new'][0]['angle']) - float(res['old'][0]['angle']):+.4f}")
    if args.seeds:
        # the two engines fill their own funnels, so a seed's two piles are independent draws:
        # Welch's two-sample t test of each quantity's mean, old against new, over the seeds
        from scipy.stats import ttest_ind
        ks = sorted(seeds["old"])
        line += f" seeds={','.join(map(str, ks))}"
        for q, key in (("angle_deg", "angle"), ("height_mm", "height_mm"), ("width_mm", "width_mm")):
            o = [float(seeds["old"][k][key]) for k in ks]
            n_ = [float(seeds["new"][k][key]) for k in ks]
            p = ttest_ind(n_, o, equal_var=False).pvalue
            line += (f" mean_d_{q}={statistics.mean(n_) - statistics.mean(o):+.3f}"
                     f" sd_old_{q}={statistics.stdev(o):.3f} sd_new_{q}={statistics.stdev(n_):.3f} p_{q}={p:.3f}")
    print(line + f" other_cpu_s={other:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
