"""Drawing primitives shared by the synthetic renderers.

Shapes are drawn from signed distance functions evaluated at pixel centres, with a one-pixel
linear ramp for the edge (coverage = clip(0.5 - d, 0, 1)): an anti-aliased edge whose
coverage-weighted centroid is the shape's centre to well under 0.1 px, which is what the
tests of the sub-pixel trackers need. Images are float32 BGR in [0, 1] until ``finish``.

Coordinates: image x to the right, y downward, origin at the top-left pixel's centre
(docs/lab_format.md).
"""
from __future__ import annotations

import math

import cv2
import numpy as np

# colours in BGR, 0..1
STALK_BGR = np.array([0.30, 0.62, 0.55], np.float32)       # yellow-green King Grass rind
STALK_BGR_SPREAD = np.array([0.06, 0.08, 0.08], np.float32)
PAPER_BGR = np.array([0.86, 0.90, 0.92], np.float32)        # off-white coordinate paper
GRID_BGR = np.array([0.45, 0.62, 0.40], np.float32)        # green-printed grid lines
STEEL_BGR = np.array([0.52, 0.52, 0.50], np.float32)


def rounded_box_sdf(px, py, cx, cy, angle_deg, length, width, radius):
    """Signed distance (same unit as inputs) to a rounded rectangle centred at (cx, cy).

    ``angle_deg`` is the long axis' angle counter-clockwise from the image x axis *as seen
    by a viewer* (image y points down, so a positive angle tilts the right end upward).
    Inigo Quilez, "2D distance functions" (box with rounded corners).
    """
    a = math.radians(angle_deg)
    c, s = math.cos(a), math.sin(a)
    dx = px - cx
    dy = cy - py                              # to y-up for the rotation
    u = dx * c + dy * s                       # along the long axis
    v = -dx * s + dy * c                      # across
    hx = length / 2 - radius
    hy = width / 2 - radius
    qx = np.abs(u) - hx
    qy = np.abs(v) - hy
    outside = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0))
    inside = np.minimum(np.maximum(qx, qy), 0)
    return outside + inside - radius, u, v


def coverage(sdf_px):
    """Anti-aliased coverage from a signed distance in pixels."""
    return np.clip(0.5 - sdf_px, 0.0, 1.0).astype(np.float32)


def stalk_patch(cx, cy, angle_deg, length_px, width_px, radius_px, shade_phase=0.0,
                bbox=None):
    """Coverage and colour of a side-view stalk (a cylinder: a rounded rectangle with
    cylindrical shading across the diameter and faint fibre streaks along it).

    Returns ``(y0, x0, alpha, colour)``: a patch whose top-left pixel is (x0, y0).
    """
    half = 0.5 * math.hypot(length_px, width_px) + 2
    if bbox is None:
        x0 = int(math.floor(cx - half))
        y0 = int(math.floor(cy - half))
        x1 = int(math.ceil(cx + half)) + 1
        y1 = int(math.ceil(cy + half)) + 1
    else:
        x0, y0, x1, y1 = bbox
    yy, xx = np.mgrid[y0:y1, x0:x1].astype(np.float64)
    d, u, v = rounded_box_sdf(xx, yy, cx, cy, angle_deg, length_px, width_px, radius_px)
    alpha = coverage(d)
    # Lambertian shading of a cylinder lit from the camera side: brightness ~ cos of the
    # surface normal's angle to the view direction = sqrt(1 - (2v/D)^2).
    r = np.clip(2.0 * np.abs(v) / max(width_px, 1e-6), 0.0, 1.0)
    shade = 0.55 + 0.45 * np.sqrt(1.0 - r * r)
    streak = 1.0 + 0.06 * np.sin(2 * np.pi * v / max(width_px / 7.0, 1.0) + shade_phase)
    lum = (shade * streak).astype(np.float32)
    return y0, x0, alpha, lum


