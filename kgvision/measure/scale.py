"""Pixel scale from the coordinate paper behind the bounce: grid pitch and rotation.

The grid's lines make sharp peaks in the 2-D Fourier spectrum at spatial frequency 1/pitch
along the two line normals (Gonzalez & Woods, Digital Image Processing, 4th ed., sec. 4.11).
The coarse peak from the FFT is refined off the bin grid by maximising the discrete-time
Fourier transform magnitude |sum I(x) exp(-2 pi i f.x)| (the maximum-likelihood frequency
estimator of a sinusoid in white noise, Rife & Boorstyn 1974).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import optimize

from kgvision.errors import MeasurementFailure


@dataclass(frozen=True)
class GridScale:
    pitch_px: float
    pitch_px_u: float
    rotation_deg: float         # rotation of the grid lines from the image axes, (-45, 45]
    mm_per_px: float
    mm_per_px_u: float
    flags: tuple = ()
    # pitches (px) of every line family the paper shows, coarsest first when it has a
    # hierarchy (bold lines over fine ones); ``pitch_px`` is the finest's
    families: tuple = ()


def _dtft_mag(img: np.ndarray, xs: np.ndarray, ys: np.ndarray, f: np.ndarray) -> float:
    # separable: sum_y e^{-i fy y} sum_x I e^{-i fx x}, with real matrix-vector products
    ax = 2 * np.pi * f[0] * xs
    ay = 2 * np.pi * f[1] * ys
    rc, rs = img @ np.cos(ax), img @ np.sin(ax)
    cy, sy = np.cos(ay), np.sin(ay)
    re = cy @ rc - sy @ rs
    im = -(sy @ rc + cy @ rs)
    return float(math.hypot(re, im))


def _refine(img, xs, ys, f0, step):
    res = optimize.minimize(lambda f: -_dtft_mag(img, xs, ys, f), f0, method="Nelder-Mead",
                            options={"xatol": step * 1e-3, "fatol": 1e-9, "maxfev": 200,
                                     "initial_simplex": [f0, f0 + [step, 0], f0 + [0, step]]})
    return res.x, -res.fun


def _is_local_peak(imgw: np.ndarray, f: np.ndarray) -> bool:
    """Whether the windowed spectrum peaks at ``f`` along its direction: a period that the
    image really holds is a maximum over its neighbours one bin (1 / side) either way; in a
    small view the Hann window's leakage from the fundamental and from the illumination
    fills the low bins too, but falls off monotonically there, with no peak of its own."""
    h, w = imgw.shape
    xs, ys = np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)
    f = np.asarray(f, dtype=np.float64)
    fn = float(np.hypot(*f))
    d = f / fn * (1.0 / max(h, w))
    a = _dtft_mag(imgw, xs, ys, f)
    return a > 1.1 * max(_dtft_mag(imgw, xs, ys, f - d), _dtft_mag(imgw, xs, ys, f + d))


def find_grid_scale(image: np.ndarray, grid_mm: float, min_pitch_px: float = 4.0,
                    mask: np.ndarray | None = None,
                    max_size: int = 640) -> GridScale | MeasurementFailure:
    """Find the coordinate paper's line pitch (px) and rotation; mm per pixel = grid_mm / pitch.

    Parameters
    ----------
    image : (M, N) ndarray
        A frame without the stalk (e.g. a background model).
    grid_mm : float
        Pitch of the paper's lines in mm (runs.csv ``grid_mm``).
    mask : (M, N) bool ndarray, optional
        Pixels to use (True); e.g. exclude the plate.
    max_size : int
        Larger images are cropped to their central ``max_size`` square (tens of grid periods
        give the pitch to ~1e-4; more only costs time).
    """
    img = np.asarray(image, dtype=np.float64)
    if img.ndim == 3:
        img = img.mean(axis=2)
    h, w = img.shape
    if h > max_size or w > max_size:
        y0, x0 = max((h - max_size) // 2, 0), max((w - max_size) // 2, 0)
        img = img[y0:y0 + max_size, x0:x0 + max_size]
        if mask is not None:
            mask = mask[y0:y0 + max_size, x0:x0 + max_size]
        h, w = img.shape
    if mask is not None:
        fill = np.median(img[mask]) if mask.any() else img.mean()
        img = np.where(mask, img, fill)
    # flatten the illumination, then a window against leakage from the image edges
    img = img - cv2.GaussianBlur(img, (0, 0), sigmaX=max(h, w) / 20)
    win = np.outer(np.hanning(h), np.hanning(w))
    imgw = img * win
    spec = np.abs(np.fft.rfft2(imgw))
    fy = np.fft.fftfreq(h)[:, None]
    fx = np.fft.rfftfreq(w)[None, :]
    fr = np.hypot(fx, fy)
    valid = (fr > 1.0 / (min(h, w) / 3)) & (fr < 1.0 / min_pitch_px)
    spec = np.where(valid, spec, 0.0)
    if spec.max() <= 0:
        return MeasurementFailure("no grid found: image too small for the grid pitch")
    iy, ix = np.unravel_index(np.argmax(spec), spec.shape)
    f_peak = np.array([fx[0, ix], fy[iy, 0]])
    # the strongest peak may be a harmonic of thin lines: take the lowest sub-harmonic present
    noise = np.median(spec[valid])
    peak = spec[iy, ix]
    if peak < 8 * noise:
        return MeasurementFailure(f"no grid found: spectral peak only {peak / noise:.1f}x "
                                  "the background (is the coordinate paper visible?)")
    best = f_peak
    for m in (5, 4, 3, 2):
        fsub = f_peak / m
        if np.hypot(*fsub) <= 1.0 / (min(h, w) / 3):
            continue
        jx = int(round(abs(fsub[0]) * w)) if fsub[0] >= 0 else None
        if jx is None:
            fsub = -fsub
            jx = int(round(fsub[0] * w))
        jy = int(round(fsub[1] * h)) % h
        nb = spec[max(jy - 1, 0):jy + 2, max(jx - 1, 0):jx + 2]
        if nb.size and nb.max() > 0.25 * peak and _is_local_peak(imgw, fsub):
            best = fsub
            break
    f1 = best
    f2 = np.array([-f1[1], f1[0]])   # the perpendicular family of lines
    if f2[0] < 0:
        f2 = -f2
    ys = np.arange(h, dtype=np.float64)
    xs = np.arange(w, dtype=np.float64)
    step = 0.5 / max(h, w)
    pitches, angles, fs = [], [], []
    for f0 in (f1, f2):
        # refine on a harmonic when present: its frequency error divides by the order
        f, mag1 = _refine(imgw, xs, ys, f0, step)
        order = 1
        for m in (4, 3, 2):
            if np.hypot(*(m * f)) < 0.5 / 1.2 and _dtft_mag(imgw, xs, ys, m * f) > 0.3 * mag1:
                order = m
                break
        if order > 1:
            fm, _ = _refine(imgw, xs, ys, order * f, step)
            f = fm / order
        fn = np.hypot(*f)
        fs.append(f)
        pitches.append(1.0 / fn)
        angles.append(math.degrees(math.atan2(f[1], f[0])))
    # a line hierarchy (bold lines every 5 or 10 fine ones): the period found is the bold
    # lines'; grid_mm is the pitch of the finest family resolved (``_hierarchy``). Each
    # direction by its own count: in a view a few bold periods tall the refinement can
    # settle on four fine lines instead of five, and the fine pitch is still the period
    # over the count it holds
    chains = [_hierarchy(imgw, xs, ys, f, min_pitch_px) for f in fs]
    chain = chains[0]
    period = pitches[0]
    pitches = [p / c[-1] for p, c in zip(pitches, chains)]
    # spread of the pitch over image quarters: the uncertainty of one pitch estimate, each
    # quarter refined at the finest family's frequency (a quarter of a small view holds too
    # few bold periods to refine theirs)
    m1 = chains[0][-1]
    quarter = []
    for sy in (slice(0, h // 2), slice(h // 2, h)):
        for sx in (slice(0, w // 2), slice(w // 2, w)):
            sub = img[sy, sx]
            sw = sub * np.outer(np.hanning(sub.shape[0]), np.hanning(sub.shape[1]))
            fq, _ = _refine(sw, xs[: sub.shape[1]], ys[: sub.shape[0]], m1 * fs[0], step * 2)
            quarter.append(1.0 / np.hypot(*fq))
    pitch = float(np.mean(pitches))
    flags = []
    if abs(pitches[0] - pitches[1]) > 0.01 * pitch:
        flags.append("grid_not_square")
    u = float(np.std(quarter, ddof=1) / 2.0) if len(quarter) > 1 else 0.0
    u = max(u, abs(pitches[0] - pitches[1]) / 2, 1e-4 * pitch)
    rot = ((angles[0] + 45.0) % 90.0) - 45.0
    mpp = grid_mm / pitch
    return GridScale(pitch_px=pitch, pitch_px_u=u, rotation_deg=rot, mm_per_px=mpp,
                     mm_per_px_u=mpp * u / pitch, flags=tuple(flags),
                     families=tuple(period / k for k in chain))


def _hierarchy(imgw, xs, ys, f0, min_pitch_px: float) -> tuple:
    """How many lines of each family one period ``1/|f0|`` holds: (1,) for paper of one
    line family, (1, 5) for bold lines every 50 mm over 10 mm lines, (1, 2, 10) for a
    1-5-10 mm hierarchy; the last is the finest family.

    The period's Fourier series has harmonics k f0; lines of a finer family every m-th of
    the period add to the harmonics k = m, 2m, 3m, ... only (Gonzalez & Woods, sec. 4.11:
    a periodic pattern's spectrum is its period's harmonics), so those stand out: over
    their neighbours k +- 1 (median ratio above 1.5; the bold lines' excess alone has a
    smooth envelope) and over the harmonics of the coarser family that are not theirs."""
    fn = float(np.hypot(*f0))
    kmax = int(min(30, 0.42 / fn))
    chain = [1]
    if kmax < 4:
        return tuple(chain)
    mag = np.array([_dtft_mag(imgw, xs, ys, k * np.asarray(f0)) for k in range(1, kmax + 1)])
    for m in (2, 4, 5, 10, 20):
        best = chain[-1]
        if m % best or fn * m > 1.0 / min_pitch_px:
            continue
        mult = np.arange(m, kmax + 1, m)
        r = [mag[k - 1] / max(mag[k - 2], mag[k], 1e-12) for k in mult if k + 1 <= kmax]
        if len(r) < 2 or float(np.median(r)) <= 1.5:
            continue
        coarse = [k for k in range(best, kmax + 1, best) if k % m and k > 1]
        if coarse and np.mean(mag[mult - 1]) <= 1.5 * np.mean(mag[np.array(coarse) - 1]):
            continue
        chain.append(m)
    return tuple(chain)


@dataclass(frozen=True)
class Scale:
    """The pixel scale of a run in the drop plane, where it came from, and the other
    readings a grid's line hierarchy allows (for the gravity check to choose among)."""

    mm_per_px: float
    mm_per_px_u: float
    source: str                 # "mm_per_px", "scale_bar", "grid", "gravity"
    flags: tuple = ()
    grid: GridScale | None = None
    alternatives: tuple = ()    # mm/px if grid_mm belonged to another line family


