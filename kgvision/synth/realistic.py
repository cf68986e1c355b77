"""A realistic bounce-bench renderer for regression tests: what a real camera films.

The existing renderers (``kgvision.synth._bounce`` and friends) draw an orthographic side
view; real footage differs in ways that break measurement code written against them. This
renderer ray-casts a small 3-D scene through a real camera model:

* **camera**: a pinhole (OpenCV's convention: camera x right, y down, z forward) placed in
  front of the drop plane and turned a few degrees off square to it (yaw, pitch, roll), so
  the paper is seen in perspective; **lens distortion** by the Brown-Conrady model exactly as
  OpenCV defines it (radial k1, k2, k3, tangential p1, p2; Brown 1966, Photogramm. Eng.
  32:444; OpenCV ``projectPoints``). A pixel's ray comes from ``cv2.undistortPoints``, so the
  image is the forward model's, and ``PinholeCamera.project`` is checked against
  ``cv2.projectPoints`` by the tests.
* **scene** (world mm, X right, Y up, Z toward the camera; the drop plane is Z = 0):
  coordinate paper in the plane ``Z = -grid_offset_mm`` with a hierarchy of lines (1 mm
  thin, 10 mm bold, 50 mm bolder, as printed paper has), slightly rotated; a steel plate whose
  top is Y = 0, reaching from the paper to ``plate_front_mm``; a table below.
* **object**: a ball (sphere) or a stalk section (a finite cylinder with flat ends, its axis
  in the drop plane), Lambert-shaded from one light direction (plus ambient), with its
  **shadow** cast by the same light on the paper and the plate (a soft edge: the lamp has a
  size).
* **release**: a hand (a skin-coloured ellipsoid) or tweezers (two thin steel rods) hold the
  object and, once it is released, withdraw up and to the side, accelerating: for a few
  frames they move with it, as in real footage.
* **framing**: the top of the view may cut the object at release (``release_cut``), so it is
  partly outside the view there.
* **sensor**: exposure integrated over ``blur_samples`` sub-frame times, a **rolling
  shutter** (row ``r`` is exposed ``r * line_time_s`` after row 0), optics blur, lamp
  flicker, Poisson-Gaussian noise (EMVA 1288), 8-bit or 12-bit samples, colour or mono.
* **media**: H.264 MP4 through the FFmpeg that ``imageio-ffmpeg`` ships when it is
  installed (OpenCV's wheel cannot encode H.264), else OpenCV's JPEG per frame at the same
  kind of quality in an MJPG AVI (block artefacts like H.264's intra frames);
  MJPG AVI; a Phantom ``.cine`` (12-bit packed); a PNG frame folder.

Motion and truth come from ``kgvision.synth._motion`` (``bounce_motion``, ``bounce_truth``:
the centroid's H0, H1 and e as docs/lab_format.md defines them), so ``e = sqrt(H1 / H0)``
holds for the rendered motion. ``write_realistic_lab`` writes a lab folder in the
docs/lab_format.md form (runs.csv, media, truth.csv with the true scale in the drop plane).
"""
from __future__ import annotations

import math
import os
import zlib
from dataclasses import dataclass, field, replace
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from ._raycast import shadow as _shadow
from ._motion import BounceMotion, StalkShape, bounce_motion, bounce_truth

SKIN_BGR = np.array([0.52, 0.62, 0.82], np.float32)
STEEL_BGR = np.array([0.55, 0.55, 0.53], np.float32)
PAPER_BGR = np.array([0.88, 0.91, 0.92], np.float32)
INK_BGR = np.array([0.42, 0.60, 0.38], np.float32)         # green-printed paper
TABLE_BGR = np.array([0.20, 0.26, 0.33], np.float32)
BALL_BGR = np.array([0.92, 0.92, 0.90], np.float32)        # a white (ping-pong) ball
STALK_BGR = np.array([0.30, 0.62, 0.55], np.float32)


# ------------------------------------------------------------------------------ camera

