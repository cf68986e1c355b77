"""Overlays: one PNG per run drawing what was detected on the media, to check a measurement
by eye (bounce track and events, pile edges and flank lines, throw points and fitted curve,
slope plate line and stalk path). Failed runs get the media with the reason written on it."""
from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from kgvision import io as kio

RED, GREEN, BLUE, YELLOW, CYAN, MAGENTA, WHITE = ((0, 0, 255), (0, 180, 0), (255, 140, 40),
                                                  (0, 220, 255), (255, 255, 0), (255, 0, 255),
                                                  (255, 255, 255))
GREY = (150, 150, 150)


def _bgr(img):
    if img is None:
        return np.full((240, 320, 3), 40, np.uint8)
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if img.ndim == 2 else img.copy()


def _text(img, lines, org=(8, 18), color=WHITE):
    scale = max(img.shape[1] / 1100.0, 0.4)
    font = cv2.FONT_HERSHEY_SIMPLEX
    # the first line's box must start inside the image (a large image's text is taller)
    th0 = cv2.getTextSize("Hg", font, scale, 1)[0][1]
    y = max(org[1], th0 + 4)
    for s in lines:
        (tw, th), base = cv2.getTextSize(s, font, scale, 1)
        x0, y0 = org[0] - 3, y - th - 3
        roi = img[max(y0, 0):y + base + 2, max(x0, 0):org[0] + tw + 3]
        roi[:] = (roi * 0.35).astype(img.dtype)        # darkened box behind the text
        cv2.putText(img, s, (org[0], y), font, scale, color, 1, cv2.LINE_AA)
        y += th + base + 6


