#!/usr/bin/env python3
"""Time kgsim's general engine (``kgsim.Scene``, multi-sphere stalks) against LIGGGHTS 3.8.0
``fix multisphere`` on the clump benchmark, one core each, in one sitting.

    python3 bench/clump_vs_liggghts.py             # the three windows below, two passes
    python3 bench/clump_vs_liggghts.py --quick     # the three windows shorter (0.02, 0.01, 0.01 s), one pass

Windows (simulated time; the part before the window runs untimed in both codes):

| name | bodies | insertion height | window |
|---|---|---|---|
| ``bed200``  | 200 (2,864 spheres)    | 0.15 m | 0.40-0.45 s: the settled bed of the stacking bench's size |
| ``box2000`` | 2,000 (28,645 spheres) | 0.75 m | 0.30-0.32 s: the box in its contact-rich phase |
| ``fall2000``| 2,000                  | 0.75 m | 0.10-0.12 s: the stalks still falling |

Both codes start from the same state: LIGGGHTS runs the reference deck of
``../shared/bench/liggghts/clumps`` (its README), which inserts kgsim's own Factory bodies
(same templates, masses, inertias, seed, positions and orientations) and uses kgsim's time step
and skin; kgsim runs ``bench/clump_settle.py``'s scene. Each run is its own process, one core
(``NUMBA_NUM_THREADS=1``, LIGGGHTS 1 process), alternated kgsim, LIGGGHTS, kgsim, ... For each
window the script prints both codes' us per sphere-step (wall, and the process's own CPU),
the window's CPU used by other processes (``/proc/stat``: a large value means a disturbed
sitting), and at the window's end the mean body height and the sphere-sphere contact count of
both (the codes agree until the first collisions and then diverge as collisions do, so these
agree only statistically; the README's settled bed: within 1.5 % and 11 %).

Speed = LIGGGHTS time / kgsim time per sphere-step (> 1: kgsim faster), from the mean over the
passes; the wall ratio counts on a quiet machine, the CPU ratio shows what a busy one hides.
Last line: ``clump_vs_liggghts bed200=<wall speed> box2000=... fall2000=... (cpu ...)
other_cpu_s=<total>``. Without LIGGGHTS (``liggghts`` not on PATH: ``apt-get install -y
liggghts``) or without the reference decks, it says so and exits 0.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

WINDOWS = {  # name: (bodies, height, pre_time, sim_time)
    "bed200": (200, 0.15, 0.4, 0.05),
    "box2000": (2000, 0.75, 0.3, 0.02),
    "fall2000": (2000, 0.75, 0.1, 0.02),
}
# --quick: the three windows, shorter, one pass (about 6 minutes on one quiet core each: the
# untimed fall to 0.3 s of the 2,000-stalk box is most of it)
QUICK = {"bed200": (200, 0.15, 0.4, 0.02), "box2000": (2000, 0.75, 0.3, 0.01), "fall2000": (2000, 0.75, 0.1, 0.01)}


def busy_s() -> float:
    from kgsim.sysload import busy_cpu_s
    return busy_cpu_s()


def clumps_dir(arg: str | None) -> Path | None:
    cands = [Path(arg)] if arg else [ROOT.parent / "shared" / "bench" / "liggghts" / "clumps",
                                     ROOT.parents[1] / "shared" / "bench" / "liggghts" / "clumps"]
    for c in cands:
        if (c / "run_clumps.sh").is_file():
            return c
    return None


def child(bodies: int, height: float, pre_time: float, sim_time: float, seed: int) -> int:
    """The kgsim side, in its own process: clump_settle.py's scene and step accounting
    (2 + round(pre/dt) untimed steps, then round(sim/dt) timed ones), one thread."""
    from kgsim import Scene, paper_materials, paper_templates
    from kgsim.factory import Factory
    from kgsim.geometry import box_planes

    half = 0.15
    sc = Scene(paper_materials(), threads=1)
    for p in box_planes((-half, -half, 0.0), (half, half, 1.0), open_top=True):
        sc.add_wall(p)
    Factory(list(paper_templates().values()), lo=(-half, -half, 0.0), hi=(half, half, height),
            seed=seed).insert(sc, bodies)
    sc.run_steps(2)
    pre = int(round(pre_time / sc.dt))
    if pre > 0:
        sc.run_steps(pre)
    steps = max(1, int(round(sim_time / sc.dt)))
    b0, c0, w0 = busy_s(), time.process_time(), time.perf_counter()
    sc.run_steps(steps)
    wall = time.perf_counter() - w0
    own = time.process_time() - c0
    other = max(0.0, busy_s() - b0 - own)
    ns = sc.n_spheres
    print(f"kgsim_clumps bodies={sc.n_bodies} spheres={ns} steps={steps} wall_s={wall:.4f} "
          f"own_cpu_s={own:.4f} other_cpu_s={other:.3f} us_per_sphere_step={1e6 * wall / (ns * steps):.5f} "
          f"cpu_us_per_sphere_step={1e6 * own / (ns * steps):.5f} contacts_end={sc.n_contacts()} "
          f"zcm_end={float(sc.positions[:, 2].mean()):.6g} ke_end={sc.kinetic_energy(rotation=False):.6g}")
    return 0


def _kv(line: str) -> dict:
    return dict(re.findall(r"(\w+)=([^\s]+)", line))


def run_kgsim(w, seed: int) -> dict:
    env = dict(os.environ, NUMBA_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    b, h, pre, sim = w
    p = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", str(b), str(h), str(pre),
                        str(sim), "--seed", str(seed)], capture_output=True, text=True, env=env, cwd=ROOT)
    if p.returncode != 0:
        raise SystemExit(f"kgsim run failed:\n{p.stderr[-3000:]}")
    kv = _kv([ln for ln in p.stdout.splitlines() if ln.startswith("kgsim_clumps")][-1])
    ns, steps = int(kv["spheres"]), int(kv["steps"])
    return {"us": float(kv["us_per_sphere_step"]), "cpu_us": 1e6 * float(kv["own_cpu_s"]) / (ns * steps),
            "other": float(kv["other_cpu_s"]), "contacts": int(kv["contacts_end"]), "zcm": float(kv["zcm_end"]),
            "spheres": ns, "steps": steps}


def run_liggghts(cdir: Path, w, seed: int, logdir: str) -> dict:
    b, h, pre, sim = w
    env = dict(os.environ, LOGDIR=logdir, HEIGHT=str(h), SEED=str(seed), PYTHON=sys.executable,
               PYTHONPATH=str(ROOT))
    p = subprocess.run(["bash", str(cdir / "run_clumps.sh"), str(b), str(pre), str(sim)],
                       capture_output=True, text=True, env=env)
    if p.returncode != 0:
        raise SystemExit(f"run_clumps.sh failed:\n{p.stdout[-2000:]}\n{p.stderr[-2000:]}")
    lines = p.stdout.strip().splitlines()
    first = _kv([ln for ln in lines if ln.startswith("log=")][-1])
    res = _kv([ln for ln in lines if ln.startswith("liggghts_clumps")][-1])
    ns, steps = int(res["spheres"]), int(res["steps"])
    # own_cpu_s and window_wall_s span the timed run with its setup (~0.1 s, cpu_mark.sh); the
    # CPU of the loop alone is taken as own CPU x Loop time / window wall
    loop_frac = min(1.0, float(res["wall_s"]) / max(float(res["window_wall_s"]), 1e-9))
    return {"us": float(res["us_per_sphere_step"]),
            "cpu_us": 1e6 * float(res["own_cpu_s"]) * loop_frac / (ns * steps),
            "other": float(res["other_cpu_s"]), "contacts": int(first["contacts_end"]),
            "zcm": float(first["zcm_end"]), "spheres": ns, "steps": steps}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="the three windows shorter (bed200 0.02 s, box2000 and fall2000 0.01 s), one pass")
    ap.add_argument("--passes", type=int, default=None, help="alternations per window (default 2, quick 1)")
    ap.add_argument("--windows", nargs="+", choices=list(WINDOWS), default=None)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--clumps-dir", default=None, help="the LIGGGHTS clump decks (default ../shared/bench/liggghts/clumps)")
    ap.add_argument("--child", nargs=4, type=float, metavar=("BODIES", "HEIGHT", "PRE", "SIM"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        b, h, pre, sim = args.child
        return child(int(b), h, pre, sim, args.seed)

    import shutil
    cdir = clumps_dir(args.clumps_dir)
    if cdir is None:
        print("clump_vs_liggghts: the LIGGGHTS clump decks (../shared/bench/liggghts/clumps) are not "
              "here; nothing to compare (pass --clumps-dir)")
        return 0
    if shutil.which("liggghts") is None:
        print("clump_vs_liggghts: no 'liggghts' on PATH (apt-get install -y liggghts); nothing to compare")
        return 0
    table = QUICK if args.quick else WINDOWS
    names = args.windows or list(table)
    passes = args.passes or (1 if args.quick else 2)
    print(f"# kgsim general engine vs LIGGGHTS 3.8.0 multisphere, one core each, {passes} pass(es), "
          f"alternated; us per sphere-step (wall / own CPU); other = CPU other processes used in the window")
    print(f"# {'window':9s} {'pass':>4s} {'code':9s} {'wall us':>8s} {'cpu us':>8s} {'other s':>8s} "
          f"{'contacts':>8s} {'mean z m':>10s}")
    out, other_total = {}, 0.0
    with tempfile.TemporaryDirectory() as logdir:
        for n in names:
            w = table.get(n, WINDOWS[n])
            runs = {"kgsim": [], "liggghts": []}
            for k in range(passes):
                for code in ("kgsim", "liggghts"):
                    r = run_kgsim(w, args.seed) if code == "kgsim" else run_liggghts(cdir, w, args.seed, logdir)
                    runs[code].append(r)
                    other_total += r["other"]
                    print(f"  {n:9s} {k + 1:4d} {code:9s} {r['us']:8.4f} {r['cpu_us']:8.4f} {r['other']:8.2f} "
                          f"{r['contacts']:8d} {r['zcm']:10.6f}", flush=True)
            mean = {c: {q: sum(r[q] for r in v) / len(v) for q in ("us", "cpu_us", "contacts", "zcm")}
                    for c, v in runs.items()}
            sp = mean["liggghts"]["us"] / mean["kgsim"]["us"]
            spc = mean["liggghts"]["cpu_us"] / mean["kgsim"]["cpu_us"]
            dz = mean["kgsim"]["zcm"] / mean["liggghts"]["zcm"] - 1.0
            dc = (mean["kgsim"]["contacts"] / mean["liggghts"]["contacts"] - 1.0
                  if mean["liggghts"]["contacts"] else float("nan"))
            print(f"# {n} (window {w[2]}-{w[2] + w[3]:g} s, {runs['kgsim'][0]['spheres']} spheres): kgsim speed "
                  f"{sp:.2f} x LIGGGHTS (wall), {spc:.2f} x (own CPU); at the end mean body height "
                  f"{100 * dz:+.1f} %, contacts {100 * dc:+.1f} % vs LIGGGHTS")
            out[n] = (sp, spc)
    print("clump_vs_liggghts " + " ".join(f"{n}={v[0]:.3f}" for n, v in out.items()) + " (cpu "
          + " ".join(f"{n}={v[1]:.3f}" for n, v in out.items()) + f") other_cpu_s={other_total:.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
