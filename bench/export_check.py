#!/usr/bin/env python3
"""Is the LIGGGHTS export right?  Run the exported decks and kgsim's virtual tests side by side.

    python3 bench/export_check.py                                  # the test fixture's calibration
    python3 bench/export_check.py --calibration out/calibration.json --tilts 0 15 30
    python3 bench/export_check.py --models      # + kgsim alone with other rolling models

For the calibration given, ``kg export --to liggghts`` writes the decks into a temporary folder;
then

* bounce: the steel bounce from 350 mm at each release tilt (long axis ``tilt`` deg from the
  horizontal, kgsim's ``BounceConfig(orientation=(tilt, 0))``), in LIGGGHTS (``bounce.in``) and
  in kgsim (``run_bounce``); both trajectories go through the lab's one analysis
  (``kgsim.experiments.bounce.lab_analysis``): rebound height H1 and e = sqrt(H1/H0).
  Target: LIGGGHTS's H1 within 3 % of kgsim's at every tilt.
* slope: the pinned pair on the tilting plate (``slope.in``), quick protocol
  (``config_for("slope", quick=True)``: from 3 deg below atan(mu) at 3 deg/s), the same
  placement as kgsim's seeded ``run_slope`` (yaw and position drawn from the seed as it does);
  onset of sliding by ``kgsim.experiments._series.onset_of_sliding``.  Target: within 0.5 deg.

``--models`` adds kgsim runs of the same bounces with rolling friction ``none`` and ``epsd``:
how much the rolling-friction model moves the result (docs/export.md).

``--yade`` adds the exported Yade script (``kg export --to yade``, ``yade -n -x kgcal_yade.py
bounce TILT OUT DT``) at the same tilts and step, through the same lab analysis, beside kgsim
with the calibration's rolling model and with rolling friction ``none`` (Yade's Hertz-Mindlin
law has none). ``--no-liggghts`` leaves the LIGGGHTS part out.

Needs ``liggghts`` on PATH (Debian: ``apt-get install -y liggghts``) and, for ``--yade``,
``yade`` (Debian: ``apt-get install -y yade``); a part whose program is missing says so and is
left out, and with nothing left the script exits 0.  The last line is the figure: the worst
relative difference of H1, the slope onset difference (and with ``--yade`` Yade's worst H1
difference from kgsim without rolling friction), and the CPU seconds other processes used
meanwhile (kgsim.sysload).
"""
from __future__ import annotations

import argparse
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from kgsim.sysload import busy_cpu_s  # noqa: E402

FIXTURE = ROOT / "tests" / "pipelines" / "export" / "calibration.json"


def run_liggghts(deck: str, folder: Path, variables: dict) -> float:
    """Run one deck in ``folder``; returns LIGGGHTS's wall seconds."""
    cmd = ["liggghts", "-in", deck]
    for k, v in variables.items():
        cmd += ["-var", k, str(v)]
    if shutil.which("stdbuf"):
        cmd = ["stdbuf", "-o0"] + cmd       # keep the error message when LIGGGHTS aborts
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=folder, capture_output=True, text=True)
    if p.returncode != 0 or "ERROR" in p.stdout:
        err = [ln for ln in p.stdout.splitlines() if "ERROR" in ln]
        raise SystemExit(f"liggghts {deck} {variables} failed: {err or p.stderr[-2000:]}")
    return time.perf_counter() - t0


def body_series(path: Path):
    """(t, x, y, z, axis angle in the x-z plane [deg], quaternions) of a deck's output."""
    import numpy as np
    from kgsim.experiments._rot import quat_rotate
    d = np.loadtxt(path)
    d = d[d[:, 3] > -1e19]              # -1e20: no body (lost)
    ax = np.array([quat_rotate(q, [1.0, 0.0, 0.0]) for q in d[:, 4:8]])
    ang = np.degrees(np.arctan2(ax[:, 2], ax[:, 0]))
    return d[:, 0], d[:, 1], d[:, 2], d[:, 3], ang