SCALE_BAR = ("scale_x1_px", "scale_y1_px", "scale_x2_px", "scale_y2_px", "scale_mm")


def parallax_factor(camera_distance_mm: float, grid_offset_mm: float) -> float:
    """Scale of the drop plane over the scale of the paper behind it.

    Pinhole camera (Hartley & Zisserman, Multiple View Geometry, 2nd ed., sec. 6.1): a
    length L at distance Z from the centre of projection spans f L / Z pixels, so one pixel
    covers Z / f mm there. The paper lies ``grid_offset_mm`` behind the drop plane, at
    Z = d + offset, the drop plane at Z = d: mm per pixel in the drop plane is the paper's
    times d / (d + offset) (pixels per mm: times (d + offset) / d). 1 for blank cells."""
    d, off = camera_distance_mm, grid_offset_mm
    if not (math.isfinite(d) and math.isfinite(off)) or off == 0:
        return 1.0
    return d / (d + off)


def resolve_scale(num, image: np.ndarray | None = None) -> Scale | MeasurementFailure | None:
    """The scale a run's runs.csv and background give, in order of directness:
    ``mm_per_px`` (stated), a scale bar (two pixel points and the length between them,
    ``scale_x1_px, scale_y1_px, scale_x2_px, scale_y2_px, scale_mm``), coordinate paper
    (``grid_mm``, pitch from the image). None when there is none (then gravity at the
    known frame rate gives it, ``kgvision.measure.bounce``). ``num(name)`` reads a
    numeric column (NaN when blank). A scale bar or paper behind the drop plane is
    corrected by ``parallax_factor(camera_distance_mm, grid_offset_mm)``."""
    k = parallax_factor(num("camera_distance_mm"), num("grid_offset_mm"))
    flags = ("parallax_corrected",) if k != 1.0 else ()
    s = num("mm_per_px")
    if math.isfinite(s) and s > 0:
        return Scale(s, 0.0, "mm_per_px")
    bar = [num(c) for c in SCALE_BAR]
    if all(math.isfinite(v) for v in bar):
        L = math.hypot(bar[2] - bar[0], bar[3] - bar[1])
        if L < 10 or bar[4] <= 0:
            return MeasurementFailure(f"scale bar too short: its two points are {L:.1f} px "
                                      f"apart for {bar[4]:g} mm (columns "
                                      f"{', '.join(SCALE_BAR)})")
        s = bar[4] / L * k
        # each end read to +-0.5 px (uniform: 0.29 px standard uncertainty), two ends
        u = s * math.sqrt(2) * 0.5 / math.sqrt(3) / L
        return Scale(s, u, "scale_bar", flags)
    g = num("grid_mm")
    if math.isfinite(g) and g > 0 and image is not None:
        sc = find_grid_scale(image, g)
        if not sc:
            return sc
        alts = tuple(g / p * k for p in sc.families if abs(p - sc.pitch_px) > 0.01 * p)
        return Scale(sc.mm_per_px * k, sc.mm_per_px_u * k, "grid", sc.flags + flags, sc, alts)
    return None


