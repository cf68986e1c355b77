"""The object of a bounce or a throw among everything that moves: chosen by its physics.

Real footage shows more than the object: the hand or tweezers that release it, its shadow
on the wall, its reflection in the plate, the arm's shadow, a second object. The largest blob
is often one of those. What singles the object out is that it flies freely: between two
contacts its centroid's image row is a parabola in time, and every free flight of one
object has the same curvature (gravity; g / (2 s fps^2) px per frame^2 once the scale ``s``
is known), while its column moves at constant speed. A hand accelerates as it likes, a
static reflection does not move, and a shadow cast on the wall moves like the object but is
darker than the background and moves in step with the object.

Pipeline:

1. every blob of every frame (``frame_blobs``; the same thresholded difference and
   sub-pixel moments as ``BounceTracker``), frames that repeat the previous one (a phone's
   frame-rate conversion) left out;
2. blobs linked into tracks by the constant-velocity prediction and a minimum-cost
   assignment per frame (Munkres 1957 via ``scipy.optimize.linear_sum_assignment``; the
   predict-then-associate step of Crocker & Grier 1996);
3. each track scored by its free flight (``free_flight``): windows of consecutive samples
   whose row is a parabola (and column a line) within the noise, all of one curvature;
   the track at gravity's curvature (scale known) with most samples in free flight wins,
   then the stronger contrast (an object's shadow flies as well, scaled, but is fainter and
   smaller). Every other track is kept with the reason it was rejected, for the overlay.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.optimize import linear_sum_assignment

G_MPS2 = 9.80665


@dataclass
class Blob:
    frame: int
    x: float
    y: float
    area: float
    length: float
    angle: float
    border: bool
    contrast: float          # mean signed difference to the background (grey levels)


@dataclass
class Candidate:
    """One linked track and what its physics says."""

    blobs: list = field(default_factory=list)
    reason: str = ""                 # why it was rejected ("" for the chosen one)
    n_flight: int = 0                # samples in free flight of the common curvature
    curvature: float = math.nan      # px per frame^2 (y = a t^2 + ...), image rows down
    g_mps2: float = math.nan         # the curvature as g at the known scale, NaN without

    def contrast_mean(self) -> float:
        return float(np.mean([b.contrast for b in self.blobs])) if self.blobs else 0.0

    def arrays(self):
        b = self.blobs
        return (np.array([q.frame for q in b], float), np.array([q.x for q in b]),
                np.array([q.y for q in b]), np.array([q.area for q in b]))


def is_repeat(frame: np.ndarray, prev: np.ndarray | None, threshold: float,
              min_area: int = 12) -> bool:
    """A frame that repeats the previous one: a phone's 30 fps stream written at 60 fps holds
    every frame twice (or encodes the second as a copy). Nothing in it differs from the
    previous frame by the detection threshold (a moving object changes at least
    ``min_area`` pixels), and it differs by less than a grey level on average."""
    if prev is None or prev.shape != frame.shape:
        return False
    d = cv2.absdiff(frame[::2, ::2], prev[::2, ::2])
    return int(np.count_nonzero(d > threshold)) < max(min_area // 4, 1) and \
        float(np.mean(d)) < 1.0


def link(frames_blobs, max_gap: int = 2, size_gate: float = 3.0,
         first_gate_frac: float = 0.2, shape=(0, 0)):
    """Tracks from per-frame blob lists: a minimum-cost assignment of the blobs of each frame
    to the tracks' constant-velocity predictions. A blob farther than the gate from every
    prediction starts a track; a track unseen for more than ``max_gap`` frames ends.
    Gate: ``size_gate`` sizes plus twice the predicted step (a bounce reverses it),
    at first (no velocity yet) ``first_gate_frac`` of the image's larger side."""
    tracks: list[list[Blob]] = []
    active: list[int] = []
    big = max(shape) if shape else 1000
    for blobs in frames_blobs:
        if not blobs:
            continue
        f = blobs[0].frame
        active = [k for k in active if f - tracks[k][-1].frame <= max_gap + 1]
        # one column per blob and one "not seen in this frame" per track (cost: its gate),
        # so a track is left unmatched rather than given a far blob that another needs
        na, nb = len(active), len(blobs)
        cost = np.full((na, nb + na), 1e9)
        for i, k in enumerate(active):
            tr = tracks[k]
            last = tr[-1]
            gap = f - last.frame
            if len(tr) >= 2 and last.frame - tr[-2].frame > 0:
                dt = last.frame - tr[-2].frame
                vx, vy = (last.x - tr[-2].x) / dt, (last.y - tr[-2].y) / dt
                px, py = last.x + vx * gap, last.y + vy * gap
                # a bounce reverses the velocity: the object lands up to (1 + e) steps away
                # from the constant-velocity prediction
                gate = size_gate * max(last.length, 4.0) + 2.0 * math.hypot(vx, vy) * gap
            else:
                px, py = last.x, last.y
                gate = max(first_gate_frac * big, size_gate * max(last.length, 4.0))
            size = max(last.length, 4.0)
            cost[i, nb + i] = gate
            for j, b in enumerate(blobs):
                d = math.hypot(b.x - px, b.y - py)
                if d <= gate:
                    # a change of size or of contrast costs as well (a hand and a ball side by
                    # side; an object and its shadow: the same motion, the opposite polarity)
                    ra = max(b.area, 1.0) / max(last.area, 1.0)
                    dc = abs(b.contrast - last.contrast) / max(abs(b.contrast) +
                                                               abs(last.contrast), 1e-6)
                    cost[i, j] = d + 0.25 * size * abs(math.log(ra)) + 0.5 * size * dc
        used = set()
        if len(active):
            ri, ci = linear_sum_assignment(cost)
            for i, j in zip(ri, ci):
                if j < nb and cost[i, j] < 1e9:
                    tracks[active[i]].append(blobs[j])
                    used.add(j)
        for j, b in enumerate(blobs):
            if j not in used:
                tracks.append([b])
                active.append(len(tracks) - 1)
    return tracks


