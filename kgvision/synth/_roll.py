"""Side view of the rolling-onset test (docs/lab_format.md, test ``roll``): one free stalk
laid across the tilting steel plate (``surface=steel``) or across two long stalks glued to it
along the slope as rails (``surface=stalk``), seen end-on along its axis. The stalk's end
face carries a dark radial line (a pen mark) so that a camera sees it turn: rolling turns the
mark, sliding moves the stalk without turning it.

The camera is closer than the slope test's (0.5 mm/px: the 18 mm end face is ~37 px across,
the mark's angle is read to a fraction of a degree) and sees the whole 300 mm plate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import _render as R

MARK_BGR = np.array([0.10, 0.12, 0.16], np.float32)     # a dark pen line on the pith
ONSET_TURN_DEG = 3.0
PITH_BGR = np.array([0.55, 0.78, 0.80], np.float32)


@dataclass(frozen=True)
class RollCamera:
    width_px: int = 720
    height_px: int = 420
    mm_per_px: float = 0.5
    hinge_x_px: float = 690.3
    hinge_y_px: float = 380.6         # the plate's top surface passes through the hinge
    plate_length_mm: float = 300.0
    plate_thick_mm: float = 6.0
    rail_mm: float = 18.3             # the rails' height above the plate (surface=stalk)
    start_mm: float = 150.0           # the stalk's centre from the hinge, along the plate
    fps: float = 30.0
    noise_sigma: float = 0.012
    light_strength: float = 0.3
    jpeg_quality: int = 90


@dataclass(frozen=True)
class RollMotion:
    """A rolling-onset trial: plate angle (deg), the stalk's travel down the plate (mm) and
    its turn about its axis (deg, positive rolling downhill) at times ``t_s``."""

    t_s: np.ndarray
    plate_angle_deg: np.ndarray
    travel_mm: np.ndarray
    turn_deg: np.ndarray
    t_onset_s: float = math.nan


def roll_motion(onset_deg: float, *, rate_dps: float = 2.0, start_deg: float = 0.0,
                pre_s: float = 0.5, post_s: float = 0.8, diameter_mm: float = 18.3,
                slides: bool = False, rate_hz: float = 1000.0) -> RollMotion:
    """The default generator: the plate tilts from ``start_deg`` at ``rate_dps``; the stalk
    rests until it starts to turn, then rolls without slipping (turn = travel / R) with a
    constant angular acceleration of 600 deg/s^2 (a tipping stalk's, kgsim.experiments.roll),
    or with ``slides`` slides at 0.2 m/s^2 without turning (a stalk whose static friction
    gives way first). ``onset_deg`` is the onset as the test defines it: the plate angle where
    the turn passes ``ONSET_TURN_DEG`` (3 deg, kgsim.experiments.roll.RollConfig), so the
    motion starts ``sqrt(2 * 3 / 600)`` s earlier."""
    lead = 0.0 if slides else math.sqrt(2 * ONSET_TURN_DEG / 600.0)
    t_on = pre_s + (onset_deg - start_deg) / rate_dps - lead
    t = np.arange(0.0, t_on + post_s, 1.0 / rate_hz)
    ang = start_deg + np.clip(t - pre_s, 0, None) * rate_dps
    tau = np.clip(t - t_on, 0, None)
    if slides:
        travel = 0.5 * 200.0 * tau ** 2
        turn = np.zeros_like(t)
    else:
        turn = 0.5 * 600.0 * tau ** 2
        travel = np.radians(turn) * diameter_mm / 2
    return RollMotion(t, ang, travel, turn, t_onset_s=t_on + lead)


def render_roll_frame(angle_deg, travel_mm, turn_deg, surface, diameter_mm, mark0_deg,
                      cam: RollCamera, bg, light, rng):
    img = bg.copy()
    th = math.radians(angle_deg)
    mpp = cam.mm_per_px
    L = cam.plate_length_mm / mpp
    T = cam.plate_thick_mm / mpp
    dx, dy = math.cos(th), math.sin(th)           # downhill, image coordinates (y down)
    nx, ny = math.sin(th), -math.cos(th)          # the top face's outward normal
    yy, xx = np.mgrid[0:cam.height_px, 0:cam.width_px].astype(np.float64)
    cx = cam.hinge_x_px - dx * L / 2 - nx * T / 2
    cy = cam.hinge_y_px - dy * L / 2 - ny * T / 2
    d, _u, v = R.rounded_box_sdf(xx, yy, cx, cy, -angle_deg, L, T, 1.0)
    a = R.coverage(d)[..., None]
    shade = (0.85 + 0.25 * np.clip(v / (T / 2), -1, 1))[..., None].astype(np.float32)
    img[:] = img * (1 - a) + (R.STEEL_BGR * shade) * a
    lift = 0.0
    if surface == "stalk":
        # the near rail, side on: a stalk-coloured band on the plate along its length
        H = cam.rail_mm / mpp
        rx, ry = cx + nx * (T / 2 + H / 2), cy + ny * (T / 2 + H / 2)
        d, _u, v = R.rounded_box_sdf(xx, yy, rx, ry, -angle_deg, L * 0.9, H, H / 2)
        a = R.coverage(d)[..., None]
        shade = (0.8 + 0.25 * np.clip(v / (H / 2), -1, 1))[..., None].astype(np.float32)
        img[:] = img * (1 - a) + (R.STALK_BGR * shade) * a
        lift = cam.rail_mm
    # the stalk's end face: a rind ring round a pale pith, with the radial mark (drawn in a
    # patch round it)
    r = diameter_mm / 2 / mpp
    s = (cam.start_mm - travel_mm) / mpp
    px = cam.hinge_x_px - dx * s + nx * (lift / mpp + r)
    py = cam.hinge_y_px - dy * s + ny * (lift / mpp + r)
    y0, y1 = max(int(py - r) - 3, 0), min(int(py + r) + 4, cam.height_px)
    x0, x1 = max(int(px - r) - 3, 0), min(int(px + r) + 4, cam.width_px)
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    patch = img[y0:y1, x0:x1]
    rr = np.hypot(xx - px, yy - py)
    a = R.coverage(rr - r)[..., None]
    col = np.where((rr < 0.82 * r)[..., None], PITH_BGR, R.STALK_BGR * 0.9).astype(np.float32)
    patch[:] = patch * (1 - a) + col * a
    # the mark: a line from the centre to 0.85 r. The stalk turns with the plate (its left end
    # rising turns it clockwise on screen: + image angle, y pointing down) and by its own turn
    # (rolling to the right, downhill: clockwise too)
    phi = math.radians(mark0_deg + angle_deg + turn_deg)
    ux, uy = math.cos(phi), math.sin(phi)
    along = (xx - px) * ux + (yy - py) * uy
    across = np.abs(-(xx - px) * uy + (yy - py) * ux)
    dm = np.maximum(across - 0.06 * r, np.maximum(-along, along - 0.85 * r))
    a = R.coverage(dm)[..., None]
    patch[:] = patch * (1 - a) + MARK_BGR * a
    out = R.finish(img, light, rng, cam.noise_sigma)
    return R.jpeg_roundtrip(out, cam.jpeg_quality)


def roll_background(cam: RollCamera, rng):
    h, w = cam.height_px, cam.width_px
    img = np.empty((h, w, 3), np.float32)
    wall = R.cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 5) * 0.04
    img[:] = np.array([0.78, 0.79, 0.80], np.float32) * (1 + wall[..., None])
    yy = np.arange(h, dtype=np.float32)[:, None, None]
    bench = np.clip(yy - (cam.hinge_y_px + cam.plate_thick_mm / cam.mm_per_px + 6) + 0.5, 0, 1)
    img = img * (1 - bench) + np.array([0.25, 0.32, 0.40], np.float32) * bench
    return img.astype(np.float32)


def render_roll_video(motion: RollMotion, surface: str, diameter_mm: float, cam: RollCamera,
                      rng, mark0_deg: float | None = None):
    """Yield frames at k / fps over the motion (uint8 BGR, JPEG-degraded)."""
    bg = roll_background(cam, rng)
    light = R.lighting_field(cam.height_px, cam.width_px, rng, cam.light_strength)
    m0 = float(rng.uniform(0, 360)) if mark0_deg is None else float(mark0_deg)
    n = int(math.floor(motion.t_s[-1] * cam.fps)) + 1
    for k in range(n):
        t = k / cam.fps
        yield render_roll_frame(float(np.interp(t, motion.t_s, motion.plate_angle_deg)),
                                float(np.interp(t, motion.t_s, motion.travel_mm)),
                                float(np.interp(t, motion.t_s, motion.turn_deg)),
                                surface, diameter_mm, m0, cam, bg, light, rng)