@dataclass(frozen=True)
class RowRuler:
    """The paper's lines along one image column read as a ruler: ``count(y)`` is the
    number of finest-family periods from row 0 to row ``y`` (a cubic in the row), so a
    height between two rows is ``(count(y2) - count(y1)) * grid_mm`` on the paper. It
    carries what one pitch cannot: the lens's distortion and the perspective of a camera
    pitched off square stretch the rows unevenly, up to a percent between the top and the
    bottom of a view."""

    coef: tuple                 # numpy.polyfit order: count(y) = polyval(coef, y)
    rows: tuple                 # (first, last) row where the lines were read
    pitch_px: float             # the period the ruler is expressed in (the grid's pitch)

    def count(self, y):
        """The cubic over the rows where the lines were read, continued straight (its value
        and slope at the last row read) beyond them: a cubic extrapolated toward the plate
        bends the rows of the contact."""
        c = np.asarray(self.coef)
        y = np.asarray(y, float)
        lo, hi = float(self.rows[0]), float(self.rows[1] - 1)
        d = np.polyder(c)
        inner = np.polyval(c, np.clip(y, lo, hi))
        return inner + np.where(y < lo, (y - lo) * np.polyval(d, lo), 0.0) \
            + np.where(y > hi, (y - hi) * np.polyval(d, hi), 0.0)

    def rectify(self, y):
        """Rows in a view of uniform scale ``pitch_px`` px per period (row 0 kept)."""
        return (self.count(y) - self.count(0.0)) * self.pitch_px

    def unrectify(self, yr):
        """The inverse of ``rectify`` (the count is monotonic over the view)."""
        ys = np.linspace(min(self.rows[0], 0) - 50, self.rows[1] + 200, 4000)
        return np.interp(np.asarray(yr, float), self.rectify(ys), ys)