def bounce_pair(folder: Path, params, tilt: float, models: bool,
                dt_fraction: float | None = None) -> dict:
    from kgsim.experiments.bounce import BounceConfig, lab_analysis, run_bounce
    from pipelines.export.facts import bench_dt
    frac = BounceConfig().dt_fraction if dt_fraction is None else dt_fraction
    dt = bench_dt("bounce") * frac / BounceConfig().dt_fraction
    wall = run_liggghts("bounce.in", folder, {"TILT": int(tilt), "OUT": f"b{int(tilt)}.dat",
                                              "DT": repr(dt)})
    t, x, _, z, ang = body_series(folder / f"b{int(tilt)}.dat")
    lig = lab_analysis(t, x, z, ang)
    if "error" in lig:
        raise SystemExit(f"LIGGGHTS bounce at tilt {tilt}: {lig['error']}")
    cfg = BounceConfig(H0_mm=350.0, orientation=(float(tilt), 0.0), dt_fraction=frac)
    t0 = time.perf_counter()
    rec = run_bounce(cfg, params)
    kw = time.perf_counter() - t0
    if not rec:
        raise SystemExit(f"kgsim bounce at tilt {tilt}: {rec.message}")
    out = {"tilt": tilt, "lig_H1": lig["H1_mm"], "lig_e": lig["e"], "lig_H0": lig["H0_mm"],
           "kg_H1": rec.H1_mm, "kg_e": rec.e, "kg_H0": rec.H0_mm, "lig_s": wall, "kg_s": kw,
           "dt": rec.provenance["engine"]["dt_s"]}
    out["rel"] = (out["lig_H1"] - out["kg_H1"]) / out["kg_H1"]
    if models:
        for m in ("none", "epsd"):
            r = run_bounce(cfg, params.replace(rolling_model=m))
            out[f"kg_H1_{m}"] = r.H1_mm if r else float("nan")
    return out


def slope_pair(folder: Path, params, seed: int, models: bool = False) -> dict:
    import numpy as np
    from kgsim.experiments import config_for, run_slope
    from kgsim.experiments._series import onset_of_sliding
    from kgsim.experiments.slope import ORIENTATIONS
    cfg = config_for("slope", {}, quick=True, params=params)
    t0 = time.perf_counter()
    rec = run_slope(cfg, params, seed=seed)
    kw = time.perf_counter() - t0
    if not rec:
        raise SystemExit(f"kgsim slope: {rec.message}")
    # the placement kgsim's run_slope draws from its seed, in the same order
    rng = np.random.default_rng(seed)
    yaw = ORIENTATIONS[cfg.orientation] + rng.normal(0, 2.0)
    xp, yp = rng.uniform(-0.01, 0.01), 0.15 + rng.uniform(-0.01, 0.01)
    end = rec.angle_deg + 1.5            # far enough past the onset for the slip threshold
    v = {"START": cfg.start_deg, "RATE": cfg.tilt_rate_deg_s, "MAX": end,
         "SETTLE": cfg.settle_s, "YAW": yaw, "XP": xp, "YP": yp, "OUT": "slope_check.dat"}
    wall = run_liggghts("slope.in", folder, v)
    t, _, y, z, _ = body_series(folder / "slope_check.dat")
    from pipelines.export.facts import bench_dt
    dt = bench_dt("slope")
    t_tilt = round(cfg.settle_s / dt) * dt           # the deck's first tilting step
    ang = cfg.start_deg + cfg.tilt_rate_deg_s * np.maximum(t - t_tilt, 0.0)
    a = np.radians(ang)
    y_plate = y * np.cos(a) + z * np.sin(a)          # rotate back about the hinge (x axis)
    ref = y_plate[t <= t_tilt][-1]
    slip = (ref - y_plate) * 1000.0
    on = onset_of_sliding(t, ang, slip, cfg.slip_threshold_mm)
    if not on:
        raise SystemExit(f"LIGGGHTS slope: {on.message}")
    none = float("nan")
    if models:
        r = run_slope(cfg, params.replace(rolling_model="none"), seed=seed)
        none = float(r.angle_deg) if r else float("nan")
    return {"lig": float(on[1]), "kg": float(rec.angle_deg), "u": float(rec.angle_deg_u),
            "kg_none": none,
            "lig_s": wall, "kg_s": kw, "start": cfg.start_deg, "rate": cfg.tilt_rate_deg_s}