def _rot(axis: str, deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics ``fx, fy, cx, cy`` (px), distortion ``(k1, k2, p1, p2, k3)`` in OpenCV's
    order, and the pose: a world point X maps to camera coordinates ``R @ X + t``."""

    width_px: int
    height_px: int
    fx: float
    fy: float
    cx: float
    cy: float
    dist: tuple = (0.0, 0.0, 0.0, 0.0, 0.0)
    R: tuple = ((1.0, 0.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, -1.0))
    t: tuple = (0.0, 0.0, 1000.0)

    @property
    def K(self) -> np.ndarray:
        return np.array([[self.fx, 0, self.cx], [0, self.fy, self.cy], [0, 0, 1.0]])

    @property
    def Rm(self) -> np.ndarray:
        return np.asarray(self.R, float)

    @property
    def centre(self) -> np.ndarray:
        """The camera centre in world coordinates, ``-R^T t``."""
        return -self.Rm.T @ np.asarray(self.t, float)

    @property
    def rvec(self) -> np.ndarray:
        return cv2.Rodrigues(self.Rm)[0].ravel()

    def project(self, X) -> np.ndarray:
        """World points (N, 3) to pixels (N, 2): the pinhole and the Brown-Conrady model as
        OpenCV defines them (``cv2.projectPoints``, calib3d docs):
        ``x' = x r + 2 p1 x y + p2 (r2 + 2 x^2)``, ``y' = y r + p1 (r2 + 2 y^2) + 2 p2 x y``,
        ``r = 1 + k1 r2 + k2 r2^2 + k3 r2^3``, ``u = fx x' + cx``, ``v = fy y' + cy``."""
        X = np.atleast_2d(np.asarray(X, float))
        Xc = X @ self.Rm.T + np.asarray(self.t, float)
        x, y = Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]
        k1, k2, p1, p2, k3 = self.dist
        r2 = x * x + y * y
        rad = 1 + k1 * r2 + k2 * r2 ** 2 + k3 * r2 ** 3
        xd = x * rad + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * rad + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        return np.column_stack([self.fx * xd + self.cx, self.fy * yd + self.cy])

    def rays(self, u, v) -> np.ndarray:
        """Unit ray directions (world) through pixel positions ``u, v`` (arrays of one
        shape): the inverse of the distortion by ``cv2.undistortPoints``."""
        pts = np.stack([np.ravel(u), np.ravel(v)], -1).astype(np.float64)[:, None, :]
        n = cv2.undistortPoints(pts, self.K, np.asarray(self.dist, float),
                                criteria=(cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS,
                                          50, 1e-12))[:, 0, :]
        d = np.column_stack([n, np.ones(len(n))]) @ self.Rm     # R^T (x, y, 1)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        return d.reshape(np.shape(u) + (3,))

    def mm_per_px_at(self, X) -> float:
        """Local scale in the plane Z = X[2] (parallel to the drop plane) at world point X:
        the mean of the pixel distances of 1 mm steps in X and Y there."""
        X = np.asarray(X, float)
        p = self.project(np.array([X, X + [1, 0, 0], X + [0, 1, 0]]))
        return 2.0 / (np.linalg.norm(p[1] - p[0]) + np.linalg.norm(p[2] - p[0]))


def look_at_camera(width_px: int, height_px: int, focal_px: float, distance_mm: float,
                   target, yaw_deg: float = 0.0, pitch_deg: float = 0.0,
                   roll_deg: float = 0.0, dist=(0.0, 0.0, 0.0, 0.0, 0.0),
                   principal=None) -> PinholeCamera:
    """A camera ``distance_mm`` from world point ``target`` (in the drop plane), looking at
    it from a direction turned ``yaw_deg`` about the vertical and ``pitch_deg`` about the
    horizontal (positive: from above, looking down) off the drop plane's normal, with the
    image turned ``roll_deg`` about the optical axis."""
    target = np.asarray(target, float)
    # square to the drop plane: camera x = world X, camera y = -Y, camera z = -Z
    R0 = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])
    # turn the camera: R = Rroll @ R0 @ Ryaw @ Rpitch in world terms
    Rw = _rot("y", yaw_deg) @ _rot("x", -pitch_deg)
    R = _rot("z", roll_deg) @ R0 @ Rw.T
    C = target + Rw @ np.array([0, 0, distance_mm])
    t = -R @ C
    cx, cy = principal if principal is not None else ((width_px - 1) / 2, (height_px - 1) / 2)
    return PinholeCamera(width_px, height_px, float(focal_px), float(focal_px), float(cx),
                         float(cy), tuple(float(d) for d in dist),
                         tuple(map(tuple, R.tolist())), tuple(t.tolist()))


# ------------------------------------------------------------------------------ scene

# the line hierarchy of printed coordinate paper: (pitch mm, width mm, ink density)
PAPER_LINES = ((1.0, 0.10, 0.35), (10.0, 0.30, 0.70), (50.0, 0.80, 0.95))



@dataclass(frozen=True)
class Scene:
    """What is in front of the camera (world mm)."""

    obj: str = "ball"                 # "ball" or "stalk"
    diameter_mm: float = 40.0         # ball diameter or stalk diameter
    length_mm: float = 24.0           # stalk length
    obj_bgr: tuple = tuple(BALL_BGR.tolist())
    grid_offset_mm: float = 0.0       # the paper lies this far behind the drop plane
    grid_rotation_deg: float = 0.8
    grid_phase_mm: tuple = (3.3, 7.1)
    paper_lines: tuple = PAPER_LINES  # (pitch mm, width mm, ink density) per line class
    plate_front_mm: float = 120.0     # plate from the paper to this Z (toward the camera)
    plate_thick_mm: float = 12.0
    light_dir: tuple = (-0.35, 0.75, 0.56)   # toward the lamp: up, left and in front
    ambient: float = 0.35
    shadow_strength: float = 0.45
    penumbra_mm: float = 4.0
    holder: str = "hand"              # "hand", "tweezers" or "none"
    withdraw_mps: float = 0.35        # the holder's speed just after release ...
    withdraw_mps2: float = 4.0        # ... and its acceleration away
    withdraw_dir: tuple = (0.45, 0.89)  # direction in the X-Y plane (up and to the right)


@dataclass(frozen=True)
class Sensor:
    fps: float = 400.0
    exposure_s: float = 1 / 2000
    line_time_s: float = 0.0          # rolling shutter: row r is exposed r * this later
    blur_samples: int = 4
    supersample: int = 2              # rays per pixel side on the object
    optics_sigma_px: float = 0.6
    noise_sigma: float = 0.010
    flicker: float = 0.0
    flicker_hz: float = 100.0
    gain: float = 1.0
    bits: int = 8                     # 8 or 12 (12: written to a cine)
    color: bool = True


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


def _line_cover(d_mm, width_mm, fp_mm):
    """Fraction of a pixel of footprint ``fp_mm`` covered by a line of ``width_mm`` whose
    centre is ``d_mm`` from the pixel's centre (1-D box overlap)."""
    lo = np.maximum(d_mm - fp_mm / 2, -width_mm / 2)
    hi = np.minimum(d_mm + fp_mm / 2, width_mm / 2)
    return np.clip((hi - lo) / fp_mm, 0, 1)


def _paper_ink(u_mm, v_mm, fp_mm, lines=PAPER_LINES):
    ink = np.zeros_like(u_mm, dtype=np.float32)
    for pitch, width, dens in lines:
        for c in (u_mm, v_mm):
            d = np.abs(c - pitch * np.round(c / pitch))
            ink = np.maximum(ink, (dens * _line_cover(d, width, fp_mm)).astype(np.float32))
    return ink


class _Background:
    """Per-pixel background: colour, the world point each ray hits and its surface normal
    (for the shadows), from one ray cast per pixel centre."""

    def __init__(self, cam: PinholeCamera, scene: Scene, rng):
        h, w = cam.height_px, cam.width_px
        vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
        d = cam.rays(uu, vv)                      # (h, w, 3)
        o = cam.centre
        zp = -scene.grid_offset_mm
        big = np.full((h, w), np.inf)
        with np.errstate(divide="ignore", invalid="ignore"):
            t_paper = np.where(d[..., 2] < 0, (zp - o[2]) / d[..., 2], np.inf)
            t_top = np.where(d[..., 1] < 0, (0.0 - o[1]) / d[..., 1], np.inf)
            t_front = np.where(d[..., 2] < 0, (scene.plate_front_mm - o[2]) / d[..., 2],
                               np.inf)
        P_top = o + t_top[..., None] * d
        ok_top = (P_top[..., 2] >= zp) & (P_top[..., 2] <= scene.plate_front_mm)
        t_top = np.where(ok_top, t_top, big)
        P_front = o + t_front[..., None] * d
        ok_front = (P_front[..., 1] <= 0) & (P_front[..., 1] >= -scene.plate_thick_mm)
        t_front = np.where(ok_front, t_front, big)
        P_paper = o + t_paper[..., None] * d
        t_paper = np.where(P_paper[..., 1] >= 0, t_paper, big)     # the paper ends at the plate
        ts = np.stack([t_paper, t_top, t_front])
        which = np.argmin(ts, axis=0)
        tmin = np.min(ts, axis=0)
        table = ~np.isfinite(tmin)
        tmin = np.where(table, 0.0, tmin)
        P = o + tmin[..., None] * d
        self.P = P.astype(np.float32)
        fp = tmin / cam.fx                         # a pixel's footprint, mm (at normal view)
        img = np.empty((h, w, 3), np.float32)
        # paper: rotated line grid in its own coordinates
        a = math.radians(scene.grid_rotation_deg)
        X, Y = P[..., 0] + scene.grid_phase_mm[0], P[..., 1] + scene.grid_phase_mm[1]
        uu_mm = X * math.cos(a) + Y * math.sin(a)
        vv_mm = -X * math.sin(a) + Y * math.cos(a)
        ink = _paper_ink(uu_mm, vv_mm, np.maximum(fp, 1e-3), scene.paper_lines)
        tex = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 1.2) * 0.02
        paper = PAPER_BGR * (1 + tex[..., None])
        paper = paper * (1 - ink[..., None]) + INK_BGR * ink[..., None]
        brushed = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0),
                                   sigmaX=10, sigmaY=0.7) * 0.05
        steel_top = STEEL_BGR * (1.05 + brushed)[..., None]
        steel_front = STEEL_BGR * (0.70 + brushed)[..., None]
        img[:] = np.where((which == 0)[..., None], paper,
                          np.where((which == 1)[..., None], steel_top, steel_front))
        img[table] = TABLE_BGR
        self.img = img
        normal = np.zeros((h, w, 3), np.float32)
        normal[which == 0] = (0, 0, 1)
        normal[which == 1] = (0, 1, 0)
        normal[which == 2] = (0, 0, 1)
        self.lit = ~table
        self.normal = normal
        self.rays = d.astype(np.float32)
        self.fp = fp


