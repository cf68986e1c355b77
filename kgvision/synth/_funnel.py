"""Video of the stacking test's funnel outlet: the stream of stalks leaving the funnel.

The camera looks at the first ``view_mm`` below the outlet, side on, dark stalks on a light
board. Each stalk leaves the outlet at its exit time with ``exit_speed_mps`` downward and falls
freely through the view; what the video shows is the outflow in time, which
``kgvision.measure.funnel`` turns back into the funnel's emptying time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

G = 9.80665


@dataclass(frozen=True)
class FunnelCamera:
    width_px: int = 160
    height_px: int = 100
    mm_per_px: float = 0.5
    fps: float = 250.0
    outlet_mm: float = 60.0            # outlet width (stalks leave anywhere across it)
    exit_speed_mps: float = 0.2
    noise_sigma: float = 2.0           # grey levels
    lead_s: float = 0.2                # recording before the gate opens
    tail_s: float = 0.5                # recording after the last stalk has left the view


def exit_times(t_s, fraction_out, n_stalks: int) -> np.ndarray:
    """Each stalk's exit time from the fraction of stalks below the outlet over time
    (stalk ``i`` leaves when the fraction passes ``(i + 0.5) / n``); stalks that never leave
    are left out."""
    t = np.asarray(t_s, float)
    f = np.maximum.accumulate(np.asarray(fraction_out, float))
    q = (np.arange(n_stalks) + 0.5) / n_stalks
    q = q[q <= f[-1]]
    return np.interp(q, f, t)


def render_funnel_video(exits_s, cam: FunnelCamera, rng) -> list:
    """The frames (uint8 grey), t = 0 at the gate's opening, ``cam.lead_s`` before it."""
    exits = np.sort(np.asarray(exits_s, float))
    L, D = 24.0 / cam.mm_per_px, 18.0 / cam.mm_per_px
    xs = rng.uniform(-0.5, 0.5, len(exits)) * cam.outlet_mm / cam.mm_per_px + cam.width_px / 2
    angs = rng.uniform(0, 180, len(exits))
    # leaves the view once its top passes the bottom: fall of the view plus a stalk length
    h_mm = cam.height_px * cam.mm_per_px + 24.0
    v0 = cam.exit_speed_mps
    dwell = (-v0 + math.sqrt(v0 * v0 + 2 * G * h_mm / 1000.0)) / G
    t_end = (exits[-1] if len(exits) else 0.0) + dwell + cam.tail_s
    n = int(math.ceil((t_end + cam.lead_s) * cam.fps))
    frames = []
    for k in range(n):
        t = k / cam.fps - cam.lead_s
        img = np.full((cam.height_px, cam.width_px), 200.0, np.float32)
        tau = t - exits
        live = np.flatnonzero((tau >= 0) & (tau <= dwell))
        for i in live:
            y_mm = (v0 * tau[i] + 0.5 * G * tau[i] ** 2) * 1000.0
            cy = y_mm / cam.mm_per_px - L / 2          # the stalk's top leaves the outlet first
            box = cv2.boxPoints(((float(xs[i]), float(cy)), (float(L), float(D)), float(angs[i])))
            cv2.fillConvexPoly(img, box.astype(np.int32), 60.0, cv2.LINE_AA)
        img += rng.normal(0, cam.noise_sigma, img.shape).astype(np.float32)
        frames.append(np.clip(img, 0, 255).astype(np.uint8))
    return frames


def write_video(path, frames, fps: float) -> None:
    """MJPG AVI (what every OpenCV reads)."""
    h, w = frames[0].shape[:2]
    vw = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, (w, h), isColor=True)
    for f in frames:
        vw.write(cv2.cvtColor(f, cv2.COLOR_GRAY2BGR))
    vw.release()