def run_yade(script: Path, args: list) -> float:
    """``yade -n -x script args...`` in the script's folder; returns its wall seconds."""
    cmd = ["yade", "-n", "-x", script.name] + [str(a) for a in args]
    t0 = time.perf_counter()
    p = subprocess.run(cmd, cwd=script.parent, capture_output=True, text=True,
                       env=dict(os.environ, OMP_NUM_THREADS="1"))
    if p.returncode != 0 or "Traceback" in p.stdout + p.stderr:
        raise SystemExit(f"yade {script.name} {args} failed (rc {p.returncode}): "
                         f"{(p.stdout + p.stderr)[-2000:]}")
    return time.perf_counter() - t0


def yade_rows(cs, params, tilts, folder: Path, rows=None) -> list[dict]:
    """The exported Yade bounce at each tilt and kgsim's (its rolling model and ``none``)."""
    from kgsim.experiments.bounce import BounceConfig, lab_analysis, run_bounce
    from pipelines.export import export
    from pipelines.export.facts import bench_dt
    sub = folder / "yade"
    script = export(cs, "yade", sub)[0]
    dt = bench_dt("bounce")
    known = {r["tilt"]: r for r in rows or []}
    out = []
    for tilt in tilts:
        tag = sub / f"yade_b{int(tilt)}.dat"
        wall = run_yade(script, ["bounce", repr(float(tilt)), tag.name, repr(dt)])
        t, x, _, z, ang = body_series(tag)
        y = lab_analysis(t, x, z, ang)
        if "error" in y:
            raise SystemExit(f"Yade bounce at tilt {tilt}: {y['error']}")
        cfg = BounceConfig(H0_mm=350.0, orientation=(float(tilt), 0.0))
        kg = known.get(tilt, {}).get("kg_H1")
        if kg is None:
            rec = run_bounce(cfg, params)
            if not rec:
                raise SystemExit(f"kgsim bounce at tilt {tilt}: {rec.message}")
            kg = rec.H1_mm
        kn = known.get(tilt, {}).get("kg_H1_none")
        if kn is None:
            rec = run_bounce(cfg, params.replace(rolling_model="none"))
            if not rec:
                raise SystemExit(f"kgsim bounce (rolling none) at tilt {tilt}: {rec.message}")
            kn = rec.H1_mm
        out.append({"tilt": tilt, "yade_H1": y["H1_mm"], "yade_e": y["e"], "kg_H1": kg,
                    "kg_H1_none": kn, "rel": (y["H1_mm"] - kg) / kg,
                    "rel_none": (y["H1_mm"] - kn) / kn, "yade_s": wall})
    return out


def yade_smoke(folder: Path) -> str:
    """The exported Yade stacking bench, 20 stalks for 0.01 s: it runs (no comparison)."""
    import re
    script = folder / "yade" / "kgcal_yade.py"
    cmd = ["yade", "-n", "-x", script.name, "stacking", "20", "0.01"]
    p = subprocess.run(cmd, cwd=script.parent, capture_output=True, text=True,
                       env=dict(os.environ, OMP_NUM_THREADS="1"))
    m = re.search(r"stacking: (\d+) stalks, (\S+) s simulated \((\d+) steps\)", p.stdout)
    if p.returncode != 0 or m is None:
        raise SystemExit(f"yade stacking failed (rc {p.returncode}): {(p.stdout + p.stderr)[-2000:]}")
    return f"kgcal_yade.py stacking 20 0.01: {m[1]} stalks, {m[3]} steps ({m[2]} s)"