# ------------------------------------------------------------------------------ the trial

@dataclass(frozen=True)
class RealisticBounce:
    """One realistic bounce trial: scene, camera, sensor, motion and what to write."""

    run_id: str
    H0_mm: float = 350.0
    e: float = 0.53
    scene: Scene = Scene()
    camera: PinholeCamera | None = None      # None: ``frame_bounce`` from the fields below
    sensor: Sensor = Sensor()
    media: str = "avi"                        # "h264", "avi", "cine", "png"
    jpeg_quality: int = 80
    camera_distance_mm: float = 600.0
    yaw_deg: float = 3.0
    pitch_deg: float = 2.0
    roll_deg: float = 0.7
    dist: tuple = (-0.12, 0.05, 0.0008, -0.0005, 0.0)
    width_px: int = 400
    height_px: int = 600
    release_cut: float = 0.0                 # > 0: the top row cuts the object at release,
    #                                          this fraction of its diameter outside the view
    angle0_deg: float = 0.0
    spin0_dps: float = 0.0
    spin1_dps: float = 0.0
    vx1_mps: float = 0.03
    pre_s: float = 0.06
    post_s: float = 0.04
    extra: dict = field(default_factory=dict)

    test = "bounce"


@dataclass(frozen=True)
class RealisticTruth:
    """Ground truth of a rendered trial (docs/lab_format.md units): the centroid's H0, H1
    and e (``bounce_truth`` of the motion), the object's tilt at release, and the scale."""

    run_id: str
    H0_mm: float
    H1_mm: float
    e: float
    release_tilt_deg: float
    mm_per_px: float            # in the drop plane, at the trajectory's middle
    mm_per_px_grid: float       # in the paper's plane behind it (what the grid shows)
    fps: float
    t_release_s: float
    t_contact_s: float
    t_apex_s: float
    release_row_px: float       # image row of the centroid at release (< 0: above the view)
    codec: str

    def row(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


def bounce_shape(scene: Scene) -> StalkShape:
    """The side-view extent the motion generator uses for contact: a ball is a stalk as long
    as it is thick, held level (its half height is then its radius)."""
    if scene.obj == "ball":
        return StalkShape(scene.diameter_mm, scene.diameter_mm)
    return StalkShape(scene.length_mm, scene.diameter_mm)


def trial_motion(tr: RealisticBounce) -> BounceMotion:
    ball = tr.scene.obj == "ball"
    return bounce_motion(tr.H0_mm, tr.e, bounce_shape(tr.scene),
                         angle0_deg=0.0 if ball else tr.angle0_deg,
                         spin0_dps=0.0 if ball else tr.spin0_dps,
                         spin1_dps=0.0 if ball else tr.spin1_dps,
                         vx1_mps=tr.vx1_mps, pre_s=tr.pre_s, post_s=tr.post_s)


def frame_bounce(tr: RealisticBounce, motion: BounceMotion) -> PinholeCamera:
    """The camera of a trial: it frames the plate near the bottom of the view and the
    release near the top (the top row cutting the object by ``release_cut`` of its
    diameter, if asked), with the focal length that makes that fit."""
    y_rel = float(np.max(motion.y_mm))
    r = 0.5 * tr.scene.diameter_mm if tr.scene.obj == "ball" else \
        0.5 * max(tr.scene.length_mm, tr.scene.diameter_mm)
    top = y_rel + r * (1 - 2 * tr.release_cut) if tr.release_cut > 0 else y_rel + 1.6 * r + 15
    bottom = -0.10 * (top + 20)
    target = (float(np.mean(motion.x_mm)), 0.5 * (top + bottom), 0.0)
    f = 1000.0
    for _ in range(4):     # focal length and aim so that top and bottom sit at their rows
        cam = look_at_camera(tr.width_px, tr.height_px, f, tr.camera_distance_mm, target,
                             tr.yaw_deg, tr.pitch_deg, tr.roll_deg, tr.dist)
        p = cam.project(np.array([[target[0], top, 0.0], [target[0], bottom, 0.0]]))
        span = p[1, 1] - p[0, 1]
        f *= (tr.height_px - 1) / span
        mid = 0.5 * (p[0, 1] + p[1, 1])
        shift_mm = (mid - (tr.height_px - 1) / 2) * (top - bottom) / span
        target = (target[0], target[1] - shift_mm, 0.0)
    return look_at_camera(tr.width_px, tr.height_px, f, tr.camera_distance_mm, target,
                          tr.yaw_deg, tr.pitch_deg, tr.roll_deg, tr.dist)


def _holder_parts(scene: Scene, c_rel: np.ndarray, disp: np.ndarray):
    """The holder's primitives at displacement ``disp`` (N, 3) from where it held the object
    (its centre at release ``c_rel``): [(kind, centre (N, 3), params, bgr)]."""
    r = 0.5 * scene.diameter_mm
    if scene.holder == "hand":
        c = c_rel + np.array([0.15 * r, 1.6 * r + 8.0, 0.45 * r]) + disp
        return [("ellipsoid", c, (30.0, 26.0 + r, 18.0), SKIN_BGR)]
    if scene.holder == "tweezers":
        parts = []
        for side in (-1.0, 1.0):
            # a thin rod from above down to the object's side, slightly splayed
            axis = _unit([0.12 * side, 1.0, 0.0])
            c = c_rel + np.array([side * (r + 1.3), 0.0, 0.0]) + 60.0 * axis + disp
            parts.append(("cylinder", c, (axis, 60.0, 1.3), STEEL_BGR * 1.1))
        return parts
    return []


def _object_prims(sc, pose, t, r, bgr):
    """The object's primitive at times ``t`` (N,): [(kind, params (N, 9), colour)]."""
    c, a = pose(t)
    q = np.zeros((len(t), 9))
    q[:, :3] = c
    if sc.obj == "ball":
        q[:, 6] = r
        return [(0, q, bgr)]
    q[:, 3], q[:, 4] = np.cos(a), np.sin(a)
    q[:, 6], q[:, 7] = 0.5 * sc.length_mm, r
    return [(1, q, bgr)]


def _holder_prims(sc, c_rel, disp):
    out = []
    for kind, hc, prm, col in _holder_parts(sc, c_rel, disp):
        q = np.zeros((len(hc), 9))
        q[:, :3] = hc
        if kind == "ellipsoid":
            q[:, 6:9] = prm
            out.append((2, q, col))
        else:
            q[:, 3:6] = prm[0]
            q[:, 6], q[:, 7] = prm[1], prm[2]
            out.append((1, q, col))
    return out


def _cast_pass(img, cam, rays, ss, pts, pad_mm, t0, offs, se, dirty, prims_at, L, ambient):
    """Composite what ``prims_at(t)`` holds over ``img``, ray-cast in the pixel box of the
    world points ``pts`` grown by ``pad_mm``: ``rays`` (ss*ss sub-pixel rays per pixel, the
    supersampling), ``len(offs)`` sub-frame times each (the exposure), each sub-row delayed
    by the rolling shutter's line time (``kgvision.synth._raycast``)."""
    from ._raycast import cast
    h, w = img.shape[:2]
    pp = cam.project(pts)
    pad = pad_mm / cam.mm_per_px_at(pts[0]) + 2
    x0 = int(max(np.floor(pp[:, 0].min() - pad), 0))
    x1 = int(min(np.ceil(pp[:, 0].max() + pad), w))
    y0 = int(max(np.floor(pp[:, 1].min() - pad), 0))
    y1 = int(min(np.ceil(pp[:, 1].max() + pad), h))
    if x0 >= x1 or y0 >= y1:
        return img
    dirty.append((y0, y1, x0, x1))
    bh, bw = y1 - y0, x1 - x0
    sub = (np.arange(ss) + 0.5) / ss - 0.5
    rows = np.arange(y0, y1, dtype=np.float64)
    T = t0 + offs[:, None, None] + (rows[None, None, :] + sub[None, :, None]) * se.line_time_s
    prims = prims_at(T.ravel())
    kinds = np.array([k for k, _, _ in prims], np.int64)
    params = np.stack([q.reshape(len(offs), ss, bh, 9) for _, q, _ in prims])
    cols = np.stack([np.asarray(c, np.float32) for _, _, c in prims])
    acc, cov = cast(rays, y0, x0, bh, bw, ss, np.asarray(cam.centre, np.float64), kinds,
                    params, cols, np.asarray(L, np.float64), float(ambient))
    m = float(rays.shape[0] * len(offs))
    a_ = (cov / m)[..., None]
    col = acc / np.maximum(cov[..., None], 1e-6)
    img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1 - a_) + col * a_
    return img