def paste(img, y0, x0, alpha, colour):
    """Alpha-composite ``colour`` (H, W, 3 patch or a BGR triple) into ``img`` in place."""
    h, w = alpha.shape
    H, W = img.shape[:2]
    ya, xa = max(y0, 0), max(x0, 0)
    yb, xb = min(y0 + h, H), min(x0 + w, W)
    if ya >= yb or xa >= xb:
        return
    a = alpha[ya - y0:yb - y0, xa - x0:xb - x0, None]
    col = colour if np.ndim(colour) == 1 else colour[ya - y0:yb - y0, xa - x0:xb - x0]
    img[ya:yb, xa:xb] = img[ya:yb, xa:xb] * (1 - a) + col * a


def draw_stalk(img, cx, cy, angle_deg, length_px, width_px, bgr=STALK_BGR, radius_px=None,
               weight=1.0, shade_phase=0.0):
    """Composite one stalk (possibly with partial ``weight``, for motion blur) into ``img``."""
    if radius_px is None:
        radius_px = 0.12 * width_px
    y0, x0, alpha, lum = stalk_patch(cx, cy, angle_deg, length_px, width_px, radius_px,
                                     shade_phase)
    col = lum[..., None] * np.asarray(bgr, np.float32)
    paste(img, y0, x0, alpha * np.float32(weight), col)


def draw_stalk_blurred(img, samples, length_px, width_px, bgr=STALK_BGR, shade_phase=0.0):
    """Motion blur: the time average of the stalk over the exposure, given as sub-frame
    samples ``[(cx, cy, angle_deg), ...]``. The averaged coverage and colour are composited
    once, which is what a sensor integrating over the shutter time records."""
    if len(samples) == 1:
        cx, cy, ang = samples[0]
        draw_stalk(img, cx, cy, ang, length_px, width_px, bgr, shade_phase=shade_phase)
        return
    half = 0.5 * math.hypot(length_px, width_px) + 2
    xs = [s[0] for s in samples]
    ys = [s[1] for s in samples]
    bbox = (int(math.floor(min(xs) - half)), int(math.floor(min(ys) - half)),
            int(math.ceil(max(xs) + half)) + 1, int(math.ceil(max(ys) + half)) + 1)
    acc_a = None
    acc_c = None
    for cx, cy, ang in samples:
        y0, x0, alpha, lum = stalk_patch(cx, cy, ang, length_px, width_px,
                                         0.12 * width_px, shade_phase, bbox=bbox)
        if acc_a is None:
            acc_a = np.zeros_like(alpha)
            acc_c = np.zeros(alpha.shape + (3,), np.float32)
        acc_a += alpha
        acc_c += (alpha * lum)[..., None] * np.asarray(bgr, np.float32)
    n = len(samples)
    a = acc_a / n
    col = np.where(acc_a[..., None] > 0, acc_c / np.maximum(acc_a[..., None], 1e-6), 0)
    paste(img, bbox[1], bbox[0], a, col.astype(np.float32))