def smoke(folder: Path) -> list[str]:
    """The stacking and throwing decks, a few hundred steps each with few stalks: they run."""
    import re
    out = []
    for deck, v in (("pile.in", {"N": 20, "FILL": 0.002, "RUN": 0.002}),
                    ("throw.in", {"N": 4, "RUN": 0.002})):
        run_liggghts(deck, folder, v)
        log = (folder / "log.liggghts").read_text()
        loops = re.findall(r"Loop time of \S+ on \d+ procs for (\d+) steps with (\d+) atoms", log)
        out.append(f"{deck} {v}: ran {sum(int(a) for a, _ in loops)} steps, "
                   f"{loops[-1][1]} spheres at the end")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--calibration", default=str(FIXTURE))
    ap.add_argument("--tilts", type=float, nargs="+", default=[0.0, 15.0, 30.0])
    ap.add_argument("--seed", type=int, default=0, help="seed of the slope placement")
    ap.add_argument("--models", action="store_true",
                    help="also kgsim with rolling friction none and epsd")
    ap.add_argument("--dt-fraction", type=float, default=None,
                    help="bounce time step as a fraction of the Rayleigh time, in both codes "
                         "(default: kgsim's BounceConfig.dt_fraction, 0.02)")
    ap.add_argument("--yade", action="store_true",
                    help="also the exported Yade script's bounces (needs yade)")
    ap.add_argument("--no-liggghts", action="store_true", help="leave the LIGGGHTS part out")
    ap.add_argument("--keep", help="write the decks and outputs here instead of a temp folder")
    a = ap.parse_args(argv)
    do_lig = not a.no_liggghts
    if do_lig and shutil.which("liggghts") is None:
        print("export_check: LIGGGHTS part skipped: 'liggghts' is not installed (Debian: "
              "apt-get install -y liggghts)")
        do_lig = False
    do_yade = a.yade
    if do_yade and shutil.which("yade") is None:
        print("export_check: Yade part skipped: 'yade' is not installed (Debian: apt-get "
              "install -y yade)")
        do_yade = False
    if not (do_lig or do_yade):
        print("export_check: skipped: nothing to run; nothing was compared")
        return 0
    from pipelines.export import export, read_calibration
    from pipelines.export.liggghts import TILTS
    for t in a.tilts:
        if int(t) not in TILTS or t != int(t):
            raise SystemExit(f"tilt {t}: the export has release files for {TILTS} deg")
    cs = read_calibration(a.calibration)
    params = cs.to_params()
    b0, c0 = busy_cpu_s(), os.times()
    folder = Path(a.keep) if a.keep else Path(tempfile.mkdtemp(prefix="kg_export_check_"))
    folder.mkdir(parents=True, exist_ok=True)
    print(f"calibration {a.calibration} (sha256 {cs.sha256[:12]}), rolling {cs.rolling_model}; "
          f"files in {folder}")
    figure = []
    ok = True
    rows = []
    if do_lig:
        ok_lig, rows, fig = liggghts_part(a, cs, params, folder)
        ok = ok and ok_lig
        figure.append(fig)
    if do_yade:
        if a.dt_fraction is not None:
            print("\n(--dt-fraction applies to LIGGGHTS and kgsim only; Yade runs at kgsim's "
                  "default bounce step)")
            rows = []
        yr = yade_rows(cs, params, a.tilts, folder, rows)
        print(f"\nYade (Hertz-Mindlin, no rolling friction) steel bounce from 350 mm, lab "
              f"analysis (H1 mm): beside kgsim with rolling {cs.rolling_model} and with none")
        print(f"{'tilt deg':>8} {'H1 Yade':>9} {'e Yade':>7} {'H1 kgsim':>9} {'diff %':>7} "
              f"{'H1 kgsim none':>14} {'diff %':>7} {'wall s Yade':>11}")
        for r in yr:
            print(f"{r['tilt']:>8g} {r['yade_H1']:>9.3f} {r['yade_e']:>7.4f} {r['kg_H1']:>9.3f} "
                  f"{100 * r['rel']:>+7.2f} {r['kg_H1_none']:>14.3f} "
                  f"{100 * r['rel_none']:>+7.2f} {r['yade_s']:>11.1f}")
        print("  smoke run (it runs; no comparison): " + yade_smoke(folder))
        w = max(yr, key=lambda r: abs(r["rel_none"]))
        figure.append(f"yade_worst_H1_rel_diff_vs_kgsim_none={100 * w['rel_none']:+.2f}% "
                      f"(tilt {w['tilt']:g}; no target: docs/export.md)")
    c1 = os.times()
    own = (c1.user - c0.user + c1.system - c0.system + c1.children_user - c0.children_user
           + c1.children_system - c0.children_system)
    other = max(0.0, busy_cpu_s() - b0 - own)
    print(f"\nexport_check {' '.join(figure)} own_cpu_s={own:.1f} other_cpu_s={other:.1f}")
    return 0 if ok else 1


