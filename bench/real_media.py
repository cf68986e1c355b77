"""Real clips measured beside their reference values (issue 13, point 6).

Reads the public clips of ``../shared/realmedia/`` (README there: provenance, licences,
reference values), writes a lab folder in a temporary directory whose runs.csv points at
them (the clips are never copied: their licences differ from the project's), measures it
with ``kgvision.lab.measure_lab`` exactly as ``kg measure`` would, and prints measured
beside reference. Skips with a message (exit 0) where the folder is absent.

    python3 bench/real_media.py                      # ../shared/realmedia next to the checkout
    python3 bench/real_media.py --media /path/to/realmedia --keep /tmp/real_lab

* ping-pong drop (60 fps phone video, hand in view, ruler, no coordinate paper): a bounce run
  with ``grid_mm`` blank, so the scale comes from gravity at the container's frame rate; the
  reference is e of the first bounce read by hand with two parabolas of one curvature, 0.84
  (the author's own mean over drops of 1-2 m is 0.86 +- 0.03).
* ball toss (15 fps, Tracker's example): a throw run at Tracker's calibration (398.709 px per
  m), the outlet at the first hand-tracked point, the landing level at the row of the last
  one; the reference is where the hand-tracked path crosses that row, 1162 mm.
"""
from __future__ import annotations

import argparse
import csv
import os
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT = HERE.parent.parent.parent / "shared" / "realmedia"   # /work/wt/<tree>/.. -> /work

PINGPONG = Path("pingpong_drop") / "pingpongvid2.mov"
BALLTOSS = Path("balltoss") / "BallToss_new_BallToss.mp4"
BALLTOSS_REF = Path("balltoss") / "balltoss_reference_from_trk.csv"
# reference values of the README (realmedia/README.md)
E_REF, E_TOL = 0.84, 0.04
D_REF_MM, D_TOL_PCT = 1162.0, 1.5
TRACKER_PX_PER_M = 398.709


def _find_media(arg: str | None) -> Path | None:
    cands = [Path(arg)] if arg else [DEFAULT, Path("/work/shared/realmedia"),
                                     HERE.parent / ".." / "shared" / "realmedia"]
    for c in cands:
        if (c / PINGPONG).is_file() or (c / BALLTOSS).is_file():
            return c.resolve()
    return None


def write_lab(lab: Path, media: Path) -> list[str]:
    """runs.csv pointing at the clips (relative paths from the lab folder); returns run ids."""
    lab.mkdir(parents=True, exist_ok=True)
    rows = []
    if (media / PINGPONG).is_file():
        rows.append({"run_id": "pingpong", "test": "bounce",
                     "media": os.path.relpath(media / PINGPONG, lab), "surface": "steel",
                     "release_height_mm": "200"})
    if (media / BALLTOSS).is_file() and (media / BALLTOSS_REF).is_file():
        with open(media / BALLTOSS_REF, newline="") as fh:
            ref = list(csv.DictReader(fh))
        first, last = ref[0], ref[-1]
        rows.append({"run_id": "balltoss", "test": "throw",
                     "media": os.path.relpath(media / BALLTOSS, lab), "rpm": "0",
                     "fps": f"{1 / 0.066:.4f}", "mm_per_px": f"{1000 / TRACKER_PX_PER_M:.5f}",
                     "outlet_x_px": first["x_px"], "outlet_y_px": first["y_px"],
                     "floor_y_px": last["y_px"]})
    cols = ["run_id", "test", "media", "surface", "release_height_mm", "rpm", "fps",
            "mm_per_px", "outlet_x_px", "outlet_y_px", "floor_y_px"]
    with open(lab / "runs.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in rows:
            w.writerow({c: r.get(c, "") for c in cols})
    return [r["run_id"] for r in rows]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--media", default=None, help="the realmedia folder (default: ../shared)")
    ap.add_argument("--keep", default=None, help="write the lab and its overlays here")
    args = ap.parse_args(argv)
    media = _find_media(args.media)
    if media is None:
        print("real_media: skipped, no realmedia folder found (expected ../shared/realmedia "
              "with pingpong_drop/ and balltoss/; give --media)")
        return 0
    from kgsim.sysload import busy_cpu_s
    from kgvision.lab import measure_lab
    from kgvision.overlay import write_overlay

    tmp = None
    if args.keep:
        lab = Path(args.keep)
    else:
        tmp = tempfile.TemporaryDirectory(prefix="kg_real_")
        lab = Path(tmp.name)
    ids = write_lab(lab, media)
    ov = lab / "overlays"
    c0, t0 = busy_cpu_s(), time.perf_counter()
    own0 = sum(os.times()[:4])          # this process and its children
    res = measure_lab(lab, on_run=lambda run, rec, det: write_overlay(
        ov / f"{run.run_id}.png", run, rec, det))
    wall = time.perf_counter() - t0
    # what the machine was busy with beyond this process since the start (process_time
    # alone counts this process's imports before it and none of its workers)
    other = max(0.0, busy_cpu_s() - c0 - (sum(os.times()[:4]) - own0))
    recs = {r.run_id: r for r in res.records}
    fails = {f.run_id: f.message for f in res.failures}
    met = total = 0
    print(f"{'clip':10s} {'quantity':14s} {'measured':>10s} {'reference':>10s} {'error':>9s}"
          f" {'target':>8s}  verdict")
    for rid in ids:
        if rid == "pingpong":
            q, ref, tol, unit = "e", E_REF, E_TOL, ""
        else:
            q, ref, tol, unit = "distance_mm", D_REF_MM, D_TOL_PCT, "%"
        total += 1
        if rid in fails:
            print(f"{rid:10s} {q:14s} {'failed':>10s} {ref:10.4g}  {fails[rid]}")
            continue
        r = recs[rid]
        v = getattr(r, q)
        err = abs(v - ref) if unit == "" else 100 * abs(v - ref) / ref
        ok = err <= tol
        met += ok
        print(f"{rid:10s} {q:14s} {v:10.4g} {ref:10.4g} {err:8.3g}{unit or ' '} "
              f"{tol:7.3g}{unit or ' '}  {'met' if ok else 'MISSED'}"
              + (f"  [{';'.join(r.flags)}]" if r.flags else ""))
        if rid == "pingpong":
            print(f"{'':10s} H0 {r.H0_mm:.1f} mm, H1 {r.H1_mm:.1f} mm, scale "
                  f"{r.mm_per_px:.4f} +- {r.mm_per_px_u:.4f} mm/px "
                  f"({r.provenance.get('scale_source', '?')})")
    if args.keep:
        print(f"# lab and overlays in {lab}")
    if tmp is not None:
        tmp.cleanup()
    print(f"real_media: {met}/{total} clips within tolerance, measured in {wall:.1f} s "
          f"(other processes used {other:.1f} CPU s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