def render_realistic(tr: RealisticBounce, rng, cam: PinholeCamera | None = None,
                     motion: BounceMotion | None = None):
    """Yield the trial's frames: float32 BGR in [0, 1] (before quantisation and coding),
    one per frame time ``k / fps`` (k = 0, 1, ...)."""
    sc, se = tr.scene, tr.sensor
    motion = motion or trial_motion(tr)
    cam = cam or frame_bounce(tr, motion)
    bg = _Background(cam, sc, rng)
    L = _unit(sc.light_dir)
    h, w = cam.height_px, cam.width_px
    o = cam.centre
    r = 0.5 * sc.diameter_mm
    obj_bgr = np.asarray(sc.obj_bgr, np.float32) * (1 + rng.normal(0, 0.02, 3)).astype(
        np.float32)
    c_rel = np.array([motion.x_mm[0], motion.y_mm[0], 0.0])
    t_rel = motion.t_release_s
    wd = np.array([sc.withdraw_dir[0], sc.withdraw_dir[1], 0.0])
    wd /= np.linalg.norm(wd)
    n_frames = int(math.floor(motion.t_s[-1] * se.fps)) + 1
    nb = max(se.blur_samples, 1)
    offs = ((np.arange(nb) + 0.5) / nb - 0.5) * se.exposure_s if nb > 1 else np.zeros(1)
    ss = max(se.supersample, 1)
    sub = (np.arange(ss) + 0.5) / ss - 0.5
    ext = max(sc.length_mm, sc.diameter_mm) if sc.obj == "stalk" else sc.diameter_mm

    vv_all, uu_all = np.mgrid[0:h, 0:w].astype(np.float64)
    # sub-pixel rays interpolated from the pixel-centre rays (the distortion is smooth:
    # the error is under 1e-4 px at a quarter pixel); sub-ray s lies in sub-row s // ss
    rc = bg.rays.astype(np.float32)
    rays_ss = np.empty((ss * ss, h, w, 3), np.float64)
    for iy, dy in enumerate(sub):
        for ix, dx in enumerate(sub):
            mx = (uu_all + dx).astype(np.float32)
            my = (vv_all + dy).astype(np.float32)
            d = cv2.remap(rc, mx, my, cv2.INTER_LINEAR,
                          borderMode=cv2.BORDER_REPLICATE).astype(np.float64)
            rays_ss[iy * ss + ix] = d / np.linalg.norm(d, axis=-1, keepdims=True)
    rays_c = bg.rays.astype(np.float64)[None]
    offs_h = offs[[0, -1]] if len(offs) > 1 else offs
    still = None        # before the release nothing moves: the frame is drawn once
    bg_blur = cv2.GaussianBlur(bg.img, (0, 0), se.optics_sigma_px) \
        if se.optics_sigma_px > 0 else bg.img

    def pose(t):
        x, y, a = motion.at(t)
        return np.stack([x, y, np.zeros_like(x)], -1), np.radians(a)

    def holder_disp(t):
        dt = np.maximum(np.asarray(t) - t_rel, 0.0)
        s = 1000.0 * (sc.withdraw_mps * dt + 0.5 * sc.withdraw_mps2 * dt * dt)
        return s[..., None] * wd

    for k in range(n_frames):
        t0 = k / se.fps
        g = se.gain * (1 + se.flicker * math.sin(2 * math.pi * se.flicker_hz * t0))
        before = t0 + offs[-1] + h * se.line_time_s < t_rel
        if before and still is not None:
            yield still * g
            continue
        img = bg.img.copy()
        # --- shadows (at mid-exposure, the soft edge hides the sub-frame motion)
        c_mid, a_mid = pose(np.array([t0 + (h / 2) * se.line_time_s]))
        centres = [c_mid[0]]
        if sc.obj == "stalk":
            ax = np.array([math.cos(a_mid[0]), math.sin(a_mid[0]), 0.0])
            centres = [c_mid[0] + s * ax for s in np.linspace(-0.5, 0.5, 7) *
                       max(sc.length_mm - sc.diameter_mm, 0)]
        boxes = []
        for c in centres[::3] if len(centres) > 3 else centres:
            # where the lamp's ray through the centre meets the paper and the plate
            q = cam.project(np.array([c - L * (c[2] + sc.grid_offset_mm + 1e-6) / L[2],
                                      c - L * (c[1] / max(L[1], 1e-6))]))
            boxes.append(q)
        q = np.concatenate(boxes)
        pad = (r + 0.5 * ext + 2 * sc.penumbra_mm) / max(cam.mm_per_px_at(c_mid[0]), 1e-6)
        sx0, sx1 = int(max(q[:, 0].min() - pad, 0)), int(min(q[:, 0].max() + pad, w))
        sy0, sy1 = int(max(q[:, 1].min() - pad, 0)), int(min(q[:, 1].max() + pad, h))
        dirty = []
        if sx0 < sx1 and sy0 < sy1:
            shade = _shadow(bg.P, sy0, sy1, sx0, sx1, np.array(centres, np.float64), r,
                            np.asarray(L, np.float64), float(sc.penumbra_mm))
            img[sy0:sy1, sx0:sx1] *= (1 - sc.shadow_strength * shade *
                                      bg.lit[sy0:sy1, sx0:sx1])[..., None]
            dirty.append((sy0, sy1, sx0, sx1))
        # --- the object, then the holder in front of it, each ray-cast in the box it
        # covers during this exposure (rolling shutter included)
        t_lo = t0 + offs[0]
        t_hi = t0 + offs[-1] + h * se.line_time_s
        tspan = np.linspace(t_lo, t_hi, 6)
        cs = pose(tspan)[0]
        img = _cast_pass(img, cam, rays_ss, ss, cs, 0.6 * ext, t0, offs, se, dirty,
                         lambda t: _object_prims(sc, pose, t, r, obj_bgr), L, sc.ambient)
        if sc.holder != "none":
            pts = []
            for dd in holder_disp(tspan):
                for kind, c, prm, _ in _holder_parts(sc, c_rel, dd[None, :]):
                    pts.append(c[0])
                    if kind == "cylinder":
                        pts += [c[0] + prm[0] * prm[1], c[0] - prm[0] * prm[1]]
                    else:
                        pts += [c[0] + [sx * prm[0], sy * prm[1], 0]
                                for sx in (-1, 1) for sy in (-1, 1)]
            # the holder is a nuisance, not measured: one ray per pixel, two sub-frame times
            img = _cast_pass(img, cam, rays_c, 1, np.array(pts), 3.0, t0, offs_h, se, dirty,
                             lambda t: _holder_prims(sc, c_rel, holder_disp(t)), L,
                             sc.ambient)
        if se.optics_sigma_px > 0:
            # the lens' blur: the background's once, the changed box's each frame
            out = bg_blur.copy()
            if dirty:
                m = int(math.ceil(4 * se.optics_sigma_px)) + 1
                by0 = max(min(d[0] for d in dirty) - 2 * m, 0)
                by1 = min(max(d[1] for d in dirty) + 2 * m, h)
                bx0 = max(min(d[2] for d in dirty) - 2 * m, 0)
                bx1 = min(max(d[3] for d in dirty) + 2 * m, w)
                blk = cv2.GaussianBlur(np.ascontiguousarray(img[by0:by1, bx0:bx1]), (0, 0),
                                       se.optics_sigma_px)
                iy0 = m if by0 > 0 else 0
                ix0 = m if bx0 > 0 else 0
                iy1 = blk.shape[0] - (m if by1 < h else 0)
                ix1 = blk.shape[1] - (m if bx1 < w else 0)
                out[by0 + iy0:by0 + iy1, bx0 + ix0:bx0 + ix1] = blk[iy0:iy1, ix0:ix1]
            img = out
        img = np.clip(img, 0, None)
        if before:
            still = img
        yield img * g


