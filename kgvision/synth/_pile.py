"""Front-view photo of the stacking test: a pile of chopped stalk on a steel plate."""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from . import _render as R
from ._motion import PileProfile


@dataclass(frozen=True)
class PileCamera:
    """``col = x_center_px + x_mm / mm_per_px``, ``row = plate_row_px - h_mm / mm_per_px``."""

    width_px: int = 900
    height_px: int = 480
    mm_per_px: float = 0.42
    plate_row_px: float = 380.4
    x_center_px: float = 450.0
    plate_halfwidth_mm: float = 180.0
    noise_sigma: float = 0.012
    light_strength: float = 0.3
    jpeg_quality: int = 90
    n_protruding: int = 6             # stalk ends sticking out of the flanks (outliers)


def pile_mask(profile: PileProfile, cam: PileCamera):
    """Anti-aliased coverage of the silhouette (columns sampled at pixel centres)."""
    xs_mm = (np.arange(cam.width_px) - cam.x_center_px) * cam.mm_per_px
    h_px = profile.height(xs_mm) / cam.mm_per_px
    rows = np.arange(cam.height_px, dtype=np.float64)[:, None]
    # a pixel is inside where its height above the plate is below the profile
    above = cam.plate_row_px - rows
    return np.clip(h_px[None, :] - above + 0.5, 0, 1).astype(np.float32) * (above > -0.5)


def _stalk_texture(h, w, cam, rng, box):
    """A layer of jumbled stalk pieces: random rotated rounded boxes with shading and pale
    cut faces, drawn back to front."""
    tex = np.empty((h, w, 3), np.float32)
    tex[:] = R.STALK_BGR * 0.35                    # shadowed gaps between pieces
    L = 24.0 / cam.mm_per_px
    x0, y0, x1, y1 = box
    n = int(2.5 * (x1 - x0) * (y1 - y0) / (24 * 18 / cam.mm_per_px ** 2)) + 10
    for _ in range(n):
        D = rng.uniform(14, 23) / cam.mm_per_px
        cx, cy = rng.uniform(x0, x1), rng.uniform(y0, y1)
        ang = rng.uniform(0, 180)
        foreshort = rng.uniform(0.35, 1.0)        # pieces pointing at the camera look shorter
        col = (R.STALK_BGR + rng.normal(0, 1, 3).astype(np.float32) * R.STALK_BGR_SPREAD)
        col = np.clip(col * rng.uniform(0.6, 1.1), 0, 1)
        if rng.random() < 0.3:                   # a cut face seen end-on: pale pith disc
            r = D / 2
            cv2.circle(tex, (int(cx), int(cy)), int(r), tuple(float(c) for c in col), -1,
                       cv2.LINE_AA)
            cv2.circle(tex, (int(cx), int(cy)), int(r * 0.8), (0.42, 0.68, 0.72), -1,
                       cv2.LINE_AA)
        else:
            R.draw_stalk(tex, cx, cy, ang, max(L * foreshort, D * 0.8), D, col,
                         shade_phase=rng.uniform(0, 6))
    return tex


def render_pile(profile: PileProfile, cam: PileCamera, rng) -> np.ndarray:
    """The photo (uint8 BGR): wall, steel plate with its front edge, the pile's silhouette
    filled with stalk texture, protruding stalk ends on both flanks, uneven light, noise,
    JPEG."""
    h, w = cam.height_px, cam.width_px
    img = np.empty((h, w, 3), np.float32)
    # wall: plain light grey with a soft texture
    wall = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 6) * 0.04
    img[:] = np.array([0.88, 0.88, 0.86], np.float32) * (1 + wall[..., None])
    # steel plate: its top face seen nearly edge-on (a thin bright strip) and its front face
    x_l = cam.x_center_px - cam.plate_halfwidth_mm / cam.mm_per_px
    x_r = cam.x_center_px + cam.plate_halfwidth_mm / cam.mm_per_px
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    inx = np.clip(np.minimum(xx - x_l, x_r - xx) + 0.5, 0, 1)
    thick = 10.0 / cam.mm_per_px
    plate = np.clip(yy - cam.plate_row_px + 0.5, 0, 1) * np.clip(cam.plate_row_px + thick - yy + 0.5, 0, 1) * inx
    brushed = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), sigmaX=15, sigmaY=0.7) * 0.05
    steel = R.STEEL_BGR * (1.0 + brushed)[..., None]
    img = img * (1 - plate[..., None]) + steel * plate[..., None]
    # table below the plate
    table = np.clip(yy - (cam.plate_row_px + thick) + 0.5, 0, 1)[..., None]
    img = img * (1 - table) + np.array([0.30, 0.36, 0.42], np.float32) * table
    # the pile
    mask = pile_mask(profile, cam)
    rows, cols = np.nonzero(mask > 0)
    tex = _stalk_texture(h, w, cam, rng, (cols.min() - 20, rows.min() - 20, cols.max() + 20,
                                          rows.max() + 20))
    img = img * (1 - mask[..., None]) + tex * mask[..., None]
    # protruding ends: pieces centred on the flank edge, sticking out (outliers for the fit)
    (ll, lr), (rl, rr) = profile.straight_span_mm()
    for k in range(cam.n_protruding):
        lo, hi = (ll, lr) if k % 2 == 0 else (rl, rr)
        xm = rng.uniform(lo, hi)
        hm = float(profile.height(np.array([xm]))[0])
        cx = cam.x_center_px + xm / cam.mm_per_px
        cy = cam.plate_row_px - hm / cam.mm_per_px
        tl = math.radians(profile.angle_left_deg if k % 2 == 0 else -profile.angle_right_deg)
        # outward normal of the flank (image coordinates, y down)
        nx, ny = (-math.sin(tl), -math.cos(tl))
        out = rng.uniform(2, 6) / cam.mm_per_px
        D = rng.uniform(5, 10) / cam.mm_per_px
        col = R.STALK_BGR * rng.uniform(0.7, 1.05)
        R.draw_stalk(img, cx + nx * out, cy + ny * out, rng.uniform(0, 180),
                     rng.uniform(10, 20) / cam.mm_per_px, D, col)
    light = R.lighting_field(h, w, rng, cam.light_strength)
    out = R.finish(img, light, rng, cam.noise_sigma)
    return R.jpeg_roundtrip(out, cam.jpeg_quality)
