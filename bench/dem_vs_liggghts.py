#!/usr/bin/env python3
"""Time kgsim's sphere fast path against LIGGGHTS 3.8.0 on the pour problem, in one sitting.

    python3 bench/dem_vs_liggghts.py                         # N = 5k, 20k, 80k; 20,000 steps
    python3 bench/dem_vs_liggghts.py --n 5000 20000 --steps 5000 --np 1   # a quicker check

For each N the two codes run alternately (ours 1 thread, LIGGGHTS 1 process, ours 2 threads,
LIGGGHTS 2 MPI processes), each as its own process, and the CPU time that *other* processes
used meanwhile is recorded from /proc/stat (a run with a large ``other_cpu_s`` was disturbed;
the machine is a shared 2-core one).  Installs nothing: LIGGGHTS runs only if ``liggghts`` is
on PATH (``apt-get install -y liggghts``), through ``bench/liggghts_ref/run_liggghts.sh``;
otherwise ours is compared with the documented reference run of bench/liggghts_ref/README.md
(another sitting, so those ratios are only indicative) and the script says so.

Prints a table of throughputs and ratios, the physics cross-check (z of centre of mass of the
settled bed and the KE history at the 5000-step marks, within 5 %), the numba compile time
(cold and from cache), and on its last line the headline ratios.
"""
from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kgsim.fastpath.pour import REFERENCE_TABLE, REFERENCE_WALL_S  # noqa: E402

RUN_LIGGGHTS = ROOT / "bench" / "liggghts_ref" / "run_liggghts.sh"
TOL = 0.05


def busy_s() -> float:
    """Busy CPU seconds of the whole machine (/proc/stat), as run_liggghts.sh counts them."""
    from kgsim.sysload import busy_cpu_s
    return busy_cpu_s()


def run_ours(n: int, steps: int, threads: int, env=None) -> dict:
    cmd = [sys.executable, "-m", "pipelines.cli", "bench", "dem", "--n", str(n),
           "--steps", str(steps), "--threads", str(threads)]
    b0 = busy_s()
    t0 = os.times()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
    t1 = os.times()
    b1 = busy_s()
    if p.returncode != 0:
        raise SystemExit(f"kg bench dem failed:\n{p.stderr}")
    own = (t1.children_user - t0.children_user) + (t1.children_system - t0.children_system)
    out = p.stdout
    rows = [(int(a), float(b), int(c), float(d)) for a, b, c, d in
            re.findall(r"^\s*(\d+)\s+([-\d.e+]+)\s+(\d+)\s+([-\d.e+]+)\s*$", out, re.M)]
    wall = max(1e-9, float(re.search(r"wall_s=([\d.]+)", out).group(1)))
    comp = re.search(r"compile/cache load ([\d.]+) s", out)
    return {"code": "kgsim", "n": n, "steps": steps, "par": threads, "wall_s": wall,
            "rate": n * steps / wall, "us": 1e6 * wall / (n * steps), "rows": rows,
            "own_cpu_s": own, "other_cpu_s": max(0.0, b1 - b0 - own),
            "compile_s": float(comp.group(1)) if comp else float("nan")}


def run_liggghts(n: int, steps: int, nproc: int, logdir: str) -> dict:
    env = dict(os.environ, LOGDIR=logdir)
    p = subprocess.run(["bash", str(RUN_LIGGGHTS), str(n), str(steps), str(nproc)],
                       capture_output=True, text=True, env=env)
    if p.returncode != 0:
        raise SystemExit(f"run_liggghts.sh failed:\n{p.stdout}\n{p.stderr}")
    last = p.stdout.strip().splitlines()[-1]
    kv = dict(re.findall(r"(\w+)=([^\s]+)", last))
    log = Path(logdir) / f"log.pour.N{n}.S{steps}.np{nproc}"
    rows, on = [], False
    for line in log.read_text().splitlines():
        if re.match(r"^\s*Step\s+Atoms", line):
            on = True
            continue
        if line.startswith("Loop time"):
            on = False
        f = line.split()
        if on and len(f) == 6:
            rows.append((int(f[0]), float(f[2]), int(float(f[3])), float(f[4])))
    wall = float(kv["wall_s"])
    return {"code": "liggghts", "n": n, "steps": steps, "par": nproc, "wall_s": wall,
            "rate": n * steps / wall, "us": 1e6 * wall / (n * steps), "rows": rows,
            "own_cpu_s": float(kv.get("own_cpu_s", "nan")),
            "other_cpu_s": float(kv.get("other_cpu_s", "nan"))}