def _quantise(img, se: Sensor, rng) -> np.ndarray:
    """Noise (Poisson-Gaussian, EMVA 1288) and quantisation to the sensor's depth."""
    x = img if se.color else cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    if se.noise_sigma > 0:
        sig = np.sqrt(se.noise_sigma ** 2 * (0.3 + 0.7 * np.clip(x, 0, 1)))
        x = x + rng.standard_normal(x.shape, dtype=np.float32) * sig
    full = (1 << se.bits) - 1
    q = np.clip(x * full + 0.5, 0, full)
    return q.astype(np.uint8 if se.bits == 8 else np.uint16)


def h264_available() -> bool:
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def _write_media(base: Path, frames, tr: RealisticBounce, rng) -> tuple[Path, str]:
    """Write the frames; returns (media path, codec written)."""
    se = tr.sensor
    base.parent.mkdir(parents=True, exist_ok=True)
    if tr.media == "cine":
        from kgvision.io import write_cine
        fr = [_quantise(f, replace(se, bits=12, color=False), rng) for f in frames]
        return write_cine(base.with_suffix(".cine"), fr, se.fps, real_bpp=12,
                          packed=12 if tr.width_px % 2 == 0 else None), "cine12"
    if tr.media == "png":
        base.mkdir(parents=True, exist_ok=True)
        for i, f in enumerate(frames):
            cv2.imwrite(str(base / f"frame_{i}.png"), _quantise(f, se, rng))
        return base, "png"
    if tr.media == "h264" and h264_available():
        import imageio_ffmpeg
        fn = base.with_suffix(".mp4")
        wr = None
        for f in frames:
            q = _quantise(f, replace(se, bits=8), rng)
            q = q if q.ndim == 3 else cv2.cvtColor(q, cv2.COLOR_GRAY2BGR)
            if wr is None:
                wr = imageio_ffmpeg.write_frames(
                    str(fn), (q.shape[1], q.shape[0]), pix_fmt_in="bgr24", fps=se.fps,
                    codec="libx264", quality=None, bitrate=None, macro_block_size=1,
                    output_params=["-crf", "23", "-pix_fmt", "yuv420p", "-g", "30"],
                    ffmpeg_log_level="error")
                wr.send(None)
            wr.send(np.ascontiguousarray(q))
        wr.close()
        return fn, "h264"
    # MJPG AVI: each frame a JPEG (the fallback for H.264: the same block artefacts)
    fn = base.with_suffix(".avi")
    wr = None
    for f in frames:
        q = _quantise(f, replace(se, bits=8), rng)
        q = q if q.ndim == 3 else cv2.cvtColor(q, cv2.COLOR_GRAY2BGR)
        if wr is None:
            wr = cv2.VideoWriter(str(fn), cv2.VideoWriter_fourcc(*"MJPG"), se.fps,
                                 (q.shape[1], q.shape[0]))
            wr.set(cv2.VIDEOWRITER_PROP_QUALITY, tr.jpeg_quality)
        wr.write(q)
    wr.release()
    return fn, "mjpg" if tr.media != "h264" else f"mjpg-q{tr.jpeg_quality} (no H.264 encoder)"


