"""Side view of the throwing bench (paper Fig. 11): the stalk leaves the outlet of the
throwing chamber and flies to the landing level; as video frames or as one multi-exposure
(stroboscopic) photo."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _render as R
from ._motion import Motion, StalkShape


@dataclass(frozen=True)
class ThrowCamera:
    """Lab coordinates: origin at the outlet, x right, y up, mm.
    ``col = outlet_x_px + x_mm / mm_per_px``, ``row = outlet_y_px - y_mm / mm_per_px``."""

    width_px: int = 1040
    height_px: int = 520
    mm_per_px: float = 1.6
    outlet_x_px: float = 60.0
    outlet_y_px: float = 170.0
    drop_mm: float = 350.0            # landing level below the outlet
    fps: float = 120.0
    exposure_s: float = 1 / 1000
    strobe_hz: float = 50.0           # multi-exposure photo: flash rate
    noise_sigma: float = 0.015
    light_strength: float = 0.3
    jpeg_quality: int = 88
    blur_samples: int = 5

    @property
    def floor_y_px(self) -> float:
        return self.outlet_y_px + self.drop_mm / self.mm_per_px

    def to_px(self, x_mm, y_mm):
        return (self.outlet_x_px + np.asarray(x_mm) / self.mm_per_px,
                self.outlet_y_px - np.asarray(y_mm) / self.mm_per_px)


def throw_background(cam: ThrowCamera, rng):
    """Dark backdrop cloth, the throwing chamber on the left ending at the outlet, and the
    landing level marked by the edge of a collecting tray."""
    h, w = cam.height_px, cam.width_px
    img = np.empty((h, w, 3), np.float32)
    import cv2
    cloth = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 4) * 0.06
    img[:] = np.array([0.16, 0.15, 0.15], np.float32) * (1 + cloth[..., None])
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    # chamber: a steel housing left of the outlet with the outlet slot
    ch = (np.clip(cam.outlet_x_px - 6 - xx + 0.5, 0, 1)
          * np.clip(yy - (cam.outlet_y_px - 60) + 0.5, 0, 1)
          * np.clip(cam.outlet_y_px + 90 - yy + 0.5, 0, 1))[..., None]
    img = img * (1 - ch) + R.STEEL_BGR * 0.9 * ch
    slot = (np.clip(cam.outlet_x_px - 6 - xx + 0.5, 0, 1) * np.clip(xx - (cam.outlet_x_px - 30), 0, 1)
            * np.clip(14 - np.abs(yy - cam.outlet_y_px), 0, 1))[..., None]
    img = img * (1 - slot) + np.float32(0.05) * slot
    # landing level: tray rim line and the tray's front below it (darker, not occluding
    # anything above the landing level)
    fy = cam.floor_y_px
    rim = np.clip(1.5 - np.abs(yy - fy), 0, 1)[..., None]
    img = img * (1 - rim) + np.array([0.55, 0.55, 0.55], np.float32) * rim
    return img


def render_throw_frames(motion: Motion, shape: StalkShape, cam: ThrowCamera, rng,
                        jpeg: bool = False, t0_s: float = 0.0):
    """Yield frames at ``t0_s + k / fps`` while the motion lasts (uint8 BGR)."""
    bg = throw_background(cam, rng)
    light = R.lighting_field(cam.height_px, cam.width_px, rng, cam.light_strength)
    L = shape.length_mm / cam.mm_per_px
    D = shape.diameter_mm / cam.mm_per_px
    bgr = np.clip(R.STALK_BGR * 1.2, 0, 1)
    nb = max(cam.blur_samples, 1)
    offs = (np.arange(nb) + 0.5) / nb - 0.5 if nb > 1 else np.zeros(1)
    n = int(math.floor((motion.t_s[-1] - t0_s) * cam.fps)) + 1
    for k in range(n):
        t = t0_s + k / cam.fps
        x, y, a = motion.at(t + offs * cam.exposure_s)
        cx, cy = cam.to_px(x, y)
        img = bg.copy()
        R.draw_stalk_blurred(img, list(zip(cx, cy, a)), L, D, bgr)
        out = R.finish(img, light, rng, cam.noise_sigma)
        yield R.jpeg_roundtrip(out, cam.jpeg_quality) if jpeg else out


def render_throw_photo(motion: Motion, shape: StalkShape, cam: ThrowCamera, rng,
                       t0_s: float = 0.0) -> np.ndarray:
    """One long exposure lit by a strobe at ``strobe_hz``: a stalk image at every flash
    along the path, from the outlet until the landing level is passed."""
    img = throw_background(cam, rng)
    light = R.lighting_field(cam.height_px, cam.width_px, rng, cam.light_strength)
    L = shape.length_mm / cam.mm_per_px
    D = shape.diameter_mm / cam.mm_per_px
    bgr = np.clip(R.STALK_BGR * 1.2, 0, 1)
    ts = np.arange(t0_s, motion.t_s[-1], 1.0 / cam.strobe_hz)
    x, y, a = motion.at(ts)
    cx, cy = cam.to_px(x, y)
    for i in range(len(ts)):
        if cx[i] - L < cam.outlet_x_px:
            continue                       # still inside the chamber's shadow
        R.draw_stalk(img, cx[i], cy[i], a[i], L, D, bgr)
    out = R.finish(img, light, rng, cam.noise_sigma)
    return R.jpeg_roundtrip(out, cam.jpeg_quality)