def reference_liggghts(n: int, steps: int, nproc: int) -> dict | None:
    """The README's documented run (20,000 steps), scaled to ``steps`` by time per step."""
    w = REFERENCE_WALL_S.get((n, nproc))
    if w is None:
        return None
    w = w * steps / 20000
    rows = [r for r in REFERENCE_TABLE.get(n, []) if r[0] <= steps]
    return {"code": "liggghts(README)", "n": n, "steps": steps, "par": nproc, "wall_s": w,
            "rate": n * steps / w, "us": 1e6 * w / (n * steps), "rows": rows,
            "own_cpu_s": float("nan"), "other_cpu_s": float("nan")}


def compile_times() -> tuple[float, float]:
    """First call with an empty numba cache, then from that cache (each a fresh process)."""
    d = tempfile.mkdtemp(prefix="kgsim_numba_cache_")
    env = dict(os.environ, NUMBA_CACHE_DIR=d)
    try:
        cold = run_ours(200, 10, 1, env)["compile_s"]
        warm = run_ours(200, 10, 1, env)["compile_s"]
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return cold, warm


def physics(ours: dict, ref: dict) -> list[str]:
    """z_cm of the settled bed and KE at the 5000-step marks, ours vs LIGGGHTS."""
    lines = []
    rr = {r[0]: r for r in ref["rows"]}
    ke0 = ours["rows"][0][1]
    for step, ke, cn, zcm in ours["rows"]:
        if step not in rr:
            continue
        _, ke_l, cn_l, z_l = rr[step]
        dke = ke / ke_l - 1.0 if ke_l > 0 else float("nan")
        dz = zcm / z_l - 1.0
        dcn = cn / cn_l - 1.0 if cn_l > 0 else 0.0
        # a settled bed's KE is the noise of a quasi-static packing: judged only while the
        # KE is above 1e-3 of the initial (the dynamic phase)
        dyn = ke_l > 1e-3 * ke0
        ok_ke = (abs(dke) <= TOL) if dyn else None
        lines.append(f"  N={ours['n']:>6} step {step:>6}: KE {ke:.4g} vs {ke_l:.4g} J "
                     f"({100 * dke:+.1f} %{'' if dyn else ', settled: not judged'}"
                     f"{'' if ok_ke is None else (' ok' if ok_ke else ' OUTSIDE 5 %')}), "
                     f"contacts x2 {cn} vs {cn_l} ({100 * dcn:+.1f} %), "
                     f"z_cm {zcm:.5f} vs {z_l:.5f} m ({100 * dz:+.2f} %"
                     f"{' ok' if abs(dz) <= TOL else ' OUTSIDE 5 %'})")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, nargs="+", default=[5000, 20000, 80000])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--np", type=int, nargs="+", default=[1, 2],
                    help="thread / process counts to time (default 1 2)")
    ap.add_argument("--np2-max-n", type=int, default=80000,
                    help="time 2 threads/processes only for N up to this (default 80000)")
    ap.add_argument("--liggghts-max-n", type=int, default=10**9,
                    help="above this N use the README's documented LIGGGHTS run instead of "
                         "running LIGGGHTS (its 80k run alone takes ~6 min on a quiet machine)")
    ap.add_argument("--no-compile", action="store_true", help="skip the compile-time runs")
    args = ap.parse_args()

    have = shutil.which("liggghts") is not None
    logdir = tempfile.mkdtemp(prefix="liggghts_logs_")
    print(f"# machine: {os.cpu_count()} CPUs; LIGGGHTS on PATH: {have}"
          + ("" if have else " -> comparing with the README's documented reference run "
             "(another sitting: ratios only indicative)"))
    comp = (float("nan"), float("nan")) if args.no_compile else compile_times()
    print(f"# numba compile: cold {comp[0]:.2f} s, from cache {comp[1]:.2f} s")
    results = []
    for n in args.n:
        for par in args.np:
            if par > 1 and n > args.np2_max_n:
                continue
            o = run_ours(n, args.steps, par)
            results.append(o)
            print(f"  kgsim    N={n:>6} threads={par} wall={o['wall_s']:8.2f} s "
                  f"us/sphere-step={o['us']:.4f} own_cpu_s={o['own_cpu_s']:.1f} "
                  f"other_cpu_s={o['other_cpu_s']:.1f} ({time.strftime('%H:%M:%S')})", flush=True)
            lg = run_liggghts(n, args.steps, par, logdir) if have and n <= args.liggghts_max_n \
                else reference_liggghts(n, args.steps, par)
            if lg is not None:
                results.append(lg)
                print(f"  {lg['code']:<8} N={n:>6} procs={par}   wall={lg['wall_s']:8.2f} s "
                      f"us/sphere-step={lg['us']:.4f} own_cpu_s={lg['own_cpu_s']:.1f} "
                      f"other_cpu_s={lg['other_cpu_s']:.1f}",
                      flush=True)

    def get(code, n, par):
        for r in results:
            if r["code"].startswith(code) and r["n"] == n and r["par"] == par:
                return r
        return None

    print("\n| N | threads / processes | kgsim s | LIGGGHTS s | kgsim us/sphere-step | "
          "LIGGGHTS us/sphere-step | kgsim / LIGGGHTS throughput | own CPU s (kgsim, LIGGGHTS) | "
          "other CPU s (kgsim, LIGGGHTS) |")
    print("|---|---|---|---|---|---|---|---|---|")
    ratios = {}
    for n in args.n:
        for par in args.np:
            o, lg = get("kgsim", n, par), get("liggghts", n, par)
            if o is None:
                continue
            ratio = lg["rate"] and o["rate"] / lg["rate"] if lg else float("nan")
            ratios[(n, par)] = ratio
            print(f"| {n} | {par} | {o['wall_s']:.2f} | {lg['wall_s'] if lg else float('nan'):.2f}"
                  f" | {o['us']:.4f} | {lg['us'] if lg else float('nan'):.4f} | {ratio:.2f} | "
                  f"{o['own_cpu_s']:.1f}, {lg['own_cpu_s'] if lg else float('nan'):.1f} | "
                  f"{o['other_cpu_s']:.1f}, {lg['other_cpu_s'] if lg else float('nan'):.1f} |")
    print()
    speedups = {}
    for n in args.n:
        o1, o2 = get("kgsim", n, 1), get("kgsim", n, 2)
        if o1 and o2:
            speedups[n] = o2["rate"] / o1["rate"]
            print(f"kgsim 2-thread speed-up over 1 thread, N={n}: {speedups[n]:.2f} (target 1.7)")
    o5, o80 = get("kgsim", min(args.n), 1), get("kgsim", max(args.n), 1)
    flat = o80["us"] / o5["us"] if o5 and o80 else float("nan")
    if o5 and o80 and o5 is not o80:
        print(f"kgsim time per sphere-step N={max(args.n)} / N={min(args.n)} (1 thread): "
              f"{flat:.3f} (target <= 1.2)")
    print("\nphysics cross-check (kgsim 1 thread vs LIGGGHTS 1 process, tolerance 5 %):")
    for n in args.n:
        o, lg = get("kgsim", n, 1), get("liggghts", n, 1)
        if o and lg:
            print("\n".join(physics(o, lg)))
    r1 = min((v for (n, p), v in ratios.items() if p == 1), default=float("nan"))
    r2 = min((v for (n, p), v in ratios.items() if p == 2), default=float("nan"))
    su = min(speedups.values(), default=float("nan"))
    src = "liggghts" if have else "README-reference"
    print(f"kgsim_over_liggghts_1thread_min={r1:.3f} kgsim_over_liggghts_2thread_min={r2:.3f} "
          f"speedup_2thread_min={su:.3f} us_ratio_maxN_minN={flat:.3f} reference={src}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