def trial_truth(tr: RealisticBounce, motion: BounceMotion, cam: PinholeCamera,
                codec: str = "") -> RealisticTruth:
    bt = bounce_truth(motion)
    i_c = int(np.searchsorted(motion.t_s, motion.t_contact_s))
    y_mid = 0.5 * (motion.y_mm[0] + motion.y_mm[min(i_c, len(motion.y_mm) - 1)])
    X = np.array([float(np.mean(motion.x_mm)), y_mid, 0.0])
    row_rel = float(cam.project(np.array([[motion.x_mm[0], motion.y_mm[0], 0.0]]))[0, 1])
    return RealisticTruth(
        tr.run_id, bt["H0_mm"], bt["H1_mm"], bt["e"], float(motion.angle_deg[0]),
        cam.mm_per_px_at(X), cam.mm_per_px_at(X - [0, 0, tr.scene.grid_offset_mm]),
        tr.sensor.fps, motion.t_release_s, motion.t_contact_s, motion.t_apex_s, row_rel,
        codec)


# ------------------------------------------------------------------------------ pile photo

@dataclass(frozen=True)
class RealisticPile:
    """A front photo of a pile on the plate through the same camera model: a heap of two
    half-cones (``angle_left_deg`` for X < apex, ``angle_right_deg`` beyond) about a vertical
    axis in the plane Z = 0, apex height ``height_mm``, cut flat ``top_radius_mm`` from the
    axis, Lambert-shaded with a fibre texture, in front of coordinate paper on the wall
    ``grid_offset_mm`` behind it. The camera looks from ``pitch_deg`` above (a photographer
    stands), ``yaw_deg`` to the side. ``cut`` > 0 writes the JPEG cut to that fraction of its
    bytes (a photo truncated in transfer: its lower part decodes grey)."""

    run_id: str
    angle_left_deg: float = 26.0
    angle_right_deg: float = 26.0
    height_mm: float = 75.0
    top_radius_mm: float = 15.0
    x_apex_mm: float = 0.0
    grid_offset_mm: float = 250.0
    camera_distance_mm: float = 700.0
    yaw_deg: float = 2.0
    pitch_deg: float = 4.0
    roll_deg: float = 0.5
    dist: tuple = (-0.08, 0.03, 0.0, 0.0, 0.0)
    width_px: int = 600
    height_px: int = 400
    jpeg_quality: int = 90
    noise_sigma: float = 0.01
    cut: float = 0.0
    extra: dict = field(default_factory=dict)

    test = "pile"