def liggghts_part(a, cs, params, folder: Path):
    """The LIGGGHTS decks against kgsim: (passed, bounce rows, figure text)."""
    from pipelines.export import export
    export(cs, "liggghts", folder)
    rows = [bounce_pair(folder, params, t, a.models, a.dt_fraction) for t in a.tilts]
    print("\nsteel bounce from 350 mm (lab analysis of the centroid; H1 = rebound height)")
    print(f"{'tilt deg':>8} {'H1 LIGGGHTS mm':>15} {'H1 kgsim mm':>12} {'diff %':>7} "
          f"{'e LIGGGHTS':>10} {'e kgsim':>8} {'dt s':>9} {'wall s lig/kg':>14}")
    for r in rows:
        print(f"{r['tilt']:>8g} {r['lig_H1']:>15.3f} {r['kg_H1']:>12.3f} {100 * r['rel']:>7.3f} "
              f"{r['lig_e']:>10.4f} {r['kg_e']:>8.4f} {r['dt']:>9.3g} "
              f"{r['lig_s']:>6.1f}/{r['kg_s']:<6.1f}")
    if a.models:
        import dataclasses
        from kgsim.experiments.bounce import lab_analysis
        print("\nrolling-friction model changed (H1 mm): kgsim's change vs its cdt, and the "
              "LIGGGHTS export of that model vs kgsim")
        for m in ("none", "epsd"):
            sub = folder / f"rolling_{m}"
            export(dataclasses.replace(cs, rolling_model=m), "liggghts", sub)
            for r in rows:
                tag = f"b{int(r['tilt'])}.dat"
                run_liggghts("bounce.in", sub, {"TILT": int(r["tilt"]), "OUT": tag})
                t, x, _, z, ang = body_series(sub / tag)
                h1 = lab_analysis(t, x, z, ang).get("H1_mm", float("nan"))
                k = r[f"kg_H1_{m}"]
                print(f"  {m:<5} tilt {r['tilt']:>4g}: kgsim {k:8.3f} "
                      f"({100 * (k / r['kg_H1'] - 1):+7.2f} % vs cdt), LIGGGHTS {h1:8.3f} "
                      f"({100 * (h1 / k - 1):+6.2f} % vs kgsim)")
    s = slope_pair(folder, params, a.seed, a.models)
    print(f"\nslope, pinned pair, from {s['start']:.2f} deg at {s['rate']:g} deg/s (seed {a.seed})")
    print(f"  onset LIGGGHTS {s['lig']:.3f} deg, kgsim {s['kg']:.3f} deg (+-{s['u']:.3f} "
          f"sampling), diff {s['lig'] - s['kg']:+.3f} deg; atan(mu) = "
          f"{math.degrees(math.atan(cs.value('stalk_steel_csf'))):.3f} deg; wall s "
          f"{s['lig_s']:.1f}/{s['kg_s']:.1f}")
    if a.models:
        print(f"  kgsim with rolling friction none: {s['kg_none']:.3f} deg "
              f"({s['kg_none'] - s['kg']:+.3f} deg vs {cs.rolling_model})")
    print("\nsmoke runs (the decks run; no comparison):")
    for line in smoke(folder):
        print("  " + line)
    worst = max(abs(r["rel"]) for r in rows)
    ok = worst <= 0.03 and abs(s["lig"] - s["kg"]) <= 0.5
    fig = (f"worst_bounce_H1_rel_diff={100 * worst:.3f}% (target 3 %) "
           f"slope_onset_diff_deg={s['lig'] - s['kg']:+.3f} (target 0.5) "
           f"{'PASS' if ok else 'FAIL'}")
    return ok, rows, fig


if __name__ == "__main__":
    sys.exit(main())