def join_through_border(tracks, tol_px: float = 1.0, k: int = 8):
    """Tracks that left the view and came back: an object thrown above the top edge (its
    apex out of view) or out of a side is two tracks, one ending and one starting at the
    border. They are one flight when a single free-flight path (row a parabola with
    downward curvature, column a line in time) fits the last ``k`` samples of the first and
    the first ``k`` of the second within the noise (``_window_fits``' tolerance)."""
    tracks = [list(t) for t in tracks]
    changed = True
    while changed:
        changed = False
        ends = [i for i, t in enumerate(tracks) if len(t) >= 4 and t[-1].border]
        starts = [j for j, t in enumerate(tracks) if len(t) >= 4 and t[0].border]
        best = None
        for i in ends:
            A = tracks[i]
            for j in starts:
                B = tracks[j]
                if j == i or B[0].frame <= A[-1].frame + 1:
                    continue
                pts = A[-k:] + B[:k]
                t = np.array([b.frame for b in pts], float)
                x = np.array([b.x for b in pts])
                y = np.array([b.y for b in pts])
                tc = t - t.mean()
                cy = np.polyfit(tc, y, 2)
                cx = np.polyfit(tc, x, 1)
                ry = math.sqrt(float(np.mean((y - np.polyval(cy, tc)) ** 2)))
                rx = math.sqrt(float(np.mean((x - np.polyval(cx, tc)) ** 2)))
                step = float(np.median(np.hypot(np.diff(x), np.diff(y))))
                tol = max(tol_px, 0.05 * step, 2.0)   # the border cuts the blobs there
                if cy[0] > 0 and ry <= tol and rx <= tol and (best is None or ry < best[0]):
                    best = (ry, i, j)
        if best is not None:
            _, i, j = best
            tracks[i] = tracks[i] + tracks[j]
            del tracks[j]
            changed = True
    return tracks