def pile_camera(pl: RealisticPile, oversample: int = 1) -> PinholeCamera:
    """The photo's camera: the pile's foot spans about 70 % of the width; ``oversample``
    k gives the same camera with k x k pixels per pixel (pixel (u, v) of the photo is the
    mean of the k x k block centred at (k u + (k - 1) / 2, k v + (k - 1) / 2))."""
    s_min = math.tan(math.radians(min(pl.angle_left_deg, pl.angle_right_deg)))
    foot = pl.height_mm / s_min
    f = 0.7 * pl.width_px * pl.camera_distance_mm / (2 * foot)
    cam = look_at_camera(pl.width_px, pl.height_px, f, pl.camera_distance_mm,
                         (pl.x_apex_mm, 0.3 * pl.height_mm, 0.0), pl.yaw_deg, pl.pitch_deg,
                         pl.roll_deg, pl.dist)
    k = oversample
    if k == 1:
        return cam
    return replace(cam, width_px=k * cam.width_px, height_px=k * cam.height_px, fx=k * cam.fx,
                   fy=k * cam.fy, cx=k * cam.cx + (k - 1) / 2, cy=k * cam.cy + (k - 1) / 2)


def render_pile_photo(pl: RealisticPile, rng, oversample: int = 2) -> np.ndarray:
    """The photo, uint8 BGR."""
    from ._raycast import cast_pile
    cam = pile_camera(pl, oversample)
    sl, sr = (math.tan(math.radians(a)) for a in (pl.angle_left_deg, pl.angle_right_deg))
    r_max = pl.height_mm / min(sl, sr) + 1
    # the plate reaches a little past the pile's foot toward the camera
    sc = Scene(obj="ball", holder="none", grid_offset_mm=pl.grid_offset_mm,
               plate_front_mm=r_max + 20.0, plate_thick_mm=15.0,
               grid_rotation_deg=float(rng.normal(0, 0.8)),
               grid_phase_mm=(float(rng.uniform(0, 50)), float(rng.uniform(0, 50))))
    bg = _Background(cam, sc, rng)
    top_h = pl.height_mm - 0.5 * (sl + sr) * pl.top_radius_mm
    L = _unit(sc.light_dir)
    lum, _ = cast_pile(bg.rays.astype(np.float64), np.asarray(cam.centre, float),
                       pl.x_apex_mm, pl.height_mm, top_h, sl, sr, r_max, r_max, 0.25,
                       np.asarray(L, float), 0.35)
    h, w = lum.shape
    tex = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 1.5) * 0.35
    hit = np.isfinite(lum)
    col = STALK_BGR * (np.nan_to_num(lum) * (1 + tex))[..., None]
    img = np.where(hit[..., None], col, bg.img)
    if oversample > 1:
        img = cv2.resize(img, (pl.width_px, pl.height_px), interpolation=cv2.INTER_AREA)
    img = cv2.GaussianBlur(img, (0, 0), 0.5)
    sig = np.sqrt(pl.noise_sigma ** 2 * (0.3 + 0.7 * np.clip(img, 0, 1)))
    img = img + rng.standard_normal(img.shape, dtype=np.float32) * sig
    return np.clip(img * 255 + 0.5, 0, 255).astype(np.uint8)


def _write_pile(pl: RealisticPile, out: Path, rng):
    fn = out / "pile" / f"{pl.run_id}.jpg"
    fn.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(fn), render_pile_photo(pl, rng), [cv2.IMWRITE_JPEG_QUALITY,
                                                     pl.jpeg_quality])
    if pl.cut > 0:
        raw = fn.read_bytes()
        fn.write_bytes(raw[:int(len(raw) * pl.cut)])
    truth = {"run_id": pl.run_id, "angle_left_deg": pl.angle_left_deg,
             "angle_right_deg": pl.angle_right_deg,
             "angle_deg": 0.5 * (pl.angle_left_deg + pl.angle_right_deg)}
    return fn, truth


def pile_trial(run_id: str, rng) -> RealisticPile:
    """A pile photo with its free values drawn from ``rng`` (angles 22-32 deg, the camera
    0.5-3 deg above the plate and up to 4 deg to the side)."""
    return RealisticPile(run_id, float(rng.uniform(22, 32)), float(rng.uniform(22, 32)),
                         float(rng.uniform(65, 85)), float(rng.uniform(8, 20)),
                         float(rng.normal(0, 8)), 250.0, float(rng.uniform(600, 800)),
                         float(rng.choice([-1, 1]) * rng.uniform(0.5, 4)),
                         float(rng.uniform(0.5, 3)), float(rng.normal(0, 0.7)),
                         (float(rng.uniform(-0.12, 0.0)), 0.03, 0.0, 0.0, 0.0))


def _rng(seed: int, run_id: str):
    return np.random.default_rng([int(seed), zlib.crc32(run_id.encode()), 7])