def grid_paper(h, w, pitch_px, rotation_deg, rng, line_px=1.3, phase=None):
    """Coordinate paper: off-white with printed lines every ``pitch_px`` in both directions,
    rotated by ``rotation_deg`` (the paper is never pinned perfectly square)."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float64)
    a = math.radians(rotation_deg)
    u = xx * math.cos(a) + yy * math.sin(a)
    v = -xx * math.sin(a) + yy * math.cos(a)
    if phase is None:
        phase = rng.uniform(0, 1, 2)
    ink = np.zeros((h, w), np.float32)
    for coord, ph in ((u, phase[0]), (v, phase[1])):
        f = coord / pitch_px + ph
        d = np.abs(f - np.round(f)) * pitch_px          # distance to the nearest line, px
        ink = np.maximum(ink, np.clip(0.5 * line_px + 0.5 - d, 0, 1).astype(np.float32))
    # paper fibre texture: low-amplitude smoothed noise
    tex = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0), 1.5) * 0.03
    img = PAPER_BGR[None, None, :] * (1 + tex[..., None])
    img = img * (1 - 0.75 * ink[..., None]) + GRID_BGR * (0.75 * ink[..., None])
    return img.astype(np.float32)


def lighting_field(h, w, rng, strength=0.25):
    """Uneven illumination: a smooth linear gradient (one fill light off to a side) times a
    radial vignetting falloff (cos^4 law of a lens, approximated by a quadratic)."""
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    gx, gy = rng.normal(0, 1, 2)
    n = math.hypot(gx, gy) or 1.0
    g = ((xx / w - 0.5) * gx + (yy / h - 0.5) * gy) / n
    cx, cy = w * rng.uniform(0.35, 0.65), h * rng.uniform(0.35, 0.65)
    r2 = ((xx - cx) ** 2 + (yy - cy) ** 2) / (0.25 * (w * w + h * h))
    field = (1 + strength * g) * (1 - 0.6 * strength * r2)
    return field.astype(np.float32)


def finish(img, light, rng, noise_sigma=0.012, gain=1.0):
    """Apply illumination, photon/read noise and quantise to uint8 BGR."""
    out = img * (light[..., None] * gain)
    if noise_sigma > 0:
        # shot noise grows with signal, read noise does not (EMVA 1288 sensor model)
        sig = np.sqrt(noise_sigma ** 2 * (0.3 + 0.7 * np.clip(out, 0, 1)))
        out = out + rng.standard_normal(out.shape, dtype=np.float32) * sig
    return np.clip(out * 255.0 + 0.5, 0, 255).astype(np.uint8)


def jpeg_roundtrip(img_u8, quality):
    """JPEG artefacts at a given quality (what a camera's compression leaves)."""
    ok, buf = cv2.imencode(".jpg", img_u8, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    return cv2.imdecode(buf, cv2.IMREAD_COLOR)


def steel_plate(img, top_row, rng, rows=None):
    """A brushed steel plate from ``top_row`` (its top edge, may be fractional) down."""
    h, w = img.shape[:2]
    yy = np.arange(h, dtype=np.float32)[:, None]
    a = np.clip(yy - top_row + 0.5, 0, 1)                     # anti-aliased top edge
    brushed = cv2.GaussianBlur(rng.normal(0, 1, (h, w)).astype(np.float32), (0, 0),
                               sigmaX=12, sigmaY=0.6) * 0.05
    grad = 0.9 + 0.15 * np.exp(-np.maximum(yy - top_row, 0) / 6.0)  # bright bevel at the edge
    col = STEEL_BGR[None, None, :] * (grad + brushed)[..., None]
    img[:] = img * (1 - a[..., None]) + col * a[..., None]


def stalk_row(img, top_row, diameter_px, rng, x_offset=0.0):
    """A row of stalks strung together, seen end-on (discs) with their tops at ``top_row``;
    the stalk-on-stalk impact surface of the paper's Fig. 5 variant."""
    h, w = img.shape[:2]
    r = diameter_px / 2
    cy = top_row + r
    n = int(w / diameter_px) + 3
    y0 = max(int(top_row) - 2, 0)
    yy, xx = np.mgrid[y0:h, 0:w].astype(np.float64)
    for i in range(n):
        cx = x_offset + (i - 1) * diameter_px * 1.0 + rng.normal(0, 0.03 * diameter_px)
        d = np.hypot(xx - cx, yy - cy) - r
        a = coverage(d)[..., None]
        rr = np.clip(np.hypot(xx - cx, yy - cy) / r, 0, 1)
        # cut face of a stalk: pale pith inside a green rind ring
        pith = np.where(rr < 0.82, 1.0, 0.0)[..., None]
        col = (pith * np.array([0.55, 0.78, 0.80], np.float32)
               + (1 - pith) * STALK_BGR * 0.9)
        col = col * (1 - 0.1 * rr[..., None])
        img[y0:] = img[y0:] * (1 - a) + col.astype(np.float32) * a
    # below the discs: the support of the row (dark wood)
    a = np.clip(yy - (top_row + diameter_px) + 0.5, 0, 1)[..., None]
    img[y0:] = img[y0:] * (1 - a) + np.array([0.18, 0.25, 0.32], np.float32) * a