def _window_fits(t, x, y, w: int, tol_px: float):
    """Sliding windows of ``w`` samples: (start, curvature, ok) where the row is a parabola
    and the column a straight line within ``tol_px`` rms (free flight)."""
    out = []
    n = len(t)
    step = max(w // 3, 1)
    for s in range(0, n - w + 1, step):
        tt, xx, yy = t[s:s + w], x[s:s + w], y[s:s + w]
        if tt[-1] - tt[0] > 2.5 * (w - 1) * np.median(np.diff(t)):
            continue                                 # a long gap: not one flight
        tc = tt - tt.mean()
        cy = np.polyfit(tc, yy, 2)
        cx = np.polyfit(tc, xx, 1)
        ry = yy - np.polyval(cy, tc)
        rx = xx - np.polyval(cx, tc)
        # the tolerance grows with the motion: blur and a rolling shutter move a fast
        # object's centroid by a fraction of its step
        step_px = float(np.median(np.hypot(np.diff(xx), np.diff(yy))))
        tol = max(tol_px, 0.05 * step_px)
        # and gravity must bend the path beyond the noise over the window (a held or
        # resting object is a "parabola" of any curvature within its noise)
        half = 0.5 * (tt[-1] - tt[0])
        ok = (math.sqrt(float(np.mean(ry ** 2))) <= tol
              and math.sqrt(float(np.mean(rx ** 2))) <= max(tol, 0.02 * abs(cx[0]) * w)
              and cy[0] * half * half >= tol)
        out.append((s, float(cy[0]), ok))
    return out


def free_flight(t, x, y, tol_px: float = 1.0, a_tol: float = 0.25):
    """Samples of a track in free flight of one curvature: (mask, curvature px/frame^2).

    Windows of ``w`` samples (w = max(5, n / 12), doubled until gravity bends the path
    beyond the noise within one) whose row is a parabola and column a line; their
    curvatures must agree within ``a_tol`` in log (one object, one g); gravity's
    curvature at a known scale is compared by the caller (``choose_track``).
    """
    n = len(t)
    mask = np.zeros(n, bool)
    if n < 5:
        return mask, math.nan
    # the shortest windows in which gravity bends the path beyond the noise: at a high
    # frame rate or a fine scale a few frames are a straight line, so the window doubles
    # until some window shows free flight
    w = max(5, n // 12)
    while True:
        fits = [f for f in _window_fits(t, x, y, w, tol_px) if f[2] and f[1] > 0]
        if fits or w >= n:
            break
        w = min(2 * w, n)
    if not fits:
        return mask, math.nan
    a = np.array([f[1] for f in fits])
    # the largest set of windows of one curvature: the mode of log curvature
    la = np.log(a)
    best = max(range(len(la)), key=lambda i: int(np.sum(np.abs(la - la[i]) < a_tol)))
    agree = np.abs(la - la[best]) < a_tol
    a0 = float(np.exp(np.median(la[agree])))
    for f, ok in zip(fits, agree):
        if ok:
            mask[f[0]:f[0] + w] = True
    return mask, a0


def _in_step(c: "Candidate", best: "Candidate") -> bool:
    """A track that moves with the chosen one: a shadow on the wall or a reflection is a
    projection of the object, so over the frames both are seen its row is a straight,
    increasing function of the object's row (y2 = a + k y1, k > 0, R^2 > 0.95), while the
    object travels more than its size."""
    fb = {b.frame: b for b in best.blobs}
    common = [(b, fb[b.frame]) for b in c.blobs if b.frame in fb]
    if len(common) < 5:
        return False
    y2 = np.array([p[0].y for p in common])
    y1 = np.array([p[1].y for p in common])
    size = float(np.nanmedian([p[1].length for p in common]))
    if np.ptp(y1) < 2 * max(size, 4.0) or np.std(y2) == 0:
        return False
    k, a = np.polyfit(y1, y2, 1)
    r2 = float(np.corrcoef(y1, y2)[0, 1]) ** 2
    return k > 0.2 and r2 > 0.95


def choose_track(tracks, fps: float = math.nan, mm_per_px: float = math.nan,
                 min_samples: int = 5, tol_px: float = 1.0):
    """Score every track by its free flight; returns (chosen Candidate or None, rejected).

    Rejected tracks carry their reason: static (reflection, a mark on the paper), too short,
    no free flight (a hand, tweezers), a curvature that is not gravity's at the known scale,
    the object's shadow or reflection (moves in step with it, darker or fainter), or a second
    object with less free flight.
    """
    a_exp = math.nan
    if math.isfinite(fps) and math.isfinite(mm_per_px) and fps > 0 and mm_per_px > 0:
        a_exp = G_MPS2 * 1000.0 / (2.0 * mm_per_px * fps * fps)
    cands = []
    for tr in tracks:
        c = Candidate(blobs=tr)
        t, x, y, area = c.arrays()
        size = float(np.median([b.length for b in tr if math.isfinite(b.length)] or [4.0]))
        if len(tr) < min_samples:
            c.reason = f"seen in {len(tr)} frames only"
        elif max(np.ptp(x), np.ptp(y)) < max(3.0, 0.5 * size):
            c.reason = "static (does not move: a reflection, a mark or dirt)"
        else:
            mask, a0 = free_flight(t, x, y, tol_px)
            c.n_flight = int(mask.sum())
            c.curvature = a0
            if math.isfinite(a0) and math.isfinite(a_exp):
                c.g_mps2 = G_MPS2 * a0 / a_exp
            if c.n_flight < min_samples:
                c.reason = "no free flight (moves, but not on a parabola: a hand or tweezers)"
        cands.append(c)
    flying = [c for c in cands if not c.reason]
    if not flying:
        return None, cands

    def g_ok(c):
        return not math.isfinite(c.g_mps2) or abs(c.g_mps2 / G_MPS2 - 1) < 0.25

    def strength(c):
        return float(np.median([abs(b.contrast) * b.area for b in c.blobs]))

    most = max(d.n_flight for d in flying)

    def key(c):
        # gravity first (once the scale is known), then free flight (a shadow flies as long
        # as its object: any track with most of the longest flight competes), then the
        # contrast times the area (a shadow is fainter, a reflection smaller)
        return (g_ok(c), c.n_flight >= 0.6 * most, strength(c))

    best = max(flying, key=key)
    for c in flying:
        if c is best:
            continue
        if _in_step(c, best):
            kind = "darker than the background" if c.contrast_mean() < 0 else "fainter"
            c.reason = f"moves in step with the object, {kind}: its shadow or reflection"
        elif g_ok(best) and not g_ok(c):
            c.reason = f"curvature gives g = {c.g_mps2:.1f} m/s2 at the given scale"
        else:
            c.reason = (f"a second moving object, less free flight or contrast "
                        f"({c.n_flight} frames in flight against {best.n_flight})")
    return best, [c for c in cands if c is not best]
