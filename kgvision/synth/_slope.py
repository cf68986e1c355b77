"""Side view of the slope sliding test: a steel plate hinged at its lower (right) end tilts
from 0 deg; a glued stalk pair on it starts to slide at the angle atan(mu)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from . import _render as R
from ._motion import SlopeMotion, StalkShape


@dataclass(frozen=True)
class SlopeCamera:
    width_px: int = 480
    height_px: int = 320
    mm_per_px: float = 1.0
    hinge_x_px: float = 440.3
    hinge_y_px: float = 270.6         # the plate's top surface passes through the hinge
    plate_length_mm: float = 400.0
    plate_thick_mm: float = 8.0
    start_mm: float = 50.0            # pair's uphill end from the plate's free end
    fps: float = 30.0
    noise_sigma: float = 0.012
    light_strength: float = 0.3
    jpeg_quality: int = 85


def _pair_size_mm(shape: StalkShape, orientation: str):
    """Side-view extent (along the plate, normal to it) of the glued pair: transverse pairs
    lie across the slope (two discs side by side), longitudinal along it (a 24 mm body),
    oblique at 45 deg."""
    if orientation == "transverse":
        return 2 * shape.diameter_mm, shape.diameter_mm
    if orientation == "longitudinal":
        return shape.length_mm, shape.diameter_mm
    return (shape.length_mm + 2 * shape.diameter_mm) / math.sqrt(2) * 0.75, shape.diameter_mm


def render_slope_frame(angle_deg, slide_mm, shape, orientation, cam: SlopeCamera, bg, light,
                       rng, jpeg=True):
    img = bg.copy()
    th = math.radians(angle_deg)
    mpp = cam.mm_per_px
    L = cam.plate_length_mm / mpp
    T = cam.plate_thick_mm / mpp
    # downhill direction (image coords, y down) and outward (upward) normal of the top face
    dx, dy = math.cos(th), math.sin(th)
    nx, ny = math.sin(th), -math.cos(th)
    cx = cam.hinge_x_px - dx * L / 2 - nx * T / 2
    cy = cam.hinge_y_px - dy * L / 2 - ny * T / 2
    yy, xx = np.mgrid[0:cam.height_px, 0:cam.width_px].astype(np.float64)
    d, u, v = R.rounded_box_sdf(xx, yy, cx, cy, -angle_deg, L, T, 1.0)
    a = R.coverage(d)[..., None]
    shade = (0.85 + 0.25 * np.clip(v / (T / 2), -1, 1))[..., None].astype(np.float32)
    img[:] = img * (1 - a) + (R.STEEL_BGR * shade) * a
    # the pair: centred on the top face, a distance from the hinge
    pl, pn = _pair_size_mm(shape, orientation)
    s_from_hinge = cam.plate_length_mm - cam.start_mm - pl / 2 - slide_mm
    s_from_hinge = max(s_from_hinge, pl / 2)
    px = cam.hinge_x_px - dx * s_from_hinge / mpp + nx * pn / 2 / mpp
    py = cam.hinge_y_px - dy * s_from_hinge / mpp + ny * pn / 2 / mpp
    R.draw_stalk(img, px, py, -angle_deg, pl / mpp, pn / mpp, R.STALK_BGR)
    if orientation == "transverse":  # the glue line between the two discs
        cv2.line(img, (int(px - nx * pn / 2 / mpp), int(py - ny * pn / 2 / mpp)),
                 (int(px + nx * pn / 2 / mpp), int(py + ny * pn / 2 / mpp)),
                 tuple(float(c) for c in R.STALK_BGR * 0.5), 1, cv2.LINE_AA)
    out = R.finish(img, light, rng, cam.noise_sigma)
    return R.jpeg_roundtrip(out, cam.jpeg_quality) if jpeg else out


def slope_background(cam: SlopeCamera, rng):
    h, w = cam.height_px, cam.width_px
    img = np.empty((h, w, 3), np.float32)
    wall = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 5) * 0.04
    img[:] = np.array([0.78, 0.79, 0.80], np.float32) * (1 + wall[..., None])
    # hinge block and bench top below the plate
    yy = np.arange(h, dtype=np.float32)[:, None, None]
    bench = np.clip(yy - (cam.hinge_y_px + cam.plate_thick_mm / cam.mm_per_px + 6) + 0.5, 0, 1)
    img = img * (1 - bench) + np.array([0.25, 0.32, 0.40], np.float32) * bench
    cv2.circle(img, (int(round(cam.hinge_x_px)), int(round(cam.hinge_y_px + 4))), 5,
               (0.2, 0.2, 0.2), -1, cv2.LINE_AA)
    return img.astype(np.float32)


def render_slope_video(motion: SlopeMotion, shape: StalkShape, orientation: str,
                       cam: SlopeCamera, rng):
    """Yield frames at k / fps over the motion (uint8 BGR, JPEG-degraded)."""
    bg = slope_background(cam, rng)
    light = R.lighting_field(cam.height_px, cam.width_px, rng, cam.light_strength)
    n = int(math.floor(motion.t_s[-1] * cam.fps)) + 1
    for k in range(n):
        t = k / cam.fps
        ang = float(np.interp(t, motion.t_s, motion.plate_angle_deg))
        s = float(np.interp(t, motion.t_s, motion.slide_mm))
        yield render_slope_frame(ang, s, shape, orientation, cam, bg, light, rng)


def render_slope_photo(angle_deg, shape, orientation, cam: SlopeCamera, rng):
    """A still at the onset angle (the media of a row whose angle the instrument gave)."""
    bg = slope_background(cam, rng)
    light = R.lighting_field(cam.height_px, cam.width_px, rng, cam.light_strength)
    return render_slope_frame(angle_deg, 0.0, shape, orientation, cam, bg, light, rng)