def row_ruler(image: np.ndarray, x_col: float, pitch_px: float, half_width: int = 6,
              degree: int = 3) -> RowRuler | None:
    """The grid's local phase down the column ``x_col`` of a background image.

    The rows of a narrow strip (``2 half_width + 1`` columns about ``x_col``: a grid turned
    by a degree blurs its lines by a quarter pixel there, symmetrically) are averaged to a
    profile; its analytic component at the finest pitch, from a complex Gabor filter
    (Gabor 1946, J. IEE 93:429; local phase as in Fleet & Jepson 1990, IJCV 5:77), gives
    the phase row by row, unwrapped over the longest run where the lines show. A cubic in
    the row through that phase, weighted by its amplitude, is the ruler (radial lens
    distortion and a pitched camera are smooth in the row). None where the strip shows no
    lines or the phase does not advance at about 1/pitch_px per row."""
    img = np.asarray(image, np.float64)
    if img.ndim == 3:
        img = img.mean(axis=2)
    h, w = img.shape
    P = float(pitch_px)
    if not (math.isfinite(x_col) and math.isfinite(P)) or P < 3 or h < 8 * P:
        return None
    c0 = int(round(min(max(x_col, half_width), w - 1 - half_width)))
    prof = img[:, c0 - half_width:c0 + half_width + 1].mean(axis=1)
    prof = prof - cv2.GaussianBlur(prof[:, None], (1, 0), sigmaX=1, sigmaY=2 * P).ravel()
    sig = 1.5 * P
    k = np.arange(-int(4 * sig), int(4 * sig) + 1, dtype=np.float64)
    g = np.exp(-0.5 * (k / sig) ** 2) * np.exp(2j * np.pi * k / P)
    z = np.convolve(prof, g[::-1].conj(), mode="same")
    amp = np.abs(z)
    edge = len(k) // 2
    ok = np.zeros(h, bool)
    ok[edge:h - edge] = True
    ref = float(np.percentile(amp[ok], 75)) if ok.any() else 0.0
    ok &= amp > 0.35 * ref
    # the longest run of rows that show the lines
    best, run0 = (0, 0), None
    for i in range(h + 1):
        if i < h and ok[i]:
            run0 = i if run0 is None else run0
        elif run0 is not None:
            if i - run0 > best[1] - best[0]:
                best = (run0, i)
            run0 = None
    r0, r1 = best
    if r1 - r0 < 6 * P:
        return None
    ys = np.arange(r0, r1, dtype=np.float64)
    ph = np.unwrap(np.angle(z[r0:r1])) / (2 * np.pi)
    coef = np.polyfit(ys, ph, degree, w=amp[r0:r1])
    slope = np.polyval(np.polyder(coef), ys)
    if not (np.all(slope > 0.8 / P) and np.all(slope < 1.25 / P)):
        return None
    return RowRuler(tuple(float(c) for c in coef), (int(r0), int(r1)), P)