def _below(img, lines, color=WHITE, above: bool = False) -> np.ndarray:
    """The image with a dark panel under it (``above``: over it) holding ``lines``: text
    over a wide view would hide what was detected (the throw's outlet and first points, the
    pile's top) and the record's own text beside it."""
    scale = max(img.shape[1] / 1100.0, 0.4)
    (_, th), base = cv2.getTextSize("Hg", cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
    cw = cv2.getTextSize("abcdefghij", cv2.FONT_HERSHEY_SIMPLEX, scale, 1)[0][0] / 10
    lines = [part for s in lines for part in _wrap(s, max(int(img.shape[1] / cw) - 4, 20))]
    panel = np.full((len(lines) * (th + base + 6) + 12, img.shape[1], 3), 30, np.uint8)
    _text(panel, lines, color=color)
    return np.vstack([panel, img] if above else [img, panel])


def _wrap(text: str, width: int) -> list:
    words, out, cur = text.split(), [], ""
    for wd in words:
        if cur and len(cur) + len(wd) + 1 > width:
            out.append(cur)
            cur = "   "
        cur = (cur + " " + wd) if cur.strip() else cur + wd
    return out + [cur] if cur.strip() else out or [""]


def _pt(x, y):
    return int(round(x)), int(round(y))


def _draw_rejected(img, details, max_tracks: int = 6) -> list:
    """The tracks that moved but were not taken (a hand, a shadow, a reflection), in
    magenta, numbered; returns the legend lines with each one's reason."""
    lines = []
    rej = sorted(details.get("rejected") or [], key=lambda r: -len(r[0]))[:max_tracks]
    for k, (pts, reason) in enumerate(rej, start=1):
        p = np.round(np.asarray(pts, float)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(img, [p], False, MAGENTA, 1, cv2.LINE_AA)
        x0, y0 = p[0, 0]
        cv2.putText(img, f"r{k}", (int(x0) + 4, int(y0) - 4), cv2.FONT_HERSHEY_SIMPLEX,
                    max(img.shape[1] / 1400.0, 0.4), MAGENTA, 1, cv2.LINE_AA)
        lines.append(f"r{k} rejected: {reason}")
    return lines


def draw_bounce(rec, details) -> np.ndarray:
    img = _bgr(details.get("background"))
    rejected = _draw_rejected(img, details)
    x, y, _ang, found, _border = details["track"]
    pv = rec.provenance
    # frames in the fit (fall and first rebound) in cyan, the others (held, later bounces,
    # at rest) in grey: the heights come from the cyan ones only
    f0, f1 = pv.get("frames_fit", (0, len(x) - 1))
    pts = [(_pt(a, b), f0 <= i <= f1) for i, (a, b, f) in enumerate(zip(x, y, found)) if f]
    for (p0, u0), (p1, _) in zip(pts[:-1], pts[1:]):
        cv2.line(img, p0, p1, YELLOW if u0 else GREY, 1, cv2.LINE_AA)
    for p, used in pts[::max(len(pts) // 60, 1)]:
        cv2.circle(img, p, 2, CYAN if used else GREY, -1, cv2.LINE_AA)
    w = img.shape[1]
    xc = float(np.nanmedian(x[found])) if found.any() else w / 2
    for key, col, name in (("y_release_px", GREEN, "release"), ("y_contact_px", RED, "contact"),
                           ("y_apex_px", BLUE, "apex")):
        yy = pv.get(key)
        if yy is None or not math.isfinite(yy):
            continue
        cv2.line(img, _pt(xc - 60, yy), _pt(xc + 60, yy), col, 2, cv2.LINE_AA)
        _text(img, [name], org=(int(xc + 65), int(yy) + 5))
    # the numbers go on a panel beside the frame: text over the view would hide the track
    # and the release line near the top
    panel = np.full((img.shape[0], 300, 3), 30, np.uint8)
    _text(panel, [rec.run_id, f"H0 {rec.H0_mm:.2f} +- {rec.H0_mm_u:.2f} mm",
                f"H1 {rec.H1_mm:.2f} +- {rec.H1_mm_u:.2f} mm",
                f"e {rec.e:.4f} +- {rec.e_u:.4f}",
                f"{rec.mm_per_px:.4f} +- {rec.mm_per_px_u:.4f} mm/px",
                f"g_fit {pv.get('g_fit_mps2', math.nan):.2f} m/s2",
                "lines: centroid rows (not the plate)",
                "cyan: frames fitted, grey: not used"]
          + ([";".join(rec.flags)] if rec.flags else []))
    out = np.hstack([img, panel])
    return _below(out, rejected) if rejected else out


def draw_pile(rec, details) -> np.ndarray:
    img = _bgr(details.get("image"))
    pv = rec.provenance
    for side, col in (("left", RED), ("right", BLUE)):
        e = pv.get("edge_" + side)
        inl = pv.get("inliers_" + side)
        if e is not None:
            for (px, py), ok in zip(e, inl):
                cv2.circle(img, _pt(px, py), 1, col if ok else YELLOW, -1)
        (x0, y0), (x1, y1) = pv[side + "_line"]
        # extend the fitted line from the plate to the apex
        dx, dy = x1 - x0, y1 - y0
        base, top = pv["base_row"], pv["top_row"]
        if abs(dy) > 1e-9:
            xa = x0 + (base - y0) * dx / dy
            xb = x0 + (top - y0) * dx / dy
            cv2.line(img, _pt(xa, base), _pt(xb, top), GREEN, 2, cv2.LINE_AA)
    cv2.line(img, (0, int(pv["base_row"])), (img.shape[1] - 1, int(pv["base_row"])), MAGENTA, 1)
    lo, hi = rec.angle_ci95_deg
    return _below(img, [rec.run_id, f"left {rec.angle_left_deg:.2f} deg  right "
                f"{rec.angle_right_deg:.2f} deg",
                f"mean {rec.angle_deg:.2f} deg (95% CI {lo:.2f}-{hi:.2f})",
                "green: fitted flank lines; red/blue: edge points used,",
                "yellow: edge points left out; magenta: plate level"]
          + ([";".join(rec.flags)] if rec.flags else []))


def draw_throw(rec, details) -> np.ndarray:
    img = _bgr(details.get("image"))
    rejected = _draw_rejected(img, details)
    c = rec.conditions
    s = float(c["mm_per_px"])
    ox, oy, fy = float(c["outlet_x_px"]), float(c["outlet_y_px"]), float(c["floor_y_px"])
    cv2.line(img, (0, int(round(fy))), (img.shape[1] - 1, int(round(fy))), MAGENTA, 1)
    cv2.drawMarker(img, _pt(ox, oy), GREEN, cv2.MARKER_CROSS, 16, 2)
    if rec.poly_coef:
        xl = rec.provenance.get("x_landing_mm", float(np.max(rec.x_mm)))
        xs = np.linspace(0.0, xl, 200)
        ys = np.polyval(rec.poly_coef, xs)
        poly = np.stack([ox + xs / s, oy - ys / s], 1)
        cv2.polylines(img, [np.round(poly).astype(np.int32)], False, GREEN, 1, cv2.LINE_AA)
        cv2.drawMarker(img, _pt(ox + xl / s, fy), RED, cv2.MARKER_TILTED_CROSS, 14, 2)
    for px, py in rec.provenance.get("points_px", []):
        cv2.circle(img, _pt(px, py), 3, YELLOW, 1, cv2.LINE_AA)
    extra = []
    if math.isfinite(rec.launch_speed_mps):
        extra = [f"launch {rec.launch_speed_mps:.3f} m/s at {rec.launch_angle_deg:.2f} deg"]
    return _below(img, [rec.run_id,
                        f"distance {rec.distance_mm:.1f} +- {rec.distance_mm_u:.1f} mm",
                *extra, "yellow: detections; green: fitted curve, outlet (+);",
                "red x: landing-level crossing; magenta: landing level"]
          + ([";".join(rec.flags)] if rec.flags else []) + rejected)


def draw_slope(rec, details) -> np.ndarray:
    img = _bgr(details.get("image"))
    pv = rec.provenance
    if pv.get("method") == "video":
        lines = pv.get("lines", [])
        fps = float(pv.get("fps", 30.0))
        k = int(round(rec.t_onset_s * fps)) if math.isfinite(rec.t_onset_s) else 0
        k = min(max(k, 0), len(lines) - 1)
        w = img.shape[1]
        for idx, col in ((k, RED),):
            if 0 <= idx < len(lines) and lines[idx] is not None:
                a, b = lines[idx]
                cv2.line(img, _pt(0, a), _pt(w - 1, a + b * (w - 1)), col, 1, cv2.LINE_AA)
        st = [p for p in pv.get("stalk_px", []) if p is not None]
        for p in st[::max(len(st) // 80, 1)]:
            cv2.circle(img, _pt(*p), 1, YELLOW, -1)
        hp = pv.get("hinge_px")
        if hp is not None:
            cv2.drawMarker(img, _pt(*hp), GREEN, cv2.MARKER_CROSS, 14, 2)
        _text(img, [rec.run_id, f"onset {rec.t_onset_s:.2f} s at {rec.angle_deg:.2f} deg",
                    f"mu {rec.mu:.4f}", "red: plate line at the onset (frame shown)"])
    else:
        _text(img, [rec.run_id, f"instrument: {rec.angle_deg:.2f} deg  mu {rec.mu:.4f}",
                    "angle from runs.csv (angle_deg), not measured from this image"])
    return img


def draw_failure(run, failure, details=None) -> np.ndarray:
    rec = (failure.details or {}).get("record")
    img = None
    if rec is not None and details:
        # a record the plausibility gate refused: what was measured, with the reason
        try:
            img = _DRAW[run.test](rec, details)
        except (KeyError, TypeError, ValueError):
            img = None
    if img is None:
        try:
            img = _bgr(kio.read_image(run.media, gray=False))
        except Exception:   # noqa: BLE001 - unreadable media still gets a picture of it
            img = _bgr(None)
        if details and details.get("rejected") and img.ndim == 3:
            legend = _draw_rejected(img, details)
            img = _below(img, legend)
    # the reason in a panel above the picture, wrapped to its width: over it, the text hid
    # the record's own lines and the track
    img = _below(img, [f"{run.run_id}: FAILED", failure.message], color=(80, 80, 255),
                 above=True)
    cv2.rectangle(img, (0, 0), (img.shape[1] - 1, img.shape[0] - 1), RED, 4)
    return img


def draw_roll(rec, details):
    """The frame at the onset of rolling, the plate angle there written on it."""
    img = details.get("image")
    if img is None:
        img = np.zeros((240, 320, 3), np.uint8)
    img = img.copy()
    cv2.putText(img, f"roll onset {rec.roll_onset_deg:.2f} +- {rec.roll_onset_deg_u:.2f} deg "
                f"({rec.conditions.get('surface', '')})", (10, 24), cv2.FONT_HERSHEY_SIMPLEX,
                0.6, (40, 40, 220), 2, cv2.LINE_AA)
    return img


_DRAW = {"bounce": draw_bounce, "pile": draw_pile, "throw": draw_throw, "slope": draw_slope,
         "roll": draw_roll}


def draw_overlay(run, result, details) -> np.ndarray:
    """The overlay image (BGR) of one run's record or failure."""
    if not result:
        return draw_failure(run, result, details)
    if run.test == "slope" and "image" not in details:
        details = dict(details, image=kio.read_image(run.media, gray=False))
    return _DRAW[run.test](result, details)


def write_overlay(path, run, result, details) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), draw_overlay(run, result, details))
    return path
