"""Accuracy of kgvision against the truth of synthetic labs (issue 2 acceptance).

Renders seeded trials of every test with ``kgvision.synth`` (random conditions around the
paper's, random camera placement and nuisances), measures the folder with
``kgvision.lab.measure_lab`` exactly as ``kg measure`` would, and compares with truth.csv.
Prints one table of median / worst absolute errors against the targets; the last line is the
summary. A run that fails to measure counts as a miss of its test's targets.

    python3 bench/vision_accuracy.py                   # 20 trials per test
    python3 bench/vision_accuracy.py --trials 5 --tests pile,throw --keep /tmp/acc
    python3 bench/vision_accuracy.py --realistic --seeds 3   # kgvision.synth.realistic

``--realistic`` renders bounce trials with the realistic renderer instead (perspective camera,
lens distortion, shading and shadow, hand or tweezers at release, the release cut by the top
of the view, paper with 1/10/50 mm lines, rolling shutter, H.264 or MJPG, a 12-bit cine), for
each camera set-up of ``kgvision.synth.realistic.SETUPS`` and several seeds, measures each
run as ``kg measure`` does and prints, per set-up, what was measured or refused (with the
reason) and the median and worst errors of e, H1 and the scale. Targets (issue 13): e within
0.03 at 30 fps and 0.015 at 400 fps or more, H1 within 1.5 mm at 400 fps or more.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from kgvision import synth

# (test, quantity, error kind, target median, target worst); errors are absolute, in the
# quantity's unit, or relative in % for kind "rel"
TARGETS = [
    ("bounce", "H1_mm", "abs", 0.5, 1.5),
    ("bounce", "e", "abs", 0.005, 0.015),
    ("pile", "angle_deg", "abs", 0.3, 1.0),
    ("throw", "distance_mm", "rel", 0.5, 1.5),
    ("slope", "angle_deg", "abs", 0.2, 0.5),
]
# reported for information, no target
EXTRA = [
    ("bounce", "H0_mm", "abs"),
    ("pile", "angle_left_deg", "abs"),
    ("pile", "angle_right_deg", "abs"),
    ("throw", "launch_speed_mps", "rel"),
    ("throw", "launch_angle_deg", "abs"),
    ("slope", "mu", "abs"),
]


def trial_runs(tests, n: int, seed: int) -> list:
    """``n`` seeded trials per test, conditions drawn around the paper's values; each test
    draws from its own stream, so a subset of tests gives the same trials."""
    streams = {t: np.random.default_rng([seed, 11, k])
               for k, t in enumerate(("bounce", "pile", "throw", "slope"))}
    runs = []
    for i in range(n):
        if "bounce" in tests:
            rng = streams["bounce"]
            surface = ("steel", "stalk")[i % 2]
            h = (300, 350, 400)[i % 3]
            runs.append(synth.BounceRun(
                f"bounce_{i:02d}", surface=surface, release_height_mm=h,
                H0_mm=float(h + rng.normal(0, 3)),
                e=float(synth._lab.PAPER_BOUNCE_E[surface][h] + rng.normal(0, 0.02)),
                shape=synth.random_shape(rng), media="avi"))
        if "pile" in tests:
            rng = streams["pile"]
            runs.append(synth.PileRun(f"pile_{i:02d}",
                                      angle_left_deg=float(rng.uniform(22, 30)),
                                      angle_right_deg=float(rng.uniform(22, 30))))
        if "throw" in tests:
            rng = streams["throw"]
            rpm = (400, 500, 600, 700)[i % 4]
            runs.append(synth.ThrowRun(
                f"throw_{i:02d}", rpm=rpm, distance_mm=float(rng.uniform(600, 1400)),
                launch_angle_deg=float(rng.uniform(6, 18)), shape=synth.random_shape(rng),
                media="photo" if i % 4 == 3 else "avi"))
        if "slope" in tests:
            rng = streams["slope"]
            o = ("transverse", "longitudinal", "oblique")[i % 3]
            ang = float(rng.normal(22.4, 1.0))
            runs.append(synth.SlopeRun(
                f"slope_{i:02d}", orientation=o, mu=math.tan(math.radians(ang)), video=True,
                shape=synth.random_shape(rng), media="avi"))
    return runs


def errors(meas: pd.DataFrame, truth: pd.DataFrame, test: str, q: str, kind: str):
    # a runs.csv condition may share a measured value's name (slope angle_deg): the measured
    # value is the later column
    meas = meas.loc[:, ~meas.columns.duplicated(keep="last")]
    t = truth[truth.run_id.str.startswith(test + "_")].set_index("run_id")[q].dropna()
    m = meas.set_index("run_id")[q] if q in meas.columns else pd.Series(dtype=float)
    m = pd.to_numeric(m.reindex(t.index), errors="coerce")
    err = (m - t).abs()
    if kind == "rel":
        err = 100 * err / t.abs()
    return err


INFO_FLAGS = ("release_extrapolated", "apex_extrapolated", "parallax_corrected",
              "grid_family_from_gravity", "scale_from_gravity")


def _e_target(fps: float) -> float:
    return 0.015 if fps >= 400 else 0.03


def realistic_main(args) -> int:
    """The realistic renderer's table (module docstring)."""
    from kgsim.sysload import busy_cpu_s
    from kgvision.errors import UserError
    from kgvision.io import read_manifest
    from kgvision.lab import measure_run
    from kgvision.synth import realistic as RS

    setups = args.setups.split(",") if args.setups else list(RS.SETUPS)
    cpu0, own0, t0 = busy_cpu_s(), time.process_time(), time.perf_counter()
    tmp = None
    if args.keep:
        lab = Path(args.keep)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="kg_real_")
        lab = Path(tmp.name)
    trials = [RS.setup_trial(name, f"{name}_s{k}", np.random.default_rng([args.seed, 13, i, k]))
              for i, name in enumerate(setups) for k in range(args.seeds)]
    piles = [RS.pile_trial(f"pile_s{k}", np.random.default_rng([args.seed, 17, k]))
             for k in range(args.piles)]
    if args.paper_lines:
        keep = {float(v) for v in args.paper_lines.split(",")}
        lines = tuple(L for L in RS.PAPER_LINES if L[0] in keep)
        trials = [replace(t, scene=replace(t.scene, paper_lines=lines)) for t in trials]
    if not (args.reuse and (lab / "truth.csv").exists()):
        RS.write_realistic_lab(lab, trials + piles, seed=args.seed)
    truth = pd.read_csv(lab / "truth.csv").set_index("run_id")
    t1 = time.perf_counter()
    rows = []
    pile_rows = []
    for run in read_manifest(lab):
        tr = truth.loc[run.run_id]
        try:
            rec, _ = measure_run(run)
        except UserError as exc:          # the media refused as a whole (corrupt, unreadable)
            rec = exc
        if run.test == "pile":
            row = {"run_id": run.run_id, "left_true": tr.angle_left_deg,
                   "right_true": tr.angle_right_deg}
            if isinstance(rec, Exception) or not rec:
                row.update(status="refused", reason=str(getattr(rec, "message", rec)))
            else:
                row.update(status="flagged" if rec.flags else "measured",
                           reason=";".join(rec.flags),
                           dleft=abs(rec.angle_left_deg - tr.angle_left_deg),
                           dright=abs(rec.angle_right_deg - tr.angle_right_deg),
                           dmean=abs(rec.angle_deg - tr.angle_deg))
            pile_rows.append(row)
            continue
        setup = run.run_id.rsplit("_s", 1)[0]
        row = {"setup": setup, "run_id": run.run_id, "fps": tr.fps, "codec": tr.codec,
               "e_true": tr.e, "H1_true": tr.H1_mm, "mmpx_true": tr.mm_per_px}
        if isinstance(rec, Exception) or not rec:
            row.update(status="refused", reason=str(getattr(rec, "message", rec)))
        else:
            fl = tuple(getattr(rec, "flags", ()) or ())
            flags = ";".join(fl)
            # flags that say how a value was got (extrapolated over a few frames, a
            # parallax correction, the scale's source) leave it a measurement; the others
            # mark it doubtful or not measurable (docs/lab_format.md)
            doubtful = [f for f in fl if f not in INFO_FLAGS]
            row.update(status="flagged" if doubtful else "measured", reason=flags,
                       de=abs(rec.e - tr.e), dH1=abs(rec.H1_mm - tr.H1_mm),
                       dscale=100 * abs(rec.mm_per_px - tr.mm_per_px) / tr.mm_per_px)
        rows.append(row)
    t2 = time.perf_counter()
    df = pd.DataFrame(rows)
    for c in ("de", "dH1", "dscale"):
        if c not in df.columns:
            df[c] = np.nan
    print(f"# realistic renderer: {len(trials)} bounce runs ({len(setups)} set-ups x "
          f"{args.seeds} seeds) rendered in {t1 - t0:.0f} s, measured in {t2 - t1:.0f} s")
    for r in df.itertuples():
        what = (f"|de| {r.de:.4f}  |dH1| {r.dH1:.2f} mm  scale {r.dscale:.2f} %"
                if r.status != "refused" else "")
        print(f"#   {r.run_id:28s} {r.fps:6.0f} fps {r.codec:6s} e_true {r.e_true:.3f}  "
              f"{r.status:8s} {what} {r.reason}")
    table = []
    ok_e = 0
    for setup, g in df.groupby("setup", sort=False):
        w = g[g.status != "refused"]
        ok = w[w.de <= w.fps.map(_e_target)]
        ok_e += len(ok)
        table.append({"setup": setup, "fps": int(g.fps.iloc[0]), "n": len(g),
                      "measured": int((g.status == "measured").sum()),
                      "flagged": int((g.status == "flagged").sum()),
                      "refused": int((g.status == "refused").sum()),
                      "e med": w.de.median(), "e worst": w.de.max(),
                      "H1 med mm": w.dH1.median(), "H1 worst mm": w.dH1.max(),
                      "scale med %": w.dscale.median(), "scale worst %": w.dscale.max(),
                      "e in target": f"{len(ok)}/{len(g)}",
                      "H1 in 1.5 mm": (f"{int((w.dH1 <= 1.5).sum())}/{len(g)}"
                                       if g.fps.iloc[0] >= 400 else "-")})
    with pd.option_context("display.width", 160, "display.max_columns", 20):
        print(pd.DataFrame(table).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    n_pile_ok = 0
    if pile_rows:
        pdf = pd.DataFrame(pile_rows)
        for c in ("dleft", "dright", "dmean"):
            if c not in pdf.columns:
                pdf[c] = np.nan
        for r in pdf.itertuples():
            what = (f"|dleft| {r.dleft:.2f}  |dright| {r.dright:.2f}  |dmean| {r.dmean:.2f} deg"
                    if r.status != "refused" else "")
            print(f"#   {r.run_id:28s} left {r.left_true:.2f} right {r.right_true:.2f} deg  "
                  f"{r.status:8s} {what} {r.reason}")
        w = pdf[pdf.status != "refused"]
        n_pile_ok = int((w.dmean <= 1.0).sum())
        print(pd.DataFrame([{
            "test": "pile photo", "n": len(pdf),
            "measured": int((pdf.status == "measured").sum()),
            "flagged": int((pdf.status == "flagged").sum()),
            "refused": int((pdf.status == "refused").sum()),
            "angle med deg": w.dmean.median(), "angle worst deg": w.dmean.max(),
            "flank worst deg": np.nanmax([w.dleft.max(), w.dright.max()]) if len(w) else np.nan,
            "in 1 deg": f"{n_pile_ok}/{len(pdf)}"}]).to_string(
                index=False, float_format=lambda v: f"{v:.4g}"))
    if args.save:
        df.to_csv(args.save, index=False)
    if tmp is not None:
        tmp.cleanup()
    other = busy_cpu_s() - cpu0 - (time.process_time() - own0)
    print(f"vision_accuracy --realistic: e within target in {ok_e}/{len(df)} runs "
          f"({int((df.status == 'refused').sum())} refused, "
          f"{int((df.status == 'flagged').sum())} flagged) over {len(setups)} set-ups x "
          f"{args.seeds} seeds; pile angle within 1 deg in {n_pile_ok}/{len(piles)} photos; "
          f"other processes used {other:.0f} CPU s in "
          f"{time.perf_counter() - t0:.0f} s")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--tests", default="bounce,pile,throw,slope")
    ap.add_argument("--keep", default=None, help="write the lab here and keep it")
    ap.add_argument("--save", default=None, help="write measured and true values to this CSV")
    ap.add_argument("--reuse", action="store_true",
                    help="with --keep: measure the lab already there instead of rendering")
    ap.add_argument("--realistic", action="store_true",
                    help="bounce runs of the realistic renderer (kgvision.synth.realistic)")
    ap.add_argument("--seeds", type=int, default=3, help="with --realistic: runs per set-up")
    ap.add_argument("--piles", type=int, default=3,
                    help="with --realistic: pile photos of the realistic renderer")
    ap.add_argument("--paper-lines", default=None,
                    help="with --realistic: the paper's line pitches in mm (default 1,10,50; "
                         "1,10 leaves out the bold 50 mm lines)")
    ap.add_argument("--setups", default=None,
                    help="with --realistic: comma-separated set-ups (default: all)")
    args = ap.parse_args(argv)
    if args.realistic:
        return realistic_main(args)
    tests = tuple(args.tests.split(","))
    from kgvision.lab import measure_lab

    tmp = None
    if args.keep:
        lab = Path(args.keep)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="kg_acc_")
        lab = Path(tmp.name)
    t0 = time.perf_counter()
    runs = trial_runs(tests, args.trials, args.seed)
    if args.reuse and args.keep and (lab / "truth.csv").exists():
        truth = pd.read_csv(lab / "truth.csv")
    else:
        truth = synth.write_lab(lab, runs, seed=args.seed)
    t1 = time.perf_counter()
    res = measure_lab(lab, progress=False)
    t2 = time.perf_counter()
    meas = res.table()
    fails = {}
    for f in getattr(res, "failures", []) or []:
        rid = getattr(f, "run_id", None) or str(f).split(":")[0]
        fails[rid] = str(f)
    print(f"# {len(runs)} runs rendered in {t1 - t0:.0f} s, measured in {t2 - t1:.0f} s; "
          f"{len(fails)} failed to measure")
    for rid, msg in sorted(fails.items()):
        print(f"#   failed: {msg}")

    rows = []
    met = total = 0
    for test, q, kind, tmed, tmax in TARGETS + [(a, b, c, None, None) for a, b, c in EXTRA]:
        if test not in tests:
            continue
        err = errors(meas, truth, test, q, kind)
        n = len(err)
        bad = int(err.isna().sum())
        ok = err.dropna()
        med = float(ok.median()) if len(ok) else math.nan
        worst = float(ok.max()) if len(ok) else math.nan
        unit = "%" if kind == "rel" else {"H1_mm": "mm", "H0_mm": "mm", "e": "",
                                          "mu": ""}.get(q, "deg")
        if q.endswith("_mps") and kind == "rel":
            unit = "%"
        verdict = ""
        if tmed is not None:
            total += 1
            good = bad == 0 and med <= tmed and worst <= tmax
            met += good
            verdict = "met" if good else "MISSED"
        rows.append((test, q, unit, n, bad, med, worst,
                     "" if tmed is None else f"{tmed:g} / {tmax:g}", verdict))
    df = pd.DataFrame(rows, columns=["test", "quantity", "unit", "n", "failed", "median",
                                     "worst", "target med / worst", "verdict"])
    with pd.option_context("display.width", 140, "display.max_columns", 20):
        print(df.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    # the worst trials of each target, with the measurement's flags: where to look first
    flags = meas.set_index("run_id")["flags"] if "flags" in meas.columns else None
    for test, q, kind, tmed, tmax in TARGETS:
        if test not in tests:
            continue
        err = errors(meas, truth, test, q, kind).fillna(np.inf).sort_values(ascending=False)
        worst = [f"{rid} {v:.3g}" + (f" [{flags.get(rid, '')}]" if flags is not None and
                                     isinstance(flags.get(rid, ""), str) and flags.get(rid, "")
                                     else "")
                 for rid, v in err.head(3).items() if v > tmed]
        if worst:
            print(f"# worst {test} {q}: " + "; ".join(worst))
    if args.save:
        j = meas.merge(truth, on="run_id", how="left", suffixes=("", "_true"))
        j.to_csv(args.save, index=False)
    if tmp is not None:
        tmp.cleanup()
    print(f"vision_accuracy: {met}/{total} targets met over {args.trials} trials per test "
          f"({', '.join(tests)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
