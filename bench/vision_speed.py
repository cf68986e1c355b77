"""Speed and memory of the bounce pipeline on a 1-megapixel high-speed video, one core.

Renders a synthetic 1000 x 1000 bounce video (coordinate paper, tumbling stalk, noise) in a
temporary folder, then measures, each in a fresh subprocess pinned to one thread:

* the reference: decoding the video alone (cv2.VideoCapture + grey conversion);
* the bounce pipeline (``kgvision.lab.measure_run``: background model from sampled frames,
  grid scale, per-frame tracking in a region of interest, event fits): frames per second,
  and as a ratio to the reference;
* the peak resident memory (ru_maxrss) of the pipeline for 2,000 and 10,000 frames.

Speeds are frames per CPU second of the single thread (best of two runs), i.e. what one
dedicated core delivers; the wall-clock figures are printed too.

Targets (issue 2): at least 300 frames/s, peak memory flat within 10 %.
Usage: python3 bench/vision_speed.py [--frames-fast 2000] [--frames-long 10000]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ONE_CORE = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "NUMEXPR_NUM_THREADS": "1", "OPENCV_FOR_THREADS_NUM": "1"}
SIZE = 1000           # 1000 x 1000 = 1 megapixel
FPS = 1000.0


def render(path: Path, n: int, seed: int = 0) -> None:
    """A bounce from 300 mm (0.35 mm/px) with e = 0.5, then the stalk rests on the plate."""
    import math

    import cv2
    import numpy as np

    rng = np.random.default_rng(seed)
    s = 0.35
    g = 9.81e3 / s
    yy, xx = np.mgrid[0:SIZE, 0:SIZE].astype(np.float32)
    pitch = 10.0 / s
    th = math.radians(1.3)
    u, v = xx * math.cos(th) + yy * math.sin(th), -xx * math.sin(th) + yy * math.cos(th)
    du = np.abs(((u / pitch) + 0.5) % 1 - 0.5) * pitch
    dv = np.abs(((v / pitch) + 0.5) % 1 - 0.5) * pitch
    bg = (215 - 70 * np.clip(1.5 - np.minimum(du, dv), 0, 1)) * (0.85 + 0.25 * xx / SIZE)
    y_c = 930.0
    bg[int(y_c + 30):] = 90
    # a few noisy backgrounds, reused: rendering stays cheap next to what is measured
    noisy = [np.clip(bg + rng.normal(0, 2.0, bg.shape), 0, 255).astype(np.uint8)
             for _ in range(8)]
    h0 = 300.0 / s
    t_f = math.sqrt(2 * h0 / g)
    v1 = 0.5 * math.sqrt(2 * g * h0)
    L, T = 24 / s, 16 / s
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), FPS, (SIZE, SIZE), False)
    if not wr.isOpened():
        raise SystemExit("OpenCV cannot write mp4v video here")
    for i in range(n):
        t = i / FPS - 0.02
        if t < 0:
            yc, ph = y_c - h0, 0.2
        elif t < t_f:
            yc, ph = y_c - h0 + 0.5 * g * t * t, 0.2 + 3 * t
        else:
            tt, vv = t - t_f, v1
            while tt > 2 * vv / g and vv > 20:
                tt -= 2 * vv / g
                vv *= 0.5
            yc = y_c - vv * tt + 0.5 * g * tt * tt if vv > 20 else y_c
            ph = 0.2 + 3 * t_f + 4 * min(t - t_f, 0.3)
        img = noisy[i % 8].copy()
        ca, sa = math.cos(ph), math.sin(ph)
        p = np.array([[-L / 2, -T / 2], [L / 2, -T / 2], [L / 2, T / 2], [-L / 2, T / 2]])
        p = p @ np.array([[ca, -sa], [sa, ca]]).T + [SIZE / 2, yc]
        cv2.fillPoly(img, [np.round(p * 16).astype(np.int32)], 60, cv2.LINE_AA, shift=4)
        wr.write(img)
    wr.release()


def _child(mode: str, lab: str) -> None:
    """Runs in a subprocess: one measurement, prints a JSON line."""
    import resource

    import cv2
    cv2.setNumThreads(1)
    from kgvision.io import iter_frames, read_manifest

    runs = read_manifest(lab)
    t0 = time.perf_counter()
    c0 = time.process_time()
    out = {}
    if mode == "decode":
        n = sum(1 for _ in iter_frames(runs[0].media))
        out["frames"] = n
    else:
        from kgvision.lab import measure_run
        rec, _ = measure_run(runs[0])
        out["ok"] = bool(rec)
        out["message"] = "" if rec else rec.message
        out["frames"] = int(rec.provenance["n_frames"]) if rec else 0
        if rec:
            out.update(H0_mm=rec.H0_mm, H1_mm=rec.H1_mm, e=rec.e)
    out["seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0   # one thread: the time of one core
    out["maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps(out))


def _run_child(mode: str, lab: Path) -> dict:
    env = dict(os.environ, **ONE_CORE)
    res = subprocess.run([sys.executable, __file__, "--child", mode, str(lab)], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def _lab(root: Path, n: int) -> Path:
    lab = root / f"lab{n}"
    lab.mkdir()
    render(lab / "drop.mp4", n)
    (lab / "runs.csv").write_text("run_id,test,media,surface,fps,grid_mm,release_height_mm\n"
                                  "drop,bounce,drop.mp4,steel,,10,300\n")
    return lab


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames-fast", type=int, default=2000)
    ap.add_argument("--frames-long", type=int, default=10000)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    a = ap.parse_args()
    if a.child:
        _child(*a.child)
        return
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        t = time.perf_counter()
        short = _lab(root, a.frames_fast)
        long_ = _lab(root, a.frames_long)
        print(f"rendered {a.frames_fast} + {a.frames_long} frames of {SIZE}x{SIZE} "
              f"in {time.perf_counter() - t:.0f} s")
        # best of two, interleaved: the least disturbed run of each on a shared machine
        runs = [(_run_child("decode", short), _run_child("pipeline", short)) for _ in range(2)]
        dec = min((r[0] for r in runs), key=lambda r: r["cpu_seconds"])
        pipe = min((r[1] for r in runs), key=lambda r: r["cpu_seconds"])
        big = _run_child("pipeline", long_)
    if not (pipe["ok"] and big["ok"]):
        raise SystemExit(f"pipeline failed: {pipe.get('message')} / {big.get('message')}")
    # frames per CPU second of the single thread: what one dedicated core delivers, even on
    # a shared machine where the wall clock also counts other processes' time
    fps_dec = dec["frames"] / dec["cpu_seconds"]
    fps = pipe["frames"] / pipe["cpu_seconds"]
    fps_big = big["frames"] / big["cpu_seconds"]
    print(f"wall clock: decode {dec['frames'] / dec['seconds']:.0f} frames/s, pipeline "
          f"{pipe['frames'] / pipe['seconds']:.0f} frames/s (shared machine)")
    print(f"truth H0 300.00 H1 75.00 e 0.5000; measured H0 {pipe['H0_mm']:.2f} "
          f"H1 {pipe['H1_mm']:.2f} e {pipe['e']:.4f}")
    print(f"decode only (reference): {fps_dec:.0f} frames per CPU second")
    print(f"bounce pipeline, {pipe['frames']} frames: {fps:.0f} frames/s "
          f"({fps / fps_dec:.2f} x decode); {big['frames']} frames: {fps_big:.0f} frames/s")
    growth = big["maxrss_mb"] / pipe["maxrss_mb"] - 1
    print(f"peak RSS: {pipe['maxrss_mb']:.1f} MB ({pipe['frames']} frames) vs "
          f"{big['maxrss_mb']:.1f} MB ({big['frames']} frames)")
    print(f"vision_speed: {fps:.0f} frames/s on one core at 1 MP (target >= 300, "
          f"{fps / fps_dec:.2f} x decode); peak memory {a.frames_long} vs {a.frames_fast} "
          f"frames {growth * 100:+.1f} % (target within 10 %)")


if __name__ == "__main__":
    main()
