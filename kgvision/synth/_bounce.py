"""Side-view high-speed camera of the impact bounce test (paper Figs. 4-5): a tumbling stalk
falls in front of coordinate paper onto a steel plate or a row of stalks."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _render as R
from ._motion import BounceMotion, Motion, StalkShape


@dataclass(frozen=True)
class BounceCamera:
    """Camera and scene of a bounce trial. Pixel mapping (image y down):
    ``col = x_center_px + x_mm / mm_per_px``, ``row = plate_row_px - y_mm / mm_per_px``, so
    the plate's top surface is physical y = 0."""

    width_px: int = 400
    height_px: int = 600
    fps: float = 400.0
    exposure_s: float = 1 / 2000
    mm_per_px: float = 0.8
    plate_row_px: float = 545.3
    x_center_px: float = 200.0
    grid_mm: float = 10.0
    grid_rotation_deg: float = 1.2
    noise_sigma: float = 0.012
    light_strength: float = 0.25
    jpeg_quality: int = 88
    blur_samples: int = 7
    frame_phase_s: float = 0.0        # time of frame 0 in the motion's clock
    flicker: float = 0.0              # relative amplitude of lamp flicker at flicker_hz
    flicker_hz: float = 100.0         # twice the mains frequency (AC lamps, 50 Hz grid)

    def to_px(self, x_mm, y_mm):
        return (self.x_center_px + np.asarray(x_mm) / self.mm_per_px,
                self.plate_row_px - np.asarray(y_mm) / self.mm_per_px)

    def frame_times(self, motion: Motion):
        n = int(math.floor((motion.t_s[-1] - self.frame_phase_s) * self.fps)) + 1
        return self.frame_phase_s + np.arange(n) / self.fps


def bounce_background(cam: BounceCamera, surface: str, rng, shape: StalkShape):
    img = R.grid_paper(cam.height_px, cam.width_px, cam.grid_mm / cam.mm_per_px,
                       cam.grid_rotation_deg, rng)
    if surface == "steel":
        R.steel_plate(img, cam.plate_row_px, rng)
    elif surface == "stalk":
        R.stalk_row(img, cam.plate_row_px, shape.diameter_mm / cam.mm_per_px, rng,
                    x_offset=rng.uniform(0, shape.diameter_mm / cam.mm_per_px))
    else:
        raise ValueError(f"unknown bounce surface {surface!r}: expected 'steel' or 'stalk'")
    return img


def render_bounce(motion: Motion, shape: StalkShape, cam: BounceCamera, surface: str, rng,
                  jpeg: bool = False):
    """Yield the trial's frames (uint8 BGR), one per ``cam.frame_times``. Each frame is the
    average of ``blur_samples`` sub-frame poses over the exposure (motion blur), lit
    unevenly, with sensor noise; ``jpeg=True`` adds a JPEG round trip (a container that
    compresses does that itself)."""
    bg = bounce_background(cam, surface, rng, shape)
    light = R.lighting_field(cam.height_px, cam.width_px, rng, cam.light_strength)
    L = shape.length_mm / cam.mm_per_px
    D = shape.diameter_mm / cam.mm_per_px
    phase = rng.uniform(0, 2 * np.pi)
    bgr = R.STALK_BGR + rng.normal(0, 1, 3).astype(np.float32) * R.STALK_BGR_SPREAD * 0.5
    nb = max(cam.blur_samples, 1)
    offs = (np.arange(nb) + 0.5) / nb - 0.5 if nb > 1 else np.zeros(1)
    for t in cam.frame_times(motion):
        ts = t + offs * cam.exposure_s
        x, y, a = motion.at(ts)
        cx, cy = cam.to_px(x, y)
        img = bg.copy()
        R.draw_stalk_blurred(img, list(zip(cx, cy, a)), L, D, bgr, shade_phase=phase)
        gain = 1.0 + cam.flicker * math.sin(2 * math.pi * cam.flicker_hz * t)
        out = R.finish(img, light, rng, cam.noise_sigma, gain=gain)
        if jpeg:
            out = R.jpeg_roundtrip(out, cam.jpeg_quality)
        yield out