def write_realistic_lab(out_dir, trials: list, seed: int = 0,
                        give_fps: bool = False) -> list:
    """Render ``trials`` into a lab folder (docs/lab_format.md): ``runs.csv`` (bounce rows
    with ``surface`` steel, ``grid_mm`` 10, the nominal ``release_height_mm``; ``fps`` only
    for frame folders unless ``give_fps``; ``camera_distance_mm`` and ``grid_offset_mm``),
    media under ``bounce/``, and ``truth.csv`` (H0_mm, H1_mm, e and the other
    ``RealisticTruth`` fields). ``RealisticPile`` trials among them are written as pile
    photos under ``pile/`` (truth: angle_left_deg, angle_right_deg, angle_deg). Returns the
    truths (``RealisticTruth``, or a dict for a pile)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows, truths = [], []
    pile_truths = []
    for tr in trials:
        rng = _rng(seed, tr.run_id)
        if isinstance(tr, RealisticPile):
            fn, t = _write_pile(tr, out, rng)
            pile_truths.append(t)
            rows.append({"run_id": tr.run_id, "test": "pile",
                         "media": Path(os.path.relpath(fn, out)).as_posix(), **tr.extra})
            continue
        motion = trial_motion(tr)
        cam = tr.camera or frame_bounce(tr, motion)
        frames = render_realistic(tr, rng, cam, motion)
        media, codec = _write_media(out / "bounce" / tr.run_id, frames, tr, rng)
        truth = trial_truth(tr, motion, cam, codec)
        truths.append(truth)
        fps_cell = tr.sensor.fps if (give_fps or tr.media == "png") else ""
        rows.append({"run_id": tr.run_id, "test": "bounce",
                     "media": Path(os.path.relpath(media, out)).as_posix(),
                     "surface": "steel", "fps": fps_cell, "grid_mm": 10,
                     "release_height_mm": round(tr.H0_mm),
                     "camera_distance_mm": round(tr.camera_distance_mm, 1),
                     "grid_offset_mm": tr.scene.grid_offset_mm, **tr.extra})
    pd.DataFrame(rows).to_csv(out / "runs.csv", index=False)
    pd.DataFrame([t.row() for t in truths] + pile_truths).to_csv(
        out / "truth.csv", index=False, float_format="%.6f")
    return truths + pile_truths


# ------------------------------------------------------------------------------ set-ups

SETUPS = ("phone30_ball_hand", "hs400_stalk_tweezers", "hs400_ball_cut", "phantom1000_cine")


def setup_trial(name: str, run_id: str, rng) -> RealisticBounce:
    """A trial of one of the named camera set-ups (``SETUPS``), its free values drawn from
    ``rng``: a phone at 30 fps (H.264, rolling shutter, colour) filming a white ball
    released by hand in front of paper 15 mm behind the drop plane; a 400 fps high-speed
    camera (MJPG) on a stalk released from tweezers; the same camera with the release cut
    by the top of the view; a Phantom at 1000 fps writing a 12-bit cine."""
    H0 = float(rng.uniform(300, 400))
    e = float(rng.uniform(0.45, 0.85))
    yaw = float(rng.choice([-1, 1]) * rng.uniform(1.5, 4.0))
    pitch = float(rng.uniform(-3.0, 3.0))
    roll = float(rng.normal(0, 0.8))
    k1 = float(rng.uniform(-0.15, 0.02))
    dist = (k1, float(rng.uniform(-0.02, 0.08)), float(rng.normal(0, 5e-4)),
            float(rng.normal(0, 5e-4)), 0.0)
    phase = (float(rng.uniform(0, 50)), float(rng.uniform(0, 50)))
    if name == "phone30_ball_hand":
        sc = Scene(obj="ball", diameter_mm=40.0, holder="hand", grid_offset_mm=15.0,
                   grid_phase_mm=phase, grid_rotation_deg=float(rng.normal(0, 1.0)))
        se = Sensor(fps=30.0, exposure_s=1 / 250, line_time_s=1 / 30 * 0.6 / 540,
                    blur_samples=6, noise_sigma=0.014, color=True)
        return RealisticBounce(run_id, H0, e, sc, None, se, "h264", 70, float(
            rng.uniform(700, 900)), yaw, pitch, roll, dist, 320, 540, pre_s=0.25, post_s=0.1,
            vx1_mps=float(rng.normal(0, 0.05)))
    if name in ("hs400_stalk_tweezers", "hs400_ball_cut"):
        stalk = name == "hs400_stalk_tweezers"
        sc = Scene(obj="stalk" if stalk else "ball", diameter_mm=float(rng.uniform(15, 21))
                   if stalk else 40.0, length_mm=24.0,
                   obj_bgr=tuple(STALK_BGR.tolist()) if stalk else tuple(BALL_BGR.tolist()),
                   holder="tweezers" if stalk else "hand", grid_phase_mm=phase,
                   grid_rotation_deg=float(rng.normal(0, 1.0)))
        se = Sensor(fps=400.0, exposure_s=1 / 2000, blur_samples=3, noise_sigma=0.012,
                    color=False, flicker=0.02, flicker_hz=100.0)
        return RealisticBounce(run_id, H0, e, sc, None, se, "avi", 85, float(
            rng.uniform(500, 700)), yaw, pitch, roll, dist, 400, 600,
            release_cut=0.0 if stalk else 0.3,
            angle0_deg=float(rng.uniform(-30, 30)) if stalk else 0.0,
            spin0_dps=float(rng.normal(0, 30)) if stalk else 0.0,
            spin1_dps=float(rng.normal(0, 300)) if stalk else 0.0,
            vx1_mps=float(rng.normal(0, 0.05)))
    if name == "phantom1000_cine":
        sc = Scene(obj="stalk", diameter_mm=float(rng.uniform(15, 21)), holder="tweezers",
                   obj_bgr=tuple(STALK_BGR.tolist()), grid_phase_mm=phase,
                   grid_rotation_deg=float(rng.normal(0, 1.0)))
        se = Sensor(fps=1000.0, exposure_s=1 / 5000, blur_samples=2, supersample=2,
                    noise_sigma=0.008, color=False, bits=12)
        return RealisticBounce(run_id, H0, e, sc, None, se, "cine", 90, float(
            rng.uniform(500, 700)), yaw, pitch, roll, dist, 256, 448,
            angle0_deg=float(rng.uniform(-30, 30)), spin0_dps=float(rng.normal(0, 30)),
            spin1_dps=float(rng.normal(0, 300)), pre_s=0.03, post_s=0.03)
    raise ValueError(f"unknown set-up {name!r}: one of {', '.join(SETUPS)}")
