"""Bounce: track the stalk's centroid in high-speed frames, find release, first contact and the
apex after the first bounce; ``H0``, ``H1`` and ``e = sqrt(H1/H0)`` (paper Eq. 3).

Pipeline (streamed; one frame in memory at a time):

1. ``background_model(samples)``: per-pixel median of frames spread over the video (the stalk
   is elsewhere in most of them) and the sensor noise from the median absolute deviation.
2. ``BounceTracker.update(frame)``: difference to the background, threshold, largest blob,
   soft-weighted image moments (sub-pixel centroid; orientation from the second central moments,
   Hu 1962), after the first detection only in a region of interest around the predicted
   position (cv2 operations, no Python loops over pixels).
3. ``analyse_track(track, ...)``: between release and the first contact, and between the first
   and the second contact, the centroid is in free flight, so its image row is a parabola in
   time with one common curvature g/(2 mm_per_px fps^2).  A joint least-squares fit of both
   segments gives the sub-frame contact (intersection of the parabolas), the release point (the
   vertex of the fall parabola: release from rest) and the apex (vertex of the rebound parabola).
   Frames in contact (above the parabolas) are left out; flags name the trials whose apex is
   not the free rebound of the first contact.
4. ``clean_background(samples, index, track, bg)``: the median again without the pixels the
   first pass found the stalk on (a stalk that stays near one place is in the plain median).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from kgvision.errors import MeasurementFailure
from kgvision.measure._common import nanmedian_axis0
from kgvision.records import BounceRecord

G_MPS2 = 9.80665


@dataclass
class Background:
    image: np.ndarray        # uint8 median background (at the samples' median brightness)
    noise: float             # sensor noise sigma, grey levels (MAD of the sample residuals)
    threshold: float         # difference threshold for the stalk
    shaky: bool = False      # the camera shook: frames are registered to the background


# pixels sampled for the per-frame gain and noise estimates: a regular sparse grid of a few
# thousand pixels (the stalk covers a few percent of the view; medians ignore it)
_N_SAMPLE = 4096

# flags that make a drop's H1 not measurable (docs/lab_format.md, Conventions): the calibration
# leaves such a drop out on both sides, lab and simulation (pipelines.cli_calibrate)
NOT_MEASURABLE_FLAGS = ("no_free_rebound", "long_contact")


def _sample_index(shape, n: int = _N_SAMPLE) -> np.ndarray:
    h, w = shape[:2]
    step = max(int(math.sqrt(h * w / n)), 1)
    yy, xx = np.mgrid[step // 2:h:step, step // 2:w:step]
    return (yy * w + xx).ravel()


def frame_gain(frame: np.ndarray, ref: np.ndarray, index: np.ndarray) -> float:
    """Brightness of ``frame`` relative to ``ref``: median pixel ratio over sparse pixels.

    AC lamps flicker at twice the mains frequency and exposures drift: the whole frame
    brightens or dims by a few percent, far more than the sensor noise. The illumination is a
    factor on the scene's reflectance (flat-field model, Russ, The Image Processing Handbook,
    ch. 4), so one gain per frame, fitted by the median of the ratios (robust to the few
    pixels the stalk covers), removes it before the background difference is thresholded.
    """
    f = frame.ravel()[index].astype(np.float32)
    r = ref.ravel()[index].astype(np.float32)
    ok = r > 20                                 # ratios of dark pixels are mostly noise
    if ok.sum() < 16:
        return 1.0
    return float(np.median(f[ok] / r[ok]))


def _mad_sigma(res) -> float:
    """Gaussian sigma from the median absolute deviation (1.4826 MAD, Hampel 1974)."""
    res = np.asarray(res, np.float32)
    return 1.4826 * float(np.median(np.abs(res - np.median(res))))


def _gray_stack(samples) -> np.ndarray:
    """Sampled frames as one (n, H, W) grey array."""
    s = np.asarray(samples)
    if s.ndim == 4:
        s = np.stack([cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) for f in s])
    return s


def _gains(samples: np.ndarray, index: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Each sample's brightness against ``ref`` (the reference's values at the sparse pixels
    ``index``): the median ratio over pixels bright enough to compare (lamp flicker)."""
    n = len(samples)
    ok = ref > 20
    if ok.sum() < 16:
        return np.ones(n, np.float32)
    return np.median(samples.reshape(n, -1)[:, index][:, ok] / ref[ok], axis=1
                     ).astype(np.float32)


def _band_rows(n: int, w: int) -> int:
    """Rows per band for per-pixel medians over n samples (about 2 MB of float32 a band)."""
    return max(1, (1 << 21) // max(n * w * 4, 1))


def background_model(samples: np.ndarray, k_sigma: float = 5.0,
                     min_threshold: float = 10.0) -> Background:
    """Median background of sampled frames (n, H, W), each first brought to the samples'
    common brightness (lamp flicker), the sensor noise (MAD of the residuals) and the
    threshold ``max(k_sigma * noise, min_threshold)``."""
    samples = _gray_stack(samples)
    if len(samples) <= 1:
        return Background(samples[0].copy(), 2.0, max(k_sigma * 2.0, min_threshold))
    n, h, w = samples.shape
    shaky = False
    if n >= 3:
        # a shaking camera (a textured view whose samples are shifted against their
        # median by more than a pixel): each sample registered onto the median (twice:
        # the first median is blurred by the shake) before the median that is kept, and
        # every frame registered when tracked (``track_objects``)
        ref = np.median(samples, axis=0).astype(np.uint8)
        if textured(ref) and max(math.hypot(*_crop_shift(s_, ref)) for s_ in samples) >= 1.0:
            for it in range(2):
                reg = [register_to_background(s_, ref, 1.0 if it == 0 and not shaky
                                              else 0.5) for s_ in samples]
                if max(math.hypot(*q) for _, q in reg) == 0.0:
                    break
                shaky = True
                samples = np.stack([r for r, _ in reg])
                ref = np.median(samples, axis=0).astype(np.uint8)
    index = _sample_index((h, w))
    # gains against a first median of the sparse pixels only; then the median of the
    # normalised samples band by band (memory: a few rows of float32 per sample, not n frames)
    gains = _gains(samples, index, np.median(samples.reshape(n, -1)[:, index], axis=0))
    bg = np.empty((h, w), np.uint8)
    band = _band_rows(n, w)
    for r0 in range(0, h, band):
        norm = samples[:, r0:r0 + band].astype(np.float32) / gains[:, None, None]
        bg[r0:r0 + band] = np.clip(np.median(norm, axis=0) + 0.5, 0, 255).astype(np.uint8)
    if n > 2:
        sub = samples[:, ::4, ::4].astype(np.float32) / gains[:, None, None]
        sigma = max(_mad_sigma(sub - np.median(sub, axis=0)[None]), 0.5)
    else:
        sigma = 2.0
    return Background(bg, sigma, max(k_sigma * sigma, min_threshold), shaky)


def motion_window(samples: np.ndarray, threshold: float, min_area: int = 12):
    """Indices (a, b) of the first and last sample between which the scene changes.

    A stalk held before release or lying still after the bounces is in the same place in
    many samples; a median over them would put it into the background. Consecutive samples
    that differ (more than ``min_area`` pixels beyond ``threshold``, after bringing them to
    the same brightness) bracket the motion; a second sampling inside it gives a clean
    background.
    """
    s = np.asarray(samples)
    if len(s) < 3:
        return 0, len(s) - 1
    index = _sample_index(s[0].shape)
    k = np.ones((3, 3), np.uint8)
    moved = []
    for i in range(len(s) - 1):
        ref = cv2.convertScaleAbs(s[i], alpha=frame_gain(s[i + 1], s[i], index))
        m = cv2.morphologyEx((cv2.absdiff(ref, s[i + 1]) > threshold).astype(np.uint8),
                             cv2.MORPH_OPEN, k)
        moved.append(int(m.sum()) > min_area)
    idx = np.flatnonzero(moved)
    if len(idx) == 0:
        return 0, len(s) - 1
    return int(idx[0]), int(idx[-1] + 1)


def _components(mask: np.ndarray):
    """``cv2.connectedComponentsWithStats`` (8-connected) with 16-bit labels where they
    cannot overflow (fewer foreground pixels than 65535 labels): the same components at a
    third of the time of 32-bit labels."""
    lt = cv2.CV_16U if cv2.countNonZero(mask) < 65000 else cv2.CV_32S
    return cv2.connectedComponentsWithStats(mask, connectivity=8, ltype=lt)


@dataclass
class Detection:
    found: bool
    x: float = math.nan
    y: float = math.nan
    area: float = 0.0
    angle_deg: float = math.nan    # long axis from the image x axis, counter-clockwise (y up)
    length_px: float = math.nan
    at_border: bool = False


class BounceTracker:
    """Per-frame stalk detector with a region of interest around the predicted position.

    Each frame is first brought to the background's brightness (``frame_gain``: lamp
    flicker) and its own noise is measured (MAD of the difference on sparse pixels), so the
    threshold follows the frame: ``max(background threshold, k_sigma * frame noise)``.
    """

    def __init__(self, bg: Background, margin: int = 24, min_area: int = 12,
                 k_sigma: float = 5.0):
        self.bg = bg
        self.bgi = bg.image
        self.h, self.w = bg.image.shape[:2]
        self.margin = margin
        self.min_area = min_area
        self.k_sigma = k_sigma
        self.index = _sample_index(bg.image.shape)
        self.bgs = bg.image.ravel()[self.index].astype(np.float32)
        self.gain = 1.0
        self.noise = bg.noise
        self._set_threshold(bg.threshold, bg.noise)
        self.open_k = np.ones((3, 3), np.uint8)
        self.close_k = np.ones((5, 5), np.uint8)
        self.prev: Detection | None = None
        self.vel = (0.0, 0.0)
        self.half = (0, 0)

    def _set_threshold(self, thr: float, noise: float):
        self.thr = max(int(round(thr)), 2)
        self.lo = min(max(thr * 0.5, 2 * noise), self.thr - 1.0)  # soft edge from lo to thr

    def _normalise(self, frame: np.ndarray):
        """Per-frame gain against the background and the frame's own noise (MAD)."""
        f = frame.ravel()[self.index].astype(np.float32)
        ok = self.bgs > 20
        g = float(np.median(f[ok] / self.bgs[ok])) if ok.sum() >= 16 else 1.0
        self.gain = g
        self.noise = max(_mad_sigma(f - g * self.bgs), 0.5)
        self._set_threshold(max(self.bg.threshold, self.k_sigma * self.noise), self.noise)

    def _mask(self, frame: np.ndarray, x0: int, y0: int, x1: int, y1: int,
              centroids: bool = False):
        sub = frame[y0:y1, x0:x1]
        ref = self.bgi[y0:y1, x0:x1]
        if self.gain != 1.0:
            ref = cv2.convertScaleAbs(ref, alpha=self.gain)
        diff = cv2.absdiff(sub, ref)
        _, mask = cv2.threshold(diff, self.thr, 255, cv2.THRESH_BINARY)
        # opening drops isolated noise pixels; closing bridges the coordinate paper's lines,
        # where the stalk's contrast is lowest and the silhouette would split in pieces
        mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, self.open_k)
        mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, self.close_k)
        n, lab, stats, cents = _components(mask)
        if centroids:
            return diff, n, lab, stats, cents
        return diff, n, lab, stats

    def _moments(self, diff, lab, stats, k: int, x0: int, y0: int) -> Detection:
        area = stats[k, cv2.CC_STAT_AREA]
        if area < self.min_area:
            return Detection(False)
        bx, by, bw, bh = (int(v) for v in stats[k, :4])
        # soft weights on the blob's rim (dilated by 2 px to keep the blurred edge), full
        # weight inside: sub-pixel moments
        p = 3
        cx0, cy0 = max(bx - p, 0), max(by - p, 0)
        cx1, cy1 = min(bx + bw + p, diff.shape[1]), min(by + bh + p, diff.shape[0])
        blob = (lab[cy0:cy1, cx0:cx1] == k).astype(np.uint8)
        ring = cv2.dilate(blob, self.close_k)
        d = diff[cy0:cy1, cx0:cx1].astype(np.float32)
        wgt = np.clip((d - self.lo) * (1.0 / (self.thr - self.lo)), 0.0, 1.0) * ring
        wgt = np.maximum(wgt, blob.astype(np.float32))
        m = cv2.moments(wgt)
        if m["m00"] <= 0:
            return Detection(False)
        x = x0 + cx0 + m["m10"] / m["m00"]
        y = y0 + cy0 + m["m01"] / m["m00"]
        mu20, mu02, mu11 = m["mu20"] / m["m00"], m["mu02"] / m["m00"], m["mu11"] / m["m00"]
        ang = -0.5 * math.degrees(math.atan2(2 * mu11, mu20 - mu02))   # y up
        lam1 = 0.5 * (mu20 + mu02) + math.sqrt(0.25 * (mu20 - mu02) ** 2 + mu11 ** 2)
        gx0, gy0 = x0 + bx, y0 + by
        border = gx0 <= 0 or gy0 <= 0 or gx0 + bw >= self.w or gy0 + bh >= self.h
        return Detection(True, x, y, float(m["m00"]), ang, math.sqrt(12 * lam1), border)

    def _detect(self, frame: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> Detection:
        diff, n, lab, stats = self._mask(frame, x0, y0, x1, y1)
        if n < 2:
            return Detection(False)
        k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        return self._moments(diff, lab, stats, k, x0, y0)

    def _blobs_in(self, frame, x0, y0, x1, y1, frame_no, max_blobs: int = 12) -> list:
        """Every blob of a region at full resolution (the ``max_blobs`` largest): sub-pixel
        moments as in ``_detect``, the mean signed contrast against the background."""
        from kgvision.measure._tracks import Blob
        diff, n, lab, stats = self._mask(frame, x0, y0, x1, y1)
        out = []
        if n < 2:
            return out
        for k in 1 + np.argsort(-stats[1:, cv2.CC_STAT_AREA])[:max_blobs]:
            if stats[k, cv2.CC_STAT_AREA] < self.min_area:
                break
            det = self._moments(diff, lab, stats, int(k), x0, y0)
            if not det.found:
                continue
            bx, by, bw, bh = (int(v) for v in stats[k, :4])
            m = lab[by:by + bh, bx:bx + bw] == k
            sub = frame[y0 + by:y0 + by + bh, x0 + bx:x0 + bx + bw][m].astype(np.float32)
            ref = self.bgi[y0 + by:y0 + by + bh, x0 + bx:x0 + bx + bw][m].astype(np.float32)
            # a blob cut by the region's edge (not the image's) is another box's whole blob
            cut = (bx == 0 and x0 > 0) or (by == 0 and y0 > 0) or \
                (bx + bw >= x1 - x0 and x1 < self.w) or (by + bh >= y1 - y0 and y1 < self.h)
            if cut:
                continue
            out.append(Blob(frame_no, det.x, det.y, det.area, det.length_px, det.angle_deg,
                            det.at_border, float((sub - self.gain * ref).mean())))
        return out

    def detect_all(self, frame: np.ndarray, frame_no: int, max_blobs: int = 12,
                   pad: int = 12) -> list:
        """Every blob of the frame (the ``max_blobs`` largest), each with the same sub-pixel
        moments as the single-object detector and its mean signed contrast, for the
        physics-based choice of the track (``kgvision.measure._tracks``).

        The search runs on every second pixel of every second row (a quarter of the work:
        the same threshold, the pixels' noise is unchanged by subsampling); each blob found
        is then measured at full resolution in its bounding box grown by ``pad`` px."""
        if frame.ndim == 3:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        self._normalise(frame)
        if min(self.h, self.w) < 128:
            step = 1
        else:
            step = 2
            if getattr(self, "_bg2", None) is None:
                self._bg2 = np.ascontiguousarray(self.bgi[::2, ::2])
            ref = self._bg2 if self.gain == 1.0 else cv2.convertScaleAbs(self._bg2,
                                                                         alpha=self.gain)
            d = cv2.absdiff(np.ascontiguousarray(frame[::2, ::2]), ref)
            _, m = cv2.threshold(d, self.thr, 255, cv2.THRESH_BINARY)
            m = cv2.morphologyEx(m, cv2.MORPH_CLOSE, np.ones((3, 3), np.uint8))
            n, _lab, st, cen = _components(m)
            order = 1 + np.argsort(-st[1:, cv2.CC_STAT_AREA])[:max_blobs]
            boxes = []
            for k in order:
                if st[k, cv2.CC_STAT_AREA] * 4 < self.min_area:
                    break
                bx, by, bw, bh = (int(v) for v in st[k, :4])
                boxes.append((max(2 * bx - pad, 0), max(2 * by - pad, 0),
                              min(2 * (bx + bw) + pad, self.w),
                              min(2 * (by + bh) + pad, self.h),
                              (2 * cen[k, 0] + 0.5, 2 * cen[k, 1] + 0.5)))
        if step == 1:
            return self._blobs_in(frame, 0, 0, self.w, self.h, frame_no, max_blobs)
        out = []
        for x0, y0, x1, y1, _c in boxes:
            for b in self._blobs_in(frame, x0, y0, x1, y1, frame_no, max_blobs):
                # two boxes that hold one blob give it twice
                if not any(abs(b.x - o.x) < 0.5 and abs(b.y - o.y) < 0.5 for o in out):
                    out.append(b)
        out.sort(key=lambda b: -b.area)
        return out[:max_blobs]

    def update(self, frame: np.ndarray) -> Detection:
        if frame.ndim == 3:
            frame = cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
        self._normalise(frame)
        det = Detection(False)
        if self.prev is not None:
            px, py = self.prev.x + self.vel[0], self.prev.y + self.vel[1]
            hx = self.half[0] + self.margin + int(abs(self.vel[0]))
            hy = self.half[1] + self.margin + int(abs(self.vel[1]))
            x0, x1 = max(int(px) - hx, 0), min(int(px) + hx + 1, self.w)
            y0, y1 = max(int(py) - hy, 0), min(int(py) + hy + 1, self.h)
            if x1 - x0 > 4 and y1 - y0 > 4:
                det = self._detect(frame, x0, y0, x1, y1)
                # a blob cut by the ROI's edge (not the image's) means the ROI was too small
                if det.found and det.length_px > 2 * min(x1 - x0, y1 - y0) / 2.5:
                    det = Detection(False)
        if not det.found:
            det = self._detect(frame, 0, 0, self.w, self.h)
        if det.found:
            if self.prev is not None:
                self.vel = (det.x - self.prev.x, det.y - self.prev.y)
            hl = int(det.length_px * 0.6) + 2 if math.isfinite(det.length_px) else 20
            self.half = (hl, hl)
            self.prev = det
        else:
            self.prev = None
            self.vel = (0.0, 0.0)
        return det


@dataclass
class Track:
    """Per-frame detections, stored as compact arrays (a few numbers per frame)."""

    x: list = field(default_factory=list)
    y: list = field(default_factory=list)
    angle: list = field(default_factory=list)
    found: list = field(default_factory=list)
    border: list = field(default_factory=list)
    length: list = field(default_factory=list)
    area: list = field(default_factory=list)     # the silhouette's (weighted) area, px^2
    # frames that repeat the previous one (no new exposure: left out of every fit)
    repeat: list = field(default_factory=list)
    # the tracks that moved but were not the object, with the reason (for the overlay)
    rejected: list = field(default_factory=list)
    shake_px: float = 0.0        # largest camera shift registered away (px)

    def add(self, d: Detection, repeat: bool = False):
        self.repeat.append(repeat)
        self.x.append(d.x)
        self.y.append(d.y)
        self.angle.append(d.angle_deg)
        self.found.append(d.found)
        self.border.append(d.at_border)
        self.length.append(d.length_px)
        self.area.append(d.area)

    def arrays(self):
        return (np.asarray(self.x, float), np.asarray(self.y, float),
                np.asarray(self.angle, float), np.asarray(self.found, bool),
                np.asarray(self.border, bool))


def clean_background(samples: np.ndarray, frame_index, track: Track, bg: Background,
                     pad_px: float = 6.0, min_area: int = 12) -> Background | None:
    """The background again, without the stalk's own ghost: None when there was none.

    On the stalk row a stalk that rebounds a few mm stays near one place for much of the
    recording (around its apex, then rocking and at rest), so in more than half of the
    sampled frames it covers the same pixels and the per-pixel median keeps it. The
    difference image then shows the flying stalk minus its own ghost: pixels vanish, the blob
    merges with the ghost's outline and the centroid moves by millimetres (DEM lab seed 0,
    stalk row: H1 2.5 mm low). With the track of a first pass, each sample's pixels within
    half the stalk's length (plus ``pad_px``) of its centroid are left out of the median
    (``frame_index``: the frame number of each sample); a pixel covered in every sample keeps
    its first value. The sensor noise and threshold are the first background's."""
    x, y, _, found, _ = track.arrays()
    length = np.asarray(track.length, float)
    s = _gray_stack(samples)
    n, h, w = s.shape
    index = _sample_index((h, w))
    gains = _gains(s, index, bg.image.ravel()[index].astype(np.float32))
    # the stalk's disc in each sample that the first pass found it in
    discs = []
    for j, i in enumerate(np.asarray(frame_index, int)):
        if 0 <= i < len(found) and found[i] and math.isfinite(length[i]):
            discs.append((j, x[i], y[i], 0.5 * length[i] + pad_px))
    if not discs:
        return None
    img = np.empty((h, w), np.uint8)
    xx = np.arange(w)[None, :]
    band = _band_rows(n, w)
    for r0 in range(0, h, band):
        norm = s[:, r0:r0 + band].astype(np.float32) / gains[:, None, None]
        yy = np.arange(r0, r0 + norm.shape[1])[:, None]
        for j, xc, yc, r in discs:
            norm[j][(xx - xc) ** 2 + (yy - yc) ** 2 <= r * r] = np.nan
        # np.nanmedian(norm, axis=0), the same values (all-NaN pixels: kept below)
        med = nanmedian_axis0(norm)
        old = bg.image[r0:r0 + band]
        img[r0:r0 + band] = np.where(np.isfinite(med), np.clip(med + 0.5, 0, 255), old)
    changed = cv2.absdiff(img, bg.image) > bg.threshold
    if int(changed.sum()) < min_area:
        return None
    return Background(img, bg.noise, bg.threshold, bg.shaky)


def track_frames(frames, bg: Background) -> Track:
    """Run the single-object tracker over an iterable of frames (streamed): the largest
    blob of each frame (``track_objects`` chooses among several by their physics)."""
    tr = BounceTracker(bg)
    track = Track()
    for f in frames:
        track.add(tr.update(f))
    return track


def track_objects(frames, bg: Background, fps: float = math.nan,
                  mm_per_px: float = math.nan, partial_area: float = 0.5) -> Track:
    """The object's track among everything that moves, chosen by its physics
    (``kgvision.measure._tracks``: free flight of one curvature, gravity's once the scale
    is known), streamed. Frames that repeat the previous one are marked ``repeat``; a
    frame where the object touches the image border or covers less than ``partial_area`` of
    its median area (partly hidden by a hand, cut by the view) counts as not whole
    (``border``), so no fit uses it. ``Track.rejected`` lists the other tracks
    (positions and the reason), for the overlay."""
    from kgvision.measure import _tracks as T
    det = BounceTracker(bg)
    per_frame = []
    repeats = []
    shifts = []
    prev = None
    n = 0
    for i, f in enumerate(frames):
        g = cv2.cvtColor(f, cv2.COLOR_BGR2GRAY) if f.ndim == 3 else f
        rep = T.is_repeat(g, prev, bg.threshold)
        repeats.append(rep)
        prev = g
        n = i + 1
        if rep:
            continue
        if bg.shaky:
            g, sh = register_to_background(g, bg.image)
            shifts.append(sh)
        blobs = det.detect_all(g, i)
        if blobs:
            per_frame.append(blobs)
    tracks = T.join_through_border(T.link(per_frame, shape=bg.image.shape[:2]))
    best, rejected = T.choose_track(tracks, fps, mm_per_px)
    track = Track()
    by_frame = {b.frame: b for b in best.blobs} if best is not None else {}
    if by_frame:
        med_area = float(np.median([b.area for b in best.blobs]))
    for i in range(n):
        b = by_frame.get(i)
        if b is None:
            track.add(Detection(False), repeats[i])
            continue
        part = b.area < partial_area * med_area
        track.add(Detection(True, b.x, b.y, b.area, b.angle, b.length, b.border or part),
                  repeats[i])
    track.rejected = [([(b.x, b.y) for b in c.blobs], c.reason) for c in rejected
                      if len(c.blobs) >= 3]
    track.shake_px = float(max((math.hypot(*q) for q in shifts), default=0.0))
    return track


def textured(img: np.ndarray, min_ratio: float = 0.05) -> bool:
    """Whether an image has structure in both directions to register on: the smaller
    eigenvalue of its gradient structure tensor is at least ``min_ratio`` of the larger
    (Shi & Tomasi 1994, Good features to track: a translation is determined where both
    are large). A plain wall with a table edge is not: only its rows are fixed."""
    g = img.astype(np.float32)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    a, b, c = float((gx * gx).sum()), float((gx * gy).sum()), float((gy * gy).sum())
    tr, det = a + c, a * c - b * b
    disc = math.sqrt(max(tr * tr / 4 - det, 0.0))
    lmax, lmin = tr / 2 + disc, tr / 2 - disc
    return lmax > 0 and lmin / lmax >= min_ratio


def _crop_shift(gray: np.ndarray, bg: np.ndarray, size: int = 256):
    """The phase-correlation shift of the central ``size`` square: whether a sample is
    shifted at all, at a fraction of the full frame's cost."""
    h, w = gray.shape[:2]
    if min(h, w) < 64:
        return 0.0, 0.0
    y0, x0 = max((h - size) // 2, 0), max((w - size) // 2, 0)
    a = gray[y0:y0 + size, x0:x0 + size].astype(np.float32)
    b = bg[y0:y0 + size, x0:x0 + size].astype(np.float32)
    win = cv2.createHanningWindow(a.shape[::-1], cv2.CV_32F)
    (dx, dy), _ = cv2.phaseCorrelate(b, a, win)
    return float(dx), float(dy)


def register_to_background(gray: np.ndarray, bg: np.ndarray, min_shift_px: float = 0.5):
    """The frame shifted onto the background where the camera shook: (frame, (dx, dy)).

    The translation is the peak of the phase correlation (Kuglin & Hines 1975; OpenCV's
    ``phaseCorrelate``, sub-pixel); the object covers little of the view and is absent
    from the background, so the background's texture makes the peak. Below
    ``min_shift_px`` the frame is returned as it is."""
    if gray.shape != bg.shape or min(gray.shape) < 64:
        return gray, (0.0, 0.0)
    win = cv2.createHanningWindow(gray.shape[::-1], cv2.CV_32F)
    (dx, dy), _ = cv2.phaseCorrelate(bg.astype(np.float32), gray.astype(np.float32), win)
    if math.hypot(dx, dy) < min_shift_px:
        return gray, (0.0, 0.0)
    M = np.float32([[1, 0, -dx], [0, 1, -dy]])
    out = cv2.warpAffine(gray, M, gray.shape[::-1], flags=cv2.INTER_LINEAR,
                         borderMode=cv2.BORDER_REPLICATE)
    return out, (float(dx), float(dy))


def _design(t1, t2):
    n1, n2 = len(t1), len(t2)
    A = np.zeros((n1 + n2, 5))
    A[:n1, 0], A[n1:, 0] = t1 ** 2, t2 ** 2
    A[:n1, 1], A[:n1, 2] = t1, 1.0
    A[n1:, 3], A[n1:, 4] = t2, 1.0
    return A


def _joint_fit(t1, y1, t2, y2):
    """y = a t^2 + b1 t + c1 (fall), y = a t^2 + b2 t + c2 (rebound): shared curvature a.

    Returns (p, cov, r, keep): one refit without the frames whose residual exceeds 5 robust
    sigmas (a frame where the stalk was half hidden or merged with a shadow), the white-noise
    covariance of p and the residuals of the kept frames.
    """
    A = _design(t1, t2)
    yy = np.concatenate([y1, y2])
    keep = np.ones(len(yy), bool)
    for _ in range(2):
        p, *_ = np.linalg.lstsq(A[keep], yy[keep], rcond=None)
        r = yy - A @ p
        sig = _mad_sigma(r[keep])
        new = np.abs(r) <= max(5 * sig, 0.5)
        if new.all() or new.sum() < 10 or (new == keep).all():
            break
        keep = new
    r = (yy - A @ p)[keep]
    dof = max(int(keep.sum()) - 5, 1)
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.inv(A[keep].T @ A[keep])
    return p, cov, r, keep


def _trim_fall(t, y, fall, tol_px: float, max_iter: int = 6):
    """The fall without its frames in contact at the end (see ``_rebound_flight``): the fall
    parabola alone (three parameters, fitted to the whole fall, most of it clean) and the
    frames of its last half that lie more than ``tol_px`` above it on two consecutive frames
    cut, with one frame before them; repeated until nothing changes. Returns (fall, a): the
    frames and the fitted curvature."""
    a = math.nan
    for _ in range(max_iter):
        if len(fall) < 3:
            break
        c = np.polyfit(t[fall], y[fall], 2)
        a = float(c[0])
        dev = np.polyval(c, t[fall]) - y[fall]          # > 0: above the parabola
        over = dev > tol_px
        two = over & np.append(over[1:], True)
        tail = np.flatnonzero(two & (np.arange(len(fall)) >= len(fall) // 2))
        if not len(tail):
            break
        fall = fall[:max(int(tail[0]) - 1, 0)]
    return fall, a


def _rebound_flight(t, y, region, j_top: int, a: float, tol_px: float):
    """The frames of the rebound in free flight: grown from the apex outwards.

    A contact force only pushes the stalk up, so a frame taken while the stalk touches the
    surface lies ABOVE the free-flight parabola next to it: its velocity lags the parabola's,
    integrated back from the moment it leaves the surface or forward from the moment it lands
    (the contact impulse is repulsive; Goldsmith, Impact, 1960, ch. 1). A second contact that
    does not throw the stalk up again (it lands on a crest of the row and rocks or rolls off
    it) shows no rise, only the end of the parabola; a stalk that rolls over the crest before
    it leaves the surface shows a slow start. With the curvature ``a`` of the fall (gravity),
    ``y - a t^2`` is a straight line in free flight: the line is fitted to the five frames
    around the apex (``j_top``, index into ``region``) and grown frame by frame on either side
    while the next frame lies within ``tol_px`` above the parabola (a frame beyond, followed
    by one within, is a blemish of the image and kept for the robust fit); where two
    consecutive frames lie beyond, the flight has ended and the frame next to them is dropped
    as well (it may already be in contact). Returns the indices (into t) of the flight."""
    m = len(region)
    if m < 5 or not a > 0:
        return region[:0]
    tt = t[region]
    w = y[region] - a * tt ** 2
    lo = min(max(j_top - 2, 0), m - 5)
    hi = lo + 5

    def line(lo, hi):
        return np.polyfit(tt[lo:hi], w[lo:hi], 1)

    def above(c, k):
        return (np.polyval(c, tt[k]) - w[k]) > tol_px

    c = line(lo, hi)
    grow_l = grow_r = True
    while grow_l or grow_r:
        if grow_r:
            if hi >= m:
                grow_r = False
            elif above(c, hi) and (hi + 1 >= m or above(c, hi + 1)):
                grow_r = False
                hi = max(hi - 1, lo + 5)
            else:
                hi += 1
        if grow_l:
            if lo <= 0:
                grow_l = False
            elif above(c, lo - 1) and (lo - 2 < 0 or above(c, lo - 2)):
                grow_l = False
                lo = min(lo + 1, hi - 5)
            else:
                lo -= 1
        c = line(lo, hi)
    return region[lo:hi]


# the nested extensions of the joint model whose lack of fit the heights' u carries
# (analyse_track, term (4)): a cubic term in the fall, a cubic term in the rebound, and the
# rebound's own curvature
LACK_OF_FIT_MODELS = (("fall_cubic",), ("rebound_cubic",), ("own_curvature",))
MIN_LACK_OF_FIT_FRAMES = 5


def _poly_events(q, t1m: float, t2m: float, terms) -> np.ndarray:
    """(y_release, y_contact, y_apex) rows of the joint model extended by ``terms``
    (``LACK_OF_FIT_MODELS``): the fall's and the rebound's polynomials, the release and the
    apex where each is stationary and the contact where they meet, each the root nearest the
    quadratic model's event."""
    a, b1, c1, b2, c2 = (float(v) for v in q[:5])
    k, d1, d2, da = 5, 0.0, 0.0, 0.0
    if "fall_cubic" in terms:
        d1, k = float(q[k]), k + 1
    if "rebound_cubic" in terms:
        d2, k = float(q[k]), k + 1
    if "own_curvature" in terms:
        da, k = float(q[k]), k + 1
    P1 = np.poly1d([a, b1, c1]) + d1 * np.poly1d([1.0, -t1m]) ** 3
    P2 = np.poly1d([a + da, b2, c2]) + d2 * np.poly1d([1.0, -t2m]) ** 3

    def nearest(P, t0):
        r = np.atleast_1d(P.r)
        r = r[np.abs(r.imag) < 1e-9 * max(1.0, abs(t0))].real
        if not len(r):
            return math.nan
        return float(r[np.argmin(np.abs(r - t0))])

    t_r = nearest(P1.deriv(), -b1 / (2 * a))
    t_a = nearest(P2.deriv(), -b2 / (2 * (a + da)))
    t_c = nearest(P2 - P1, (c2 - c1) / (b1 - b2) if b1 != b2 else math.nan)
    if not all(map(math.isfinite, (t_r, t_a, t_c))):
        return np.full(3, math.nan)
    return np.array([P1(t_r), P1(t_c), P2(t_a)])


def lack_of_fit(t1, y1, t2, y2, keep, terms) -> tuple[np.ndarray, np.ndarray]:
    """``(d, v)``: the change of (H0 px, H1 px, e) from the joint model (one curvature, a
    parabola per segment) to its extension by ``terms``, both fitted by least squares to
    the kept frames, and the change's variance under the joint model, ``var_ext - var_joint``
    (each from its own white-noise covariance and a numerical Jacobian: GUM 5.1). A nested
    model's estimate differs from the smaller one's by no more than its sampling error
    where the smaller one holds (Hausman 1978, Econometrica 46, 1251: the variance of the
    difference of an efficient and a consistent estimator is the difference of their
    variances), so ``d^2 - v`` beyond zero estimates the squared bias the missing term
    leaves: the fall's or the rebound's path bent away from a parabola by what moves the
    centroid smoothly (shading and shadow that change with the height, the rows' mapping,
    a rolling shutter), or a curvature that differs between the two flights. NaNs where a
    fit has no events."""
    A = _design(t1, t2)
    n1 = len(t1)
    t1m, t2m = float(np.mean(t1)), float(np.mean(t2))
    cols = []
    if "fall_cubic" in terms:
        c = np.zeros(len(A))
        c[:n1] = (t1 - t1m) ** 3
        cols.append(c)
    if "rebound_cubic" in terms:
        c = np.zeros(len(A))
        c[n1:] = (t2 - t2m) ** 3
        cols.append(c)
    if "own_curvature" in terms:
        c = np.zeros(len(A))
        c[n1:] = t2 ** 2
        cols.append(c)
    yy = np.concatenate([y1, y2])[keep]
    nan3 = np.full(3, math.nan)
    # an extension is tested only on a flight with two kept frames more than the flight's
    # own parameters in the extended model (3: its slope, offset and the added term): with
    # fewer it interpolates the flight's frames, and the Hausman difference of two estimates
    # of which one is barely determined says nothing of a bias (a real 30 fps drop whose
    # release is cut keeps 3 fall frames)
    kp = np.asarray(keep, bool)
    n_fall, n_reb = int(kp[:n1].sum()), int(kp[n1:].sum())
    if ("fall_cubic" in terms and n_fall < MIN_LACK_OF_FIT_FRAMES) or (
            ("rebound_cubic" in terms or "own_curvature" in terms)
            and n_reb < MIN_LACK_OF_FIT_FRAMES):
        return nan3, nan3

    def hv(X, tt):
        if X.shape[0] <= X.shape[1] + 1:
            return None
        q, *_ = np.linalg.lstsq(X, yy, rcond=None)
        res = yy - X @ q
        C = float(res @ res) / (X.shape[0] - X.shape[1]) * np.linalg.pinv(X.T @ X)

        def f(qq):
            y_r, y_c, y_a = _poly_events(qq, t1m, t2m, tt)
            h0, h1 = y_c - y_r, y_c - y_a
            return np.array([h0, h1, math.sqrt(h1 / h0) if h0 > 0 and h1 > 0 else math.nan])
        v0 = f(q)
        J = np.zeros((3, len(q)))
        for k in range(len(q)):
            dq = np.zeros(len(q))
            dq[k] = 1e-6 * max(abs(q[k]), 1e-3)
            J[:, k] = (f(q + dq) - f(q - dq)) / (2 * dq[k])
        return v0, np.einsum("ij,jk,ik->i", J, C, J)

    try:
        base = hv(A[keep], ())
        ext = hv(np.column_stack([A] + cols)[keep], terms)
    except (ZeroDivisionError, np.linalg.LinAlgError, ValueError):
        return nan3, nan3                   # an extension without a curvature or events
    if base is None or ext is None:
        return nan3, nan3
    return ext[0] - base[0], ext[1] - base[1]


def _block_length(r: np.ndarray) -> int:
    """Block length for the residual bootstrap: twice the lag where the residuals'
    autocorrelation falls below 1/e (at least 3, at most a quarter of the segment)."""
    n = len(r)
    if n < 12:
        return max(min(3, n), 1)
    z = r - r.mean()
    den = float(z @ z) or 1.0
    lag = 1
    while lag < n // 4 and float(z[:-lag] @ z[lag:]) / den > math.exp(-1):
        lag += 1
    return int(min(max(2 * lag, 3), max(n // 4, 3)))


def _bootstrap_heights(A, p, r_parts, n_boot: int = 300, seed: int = 0):
    """Replicates of (H0 px, H1 px, e) from a circular block bootstrap of the residuals of
    each segment (Politis & Romano 1992; Kuensch 1989: blocks keep the residuals'
    correlation). A tumbling stalk's centroid wobbles smoothly about the parabola (shading,
    blur, the coordinate paper's lines across it), so the residuals are correlated and the
    white-noise covariance of the fit understates the error of the heights."""
    rng = np.random.default_rng(seed)
    P = np.linalg.pinv(A)                           # 5 x N
    parts = []
    for r in r_parts:
        n = len(r)
        L = _block_length(r)
        nb = -(-n // L)
        starts = rng.integers(0, n, (n_boot, nb))
        ix = (starts[:, :, None] + np.arange(L)[None, None, :]).reshape(n_boot, -1)[:, :n] % n
        parts.append(r[ix])
    R = np.concatenate(parts, axis=1)               # n_boot x N
    pb = p[:, None] + P @ R.T                       # 5 x n_boot
    ev = _events(pb)
    h0, h1 = ev[3] - ev[1], ev[3] - ev[5]
    ok = (h0 > 0) & (h1 > 0) & (pb[0] > 0)
    return h0[ok], h1[ok], np.sqrt(h1[ok] / h0[ok])


def _events(p):
    a, b1, c1, b2, c2 = p
    t_rel = -b1 / (2 * a)
    y_rel = c1 - b1 ** 2 / (4 * a)
    t_c = (c2 - c1) / (b1 - b2)             # parabolas with equal a cross where lines meet
    y_c = a * t_c ** 2 + b1 * t_c + c1
    t_ap = -b2 / (2 * a)
    y_ap = c2 - b2 ** 2 / (4 * a)
    return np.array([t_rel, y_rel, t_c, y_c, t_ap, y_ap])


# the silhouette's elongation length^2 / area, with length = sqrt(12 lambda_1) from its second
# moments (Detection.length_px): L / W for an L x W rectangle (a side-on stalk section,
# 24 x 18.3 mm: 1.31; 24 x 21 mm: 1.14), 0.955 for a disc. It is read where the object
# hardly moves, about the rebound's apex (and after the release where the apex is not seen):
# in the fall a ball's blur along its path stretches it (a 40 mm ball at 2.8 m/s and a
# 1/250 s exposure looks 1.2 times as long as wide), near the apex (|v| < 0.25 m/s) by a few
# per cent. Below ROUND_ELONGATION the blob has no long axis and its angle is not reported
ROUND_ELONGATION = 1.07
STILL_S = 0.025          # |t - t_apex| (or t - t_release) within this: |v| < g * STILL_S


def silhouette_elongation(track: Track, frames) -> float:
    """Median ``length_px^2 / area`` over ``frames`` (indices into the track) where the
    object is seen whole; NaN where none is, or the track has no areas (one built from
    centroids alone)."""
    L = np.asarray(track.length, float)
    A = np.asarray(track.area, float)
    if len(A) != len(L) or not len(L):
        return math.nan
    f = np.asarray([i for i in frames if 0 <= i < len(L)], int)
    if not len(f):
        return math.nan
    ok = (np.asarray(track.found, bool)[f] & ~np.asarray(track.border, bool)[f]
          & np.isfinite(L[f]) & (A[f] > 0))
    if not ok.any():
        return math.nan
    return float(np.median(L[f][ok] ** 2 / A[f][ok]))


def analyse_track(track: Track, fps: float, mm_per_px: float, mm_per_px_u: float = 0.0,
                  run_id: str = "", conditions: dict | None = None,
                  provenance: dict | None = None, rebound_px: float = 3.0,
                  centroid_bias_px: float = 0.04, wander_factor: float = 4.0,
                  rebound_mm: float = 3.0,
                  second_mm: float = 1.0, second_px: float = 1.0, flight_mm: float = 0.5,
                  flight_px: float = 0.5,
                  min_flight_fraction: float = 0.3,
                  max_contact_s: float = 0.025) -> BounceRecord | MeasurementFailure:
    """Release, first contact and apex from a centroid track; heights in mm (contract).

    A bounce is an event in mm, not in pixels: the centroid must rise more than
    ``rebound_mm`` (at least ``rebound_px``, the noise floor) after a low point for that point
    to be the first contact, and more than ``second_mm`` (at least ``second_px``) after the
    apex for the second contact that ends the rebound's free flight.  With thresholds in
    pixels, a camera at 1 mm/px missed a 2 mm chatter bounce that the DEM's ideal 0.5 mm/px
    camera saw, fitted the rebound parabola through it and read H1 10 mm high
    (docs/virtual_tests.md, "A DEM lab measured back"); in mm both see the same events.
    1.5 mm for the second contact missed a 1.5 mm third bounce of a hidden_2 drop whose scale
    the grid misread (0.47 for ~1.2 mm/px), so the threshold is 1 mm (1 px at 1 mm/px).

    Only free flight is fitted: frames that lie more than ``flight_mm`` (at least
    ``flight_px``) above a segment's parabola are in contact (``_trim_fall``,
    ``_rebound_flight``), so a second contact without a rise still ends the rebound. Flags
    that make H1 not measurable (docs/lab_format.md, Conventions): ``no_free_rebound`` (less
    than ``min_flight_fraction`` of the time from the first contact to the apex in free
    flight, or a descent before the fitted flight: the apex of a later impact),
    ``long_contact`` (more than ``max_contact_s`` between the free fall and the free
    rebound), ``gravity_mismatch``, ``poor_parabola_fit``."""
    thr1 = max(rebound_px, rebound_mm / mm_per_px)
    thr2 = max(second_px, second_mm / mm_per_px)
    x, y, ang, found, border = track.arrays()
    n_all = len(y)
    # frames that repeat the previous one hold no new exposure: the analysis runs on the
    # others, at their own frame numbers (t below)
    rep = np.asarray(track.repeat, bool) if len(track.repeat) == n_all else np.zeros(n_all, bool)
    frame_no = np.flatnonzero(~rep)
    x, y, ang, found, border = x[~rep], y[~rep], ang[~rep], found[~rep], border[~rep]
    n = len(y)
    ok = found & ~border
    if not found.any():
        return MeasurementFailure("stalk never found: no object differs from the background "
                                  "in any frame", run_id)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return MeasurementFailure(f"object never whole in view: in all {int(found.sum())} "
                                  "frames it is seen it touches the image border or is "
                                  "partly hidden (less than half its usual area)", run_id)
    if len(idx) < 8:
        return MeasurementFailure(f"stalk leaves the frame: seen whole in only {len(idx)} "
                                  "frames", run_id)
    # first contact: the lowest point (max image row) before the centroid rises by thr1
    yv = y[idx]
    run_max = np.maximum.accumulate(yv)
    rises = np.flatnonzero(run_max - yv > thr1)
    if len(rises) == 0:
        last_border = bool(border[idx[-1]:].any()) or idx[-1] < n - 1
        if last_border and found[idx[-1]:].any() and border[idx[-1]:].any():
            return MeasurementFailure("stalk leaves the frame before it bounces", run_id)
        return MeasurementFailure("stalk never bounces: the centroid never rises after its "
                                  "fall", run_id)
    j_up = rises[0]
    j_c = int(np.argmax(yv[: j_up + 1]))
    i_c = idx[j_c]
    # the stalk must be seen through the fall and the rebound: gaps mean it left the frame
    if (~ok[idx[0]:i_c + 1]).sum() > 2:
        return MeasurementFailure("stalk leaves the frame during the fall (frames "
                                  f"{int(np.flatnonzero(~ok[idx[0]:i_c])[0]) + idx[0]}...)",
                                  run_id)
    # release: the first frame where the centroid has moved down 2 px from where it was held
    y_init = float(np.median(yv[:3]))
    moving = np.flatnonzero(yv[:j_c] > y_init + 2.0)
    if j_c >= 3 and np.all(np.diff(yv[:3]) > 2.0):
        # already falling in the first frames it is seen whole (released above the view or
        # behind the hand): the fall starts there, the release is extrapolated
        moving = np.arange(j_c)
    if len(moving) < 3:
        return MeasurementFailure(f"no free fall seen before the first contact: "
                                  f"{len(moving)} frames of the fall show the object whole "
                                  "(3 needed)", run_id)
    j_r = moving[0]
    # drop the frames at the contact itself: the lowest one and the one before it where
    # that lies within 10 ms of it (a stalk's impact lasts up to 13 ms; at a phone's 30 fps
    # the frame before is 33 ms earlier, in free flight, and one of only a few in the fall)
    near = (frame_no[idx[j_c]] - frame_no[idx[j_c - 1]]) / fps < 0.010 if j_c >= 1 else True
    fall = idx[j_r:j_c - 1] if near else idx[j_r:j_c]
    # rebound: from after the contact to before the second contact (next lowest point)
    after = np.flatnonzero(ok[i_c + 1:]) + i_c + 1
    if len(after) < 5:
        return MeasurementFailure("stalk leaves the frame after the first contact", run_id)
    ya = y[after]
    j_ap = None
    # second contact: after the apex (lowest row), the lowest point before the centroid rises
    # again by thr2 (smaller than thr1: after the apex the free flight only descends, so any
    # rise beyond the noise is a contact; the contact row differs from the first one since it
    # depends on the stalk's tilt)
    # apex: the lowest row before the centroid has come down again by thr1
    back_dn = np.flatnonzero(ya - np.minimum.accumulate(ya) > thr1)
    j_top = int(np.argmin(ya[: back_dn[0]] if len(back_dn) else ya))
    dn = ya[j_top:]
    rmax = np.maximum.accumulate(dn)
    rise2 = np.flatnonzero(rmax - dn > thr2)
    if len(rise2):
        end = j_top + int(np.argmax(dn[: rise2[0] + 1]))
    else:
        # no second bounce seen: the flight ends where the centroid stops (rests or leaves)
        still = np.flatnonzero((np.abs(np.diff(dn)) < 0.05) & (dn[1:] > ya[0]))
        end = j_top + (int(still[0]) + 1 if len(still) else len(dn))
    gap = ~ok[i_c + 1:after[min(end, len(ya)) - 1] + 1]
    seg = after[2:end - 1] if end - 1 > 2 else after[:0]
    # the apex above the view: the object left through the top edge on the way up and came
    # back through it on the way down. Free flight is one parabola on both sides of the
    # gap, so the rebound is fitted to the frames where it is whole and its apex
    # extrapolated (flag apex_extrapolated)
    apex_out = False
    if gap.sum() > 2 and end - 1 > 2:
        steps = np.diff(after[:end])
        jg = int(np.argmax(steps))
        if steps[jg] > 3 and 0 < jg < end - 1:
            a0, a1 = after[jg], after[jg + 1]
            size = np.asarray(track.length, float)[~rep]
            near_top = max(2.0 * float(np.nanmedian(size[idx])), 10.0)
            inside = ~ok[a0 + 1:a1]
            others = int(gap.sum()) - int(inside.sum())
            apex_out = bool(y[a0] < near_top and y[a1] < near_top and others <= 2)
    if apex_out:
        flags_apex = ("apex_extrapolated",)
    elif gap.sum() > 2 or (end == len(ya) and border[after[-1]:].any()):
        # apex not seen whole (stalk left the frame at the top or the sides)
        j_ap = int(np.argmin(ya[:end]))
        if j_ap >= end - 2 or gap.sum() > 2:
            return MeasurementFailure("stalk leaves the frame during the rebound", run_id)
    if not apex_out:
        flags_apex = ()
    # at a phone's 30 fps the frames next to the contact are 33 ms from it, in flight (an
    # impact lasts a few ms): only frames within 10 ms of the contact are left out here;
    # _rebound_flight below cuts what is in contact
    far0 = len(after) > 0 and (frame_no[after[0]] - frame_no[i_c]) / fps >= 0.010
    n_seg = max(end - 1, 0) if far0 else len(seg)
    if n_seg < 5:
        return MeasurementFailure(f"rebound too short to fit ({n_seg} frames in flight)",
                                  run_id)
    t = frame_no.astype(float)
    # free flight only: the frames in contact cut from the end of the fall and from both
    # ends of the rebound (a contact puts the centroid above the parabola by more than
    # flight_mm; an event of the stalk in mm, like the contact thresholds)
    tol = max(flight_px, flight_mm / mm_per_px)
    # a real camera's centroid is noisier than the 0.5 mm (blur, compression, a rolling
    # shutter): the tolerance is at least 3 sigma of the track's own noise, from the third
    # differences of its whole frames (zero for a parabola; 20 sigma^2 for white noise)
    noise_px = 0.0
    if len(idx) >= 8:
        d3 = np.diff(y[idx], 3)
        noise_px = _mad_sigma(d3) / math.sqrt(20.0)
        tol = max(tol, 3.0 * noise_px)
    n0 = len(fall) + len(seg)
    fall, a_fall = _trim_fall(t, y, fall, tol)
    far = len(after) > 0 and (frame_no[after[0]] - frame_no[i_c]) / fps >= 0.010
    region = after[0:end] if far else after[1:end]
    seg = _rebound_flight(t, y, region, j_top - 1, a_fall, tol)
    if len(fall) < 3:
        return MeasurementFailure(f"no free fall to fit: {len(fall)} frames of the fall "
                                  "show the object whole and in free flight (3 needed)",
                                  run_id)
    if len(seg) < 5:
        return MeasurementFailure(f"no free flight after the first contact: {len(seg)} frames "
                                  f"of the rebound within {tol * mm_per_px:.2f} mm of a "
                                  "parabola (the stalk stays on the surface, rocking or "
                                  "rolling)", run_id)
    n_trim = n0 - len(fall) - len(seg)
    p, cov, r, keep = _joint_fit(t[fall], y[fall], t[seg], y[seg])
    if p[0] <= 0:
        return MeasurementFailure("fitted fall does not accelerate downwards", run_id)
    # apex must lie inside the fitted rebound, else the rebound is cut (left the frame or ended)
    ev = _events(p)
    flags = list(flags_apex)
    step = float(np.median(np.diff(t))) if n > 1 else 1.0
    if not (t[seg[0]] - step <= ev[4] <= t[seg[-1]] + step):
        return MeasurementFailure("apex after the first bounce is not in the frames "
                                  "(recording ends or stalk leaves the frame)", run_id)
    if ev[0] < t[idx[0]] - 3:
        # the fitted release lies before the first frame that shows the object whole. Where
        # the object is found there all the same (held by the hand or tweezers, its blob
        # merged with theirs, or cut by the image's edge) and near the fitted release point,
        # the release is in view and only the first frames of the fall are extrapolated
        # (release_extrapolated: H0 is measured); otherwise it is outside the recording
        # (release_not_seen)
        size = np.asarray(track.length, float)[~rep]
        r_px = max(float(np.nanmedian(size[idx])) if len(idx) else 0.0, 5.0)
        near_t = found & (np.abs(t - ev[0]) <= 2.0)
        x_r = float(np.median(x[fall[:3]]))
        near_p = near_t & (np.hypot(np.nan_to_num(x - x_r, nan=1e9),
                                    np.nan_to_num(y - ev[1], nan=1e9)) < r_px)
        flags.append("release_extrapolated" if near_p.any() else "release_not_seen")
    # Is the fitted flight the rebound of the first contact? A bounce leaves the surface
    # within a few frames of the contact. (1) The fraction of the time from the first contact
    # (its lowest frame) to the apex that was seen in free flight: a stalk pushed up while it
    # rolls, rocks or stands up on the surface shows only the top of its path in flight, and
    # the parabola through that top says nothing about the impact. (2) A descent of the
    # centroid (more than the flight tolerance, two frames running) between the first contact
    # and the start of the flight: an earlier, lower flight ended in a second impact (the
    # other end of a tumbling stalk) that threw the stalk higher; the apex belongs to the
    # second impact and its parabola crosses the fall's far from the first contact.
    rise = ev[4] - t[i_c]
    flight_fraction = float((ev[4] - t[seg[0]]) / rise) if rise > 0 else 0.0
    pre = y[i_c:seg[0] + 1][ok[i_c:seg[0] + 1]]
    drop = pre - np.minimum.accumulate(pre)               # rows below the highest point so far
    down = drop > tol
    early_apex = bool((down[:-1] & down[1:]).any()) if len(down) > 1 else False
    # (3) how long the stalk was seen off free flight around the first contact (from the
    # last frame of the free fall to the first of the free rebound)
    # a stalk impact lasts a few ms (up to 13 ms seen between the two free flights of 400
    # simulated drops, a stalk landing on one end and turning onto its side); beyond
    # max_contact_s the stalk stayed on the surface between the two parabolas (a rebound of
    # less than rebound_mm, then a slide off the crest into the valley of the row, and the
    # impact there): the fall parabola continued past the first touch does not meet the
    # rebound's at any contact
    contact_s = float(t[seg[0]] - t[fall[-1]]) / fps
    if flight_fraction < min_flight_fraction or early_apex:
        flags.append("no_free_rebound")
    # at a low frame rate the frames next to the contact are apart by more than an impact
    # lasts: the limit is at least the 4.5 frame steps dropped around the contact
    if contact_s > max(max_contact_s, 4.5 * step / fps):
        flags.append("long_contact")
    # Uncertainties (GUM, JCGM 100:2008, 5.1: first-order propagation, components in
    # quadrature). Heights in px are rows of the parabolas' vertices and crossing, which do
    # not depend on the unit of time: the frame rate's uncertainty does not enter H0, H1 or
    # e, and the sub-frame timing of release, contact and apex is carried by the fitted
    # parameters. Motion blur shifts every centroid by the same a*t_exp^2/12 and cancels in
    # the differences of rows. What remains is the centroid noise (fit) and the scale.
    # (1) fit, white residuals: delta method (numerical Jacobian of the events)
    J = np.zeros((6, 5))
    for k in range(5):
        dp = np.zeros(5)
        dp[k] = 1e-6 * max(abs(p[k]), 1e-3)
        J[:, k] = (_events(p + dp) - _events(p - dp)) / (2 * dp[k])
    ce = J @ cov @ J.T
    # heights in px (image rows grow downward) and their variances
    h0_px = ev[3] - ev[1]
    h1_px = ev[3] - ev[5]
    g0 = np.array([0, -1, 0, 1, 0, 0.0])
    g1 = np.array([0, 0, 0, 1, 0, -1.0])
    u0_px = math.sqrt(max(g0 @ ce @ g0, 0.0))
    u1_px = math.sqrt(max(g1 @ ce @ g1, 0.0))
    c01 = g0 @ ce @ g1
    s = mm_per_px
    H0, H1 = h0_px * s, h1_px * s
    if H0 <= 0 or H1 <= 0:
        return MeasurementFailure("fitted heights are not positive", run_id)
    e = math.sqrt(H1 / H0)
    var_e = (e / 2) ** 2 * ((u1_px / h1_px) ** 2 + (u0_px / h0_px) ** 2
                            - 2 * c01 / (h0_px * h1_px))
    e_u = math.sqrt(max(var_e, 0.0))
    # (2) fit, correlated residuals: block bootstrap; the larger of the two is stated
    n1 = int(keep[:len(fall)].sum())
    A = _design(t[fall], t[seg])[keep]
    b0, b1, be = _bootstrap_heights(A, p, (r[:n1], r[n1:]))
    if len(be) > 20:
        u0_px = max(u0_px, float(np.std(b0, ddof=1)))
        u1_px = max(u1_px, float(np.std(b1, ddof=1)))
        e_u = max(e_u, float(np.std(be, ddof=1)))
    # (3) centroid bias, type B (GUM, JCGM 100:2008, 4.3.1 and F.2.4.5: a systematic effect
    # sized from what the data show of it): the centroid of a thresholded, blurred, shaded
    # silhouette sits off the object's centre of mass by an amount that changes with its
    # orientation, shading, blur and the shadows and paper lines near it. The fall and the
    # rebound each carry their own offset (the stalk turns at the impact), and a parabola
    # fit absorbs the offset's mean, slope and curvature over a segment: those move the
    # vertex and the crossing, and no residual shows them. What the residuals do show is the
    # rest of the same wander, as the residuals' correlation from frame to frame: a wander
    # that changes smoothly with the turn is alike over a few frames, white noise is not. Its
    # variance is the residuals' mean autocovariance at lags 1-3 (the white noise's is zero
    # there; Box & Jenkins 1976, sec. 2.1), its sd the wander. Each segment's parabola is
    # shifted by an independent offset of standard uncertainty
    # hypot(centroid_bias_px, wander_factor * wander), propagated to the heights and e.
    # centroid_bias_px (0.04 px) is the size of the errors left on synthetic trials with
    # known truth (bench/vision_accuracy.py), where the centroid hardly wanders;
    # wander_factor (4) was set on 80 renders of kgvision.synth.realistic with known truth
    # (seed 4242: the centroid wanders 0.03-0.2 px there, the errors of e are 5-10 times
    # what a 0.04 px offset gives) together with the first contact's height that the
    # comparison adds (pipelines.models.CONTACT_U_MM): with both, 97 % of the 62 measurable
    # runs lie within 1.96 u (82 % with this e_u alone), and 11 of the 12 DEM-made drops of
    # sample_media; checked on other seeds by bench/diagnosis_coverage.py
    # (docs/diagnosis.md, "Held-out labs and coverage")
    wander = [math.sqrt(max(float(np.mean([np.mean(rk[:-g] * rk[g:]) for g in (1, 2, 3)])),
                            0.0)) if len(rk) > 4 else 0.0 for rk in (r[:n1], r[n1:])]
    offs = [math.hypot(centroid_bias_px, wander_factor * w) for w in wander]
    if max(offs) > 0:
        dh = []
        for k, off in zip((2, 4), offs):            # c1 (fall), c2 (rebound)
            dp = np.zeros(5)
            dp[k] = off
            eb = _events(p + dp)
            h0b, h1b = eb[3] - eb[1], eb[3] - eb[5]
            dh.append((h0b - h0_px, h1b - h1_px, math.sqrt(max(h1b / h0b, 0.0)) - e))
        dh = np.array(dh)
        u0_px = math.hypot(u0_px, float(np.hypot(*dh[:, 0])))
        u1_px = math.hypot(u1_px, float(np.hypot(*dh[:, 1])))
        e_u = math.hypot(e_u, float(np.hypot(*dh[:, 2])))
    # (4) lack of fit, type A from the run's own frames: the joint model (one curvature,
    # a parabola per flight) extended in turn by a cubic term in the fall, a cubic term in
    # the rebound and the rebound's own curvature (LACK_OF_FIT_MODELS); what each moves the
    # heights and e beyond its sampling error, d^2 - (var_ext - var_joint) floored at 0
    # (lack_of_fit: Hausman 1978), estimates the squared bias of a path the parabolas do not
    # describe, added in quadrature (the terms taken as independent). Where the release is
    # extrapolated over many frames (a release cut by the view or hidden by the holder) a
    # fall bent by a smooth centroid drift moves the extrapolated vertex far more than any
    # residual shows (the wander term above sees only the drift's frame-to-frame part); at a
    # phone's rolling shutter the fall's and the rebound's curvatures differ (the rows are
    # read while the object moves across them: curvature a / (1 - tau v)^3 for a line time
    # tau and a row speed v, larger falling than rising). The same as the throw distance's
    # quadratic-against-cubic term (kgvision.measure.throw)
    lof = np.zeros(3)
    for terms in LACK_OF_FIT_MODELS:
        d, v = lack_of_fit(t[fall], y[fall], t[seg], y[seg], keep, terms)
        if np.all(np.isfinite(d)) and np.all(np.isfinite(v)):
            lof += np.maximum(d ** 2 - v, 0.0)
    u0_px = math.hypot(u0_px, math.sqrt(lof[0]))
    u1_px = math.hypot(u1_px, math.sqrt(lof[1]))
    e_u = math.hypot(e_u, math.sqrt(lof[2]))
    # (5) the pixel scale: a common factor of H0 and H1 (fully correlated), so it cancels in
    # e = sqrt(H1/H0) exactly and adds its relative uncertainty to each height
    rel_s = mm_per_px_u / s if s > 0 else 0.0
    H0_u = math.hypot(u0_px * s, H0 * rel_s)
    H1_u = math.hypot(u1_px * s, H1 * rel_s)
    # free-fall curvature vs g: a check on scale and frame rate together
    g_meas = 2 * p[0] * fps ** 2 * s / 1000.0
    if abs(g_meas / G_MPS2 - 1) > 0.05:
        flags.append("gravity_mismatch")
    if float(np.sqrt(np.mean(r ** 2))) > max(1.0, 2.0 * noise_px):
        flags.append("poor_parabola_fit")
    height = np.full(n_all, np.nan)
    height[frame_no] = np.where(found, (ev[3] - y) * s, np.nan)
    angle = np.full(n_all, np.nan)
    # the frames about the apex, else after the release, where the object is nearly still
    w = max(1, int(STILL_S * fps))
    elong = math.nan
    for lo, hi in ((ev[4] - w, ev[4] + w), (ev[0], ev[0] + 2 * w)):
        near = frame_no[(frame_no >= lo) & (frame_no <= hi)] if math.isfinite(lo) else []
        elong = silhouette_elongation(track, near)
        if math.isfinite(elong):
            break
    axis_withheld = None
    if math.isfinite(elong) and elong < ROUND_ELONGATION:
        # a near-round silhouette (a ball) has no long axis: its moments' angle is that of
        # the blur and the noise, not an orientation (65 deg on a real ping-pong drop)
        axis_withheld = (f"near-round silhouette (length^2/area {elong:.2f} < "
                         f"{ROUND_ELONGATION:g}): no axis to measure")
    else:
        angle[frame_no] = np.where(found, ang, np.nan)
    xpos = np.full(n_all, np.nan)
    xpos[frame_no] = np.where(found, x * s, np.nan)
    fall_f, seg_f = frame_no[fall], frame_no[seg]
    return BounceRecord(
        run_id=run_id, conditions=dict(conditions or {}), flags=tuple(flags),
        provenance=dict(provenance or {}) | {"g_fit_mps2": g_meas, "n_frames": n_all,
                                              "curvature_u_rel": float(
                                                  math.sqrt(max(cov[0, 0], 0.0)) / p[0]),
                                              "fit_rms_px": float(np.sqrt(np.mean(r ** 2))),
                                              "y_contact_px": ev[3], "y_release_px": ev[1],
                                              "y_apex_px": ev[5],
                                              "frames_fit": (int(fall_f[0]), int(seg_f[-1])),
                                              "frames_rebound": (int(seg_f[0]),
                                                                 int(seg_f[-1])),
                                              "frames_fall": (int(fall_f[0]),
                                                              int(fall_f[-1])),
                                              "frames_repeated": int(rep.sum()),
                                              "contact_seen_s": contact_s,
                                              "frames_trimmed": int(n_trim),
                                              "flight_fraction": flight_fraction,
                                              "centroid_wander_px": (float(wander[0]),
                                                                     float(wander[1])),
                                              "lack_of_fit_e": float(math.sqrt(lof[2])),
                                              "silhouette_elongation": elong,
                                              "axis_withheld": axis_withheld},
        H0_mm=H0, H0_mm_u=H0_u, H1_mm=H1, H1_mm_u=H1_u, e=e, e_u=e_u,
        mm_per_px=s, mm_per_px_u=mm_per_px_u,
        t_release_s=ev[0] / fps, t_contact_s=ev[2] / fps, t_apex_s=ev[4] / fps,
        t_s=np.arange(n_all) / fps, height_mm=height, orientation_deg=angle, x_mm=xpos)


def measure_bounce(frames, background: Background, fps: float, mm_per_px: float,
                   mm_per_px_u: float = 0.0, run_id: str = "", conditions=None,
                   provenance=None) -> BounceRecord | MeasurementFailure:
    """Track an iterable of frames against a background model and analyse the track."""
    track = track_frames(frames, background)
    return analyse_track(track, fps, mm_per_px, mm_per_px_u, run_id, conditions, provenance)


# type B uncertainty of gravity where the scale comes from it: g at the lab is not known,
# 9.78 to 9.83 m/s^2 over the Earth's latitudes and heights (a uniform spread of +-0.26 %,
# Moritz 2000, Geodetic Reference System 1980, J. Geodesy 74:128), 0.15 % one sigma
G_REL_U = 0.0015


def scale_from_flight(track: Track, fps: float) -> tuple[float, float]:
    """A first scale (mm/px) from the curvature of the track's free flight at the frame
    rate (``_tracks.free_flight``): ``g / (2 a fps^2)``; NaN where nothing flies."""
    from kgvision.measure._tracks import free_flight
    x, y, _a, found, border = track.arrays()
    rep = np.asarray(track.repeat, bool) if len(track.repeat) == len(y) else \
        np.zeros(len(y), bool)
    ok = found & ~border & ~rep
    t = np.flatnonzero(ok).astype(float)
    if len(t) < 5:
        return math.nan, math.nan
    mask, a0 = free_flight(t, x[ok], y[ok])
    if not (math.isfinite(a0) and a0 > 0 and mask.sum() >= 5):
        return math.nan, math.nan
    return G_MPS2 * 1000.0 / (2.0 * a0 * fps * fps), a0


def analyse_run(track: Track, fps: float, scale=None, run_id: str = "",
                conditions: dict | None = None, provenance: dict | None = None,
                g_tol: float = 0.05) -> BounceRecord | MeasurementFailure:
    """``analyse_track`` at the run's scale (``kgvision.measure.scale.Scale``), or at the
    scale gravity gives at the frame rate where there is none; the free fall's curvature
    checks a given scale (within ``g_tol``): a grid whose line hierarchy allows another
    reading (``Scale.alternatives``) takes the one gravity confirms, and a scale that
    gravity rules out fails the run with what was seen (the numbers it would have written
    would be heights of another size)."""
    prov = dict(provenance or {})
    if scale is None:
        s0, _a0 = scale_from_flight(track, fps)
        if not math.isfinite(s0):
            return MeasurementFailure(
                "no scale anywhere: runs.csv gives no mm_per_px, no scale bar (scale_x1_px, "
                "scale_y1_px, scale_x2_px, scale_y2_px, scale_mm) and no grid_mm, and no "
                f"free flight is seen to take the scale from gravity at {fps:g} fps", run_id)
        rec = analyse_track(track, fps, s0, 0.0, run_id, conditions, prov)
        if not rec:
            return rec
        s = s0 * G_MPS2 / rec.provenance["g_fit_mps2"]
        rec = analyse_track(track, fps, s, 0.0, run_id, conditions, prov)
        if not rec:
            return rec
        s = s * G_MPS2 / rec.provenance["g_fit_mps2"]
        # scale = g / (2 a fps^2): the curvature's fit uncertainty and gravity's (the
        # container's frame rate is taken as exact: a camera's clock is good to 1e-4)
        u_rel = math.hypot(rec.provenance["curvature_u_rel"], G_REL_U)
        f = s / rec.mm_per_px
        flags = tuple(q for q in rec.flags if q != "gravity_mismatch") + ("scale_from_gravity",)
        return rec.replace(
            H0_mm=rec.H0_mm * f, H1_mm=rec.H1_mm * f,
            H0_mm_u=math.hypot(rec.H0_mm_u * f, rec.H0_mm * f * u_rel),
            H1_mm_u=math.hypot(rec.H1_mm_u * f, rec.H1_mm * f * u_rel),
            mm_per_px=s, mm_per_px_u=s * u_rel, flags=flags,
            height_mm=rec.height_mm * f, x_mm=rec.x_mm * f if rec.x_mm is not None else None,
            provenance=rec.provenance | {"scale_source": "gravity", "g_fit_mps2": G_MPS2})
    rec = analyse_track(track, fps, scale.mm_per_px, scale.mm_per_px_u, run_id, conditions,
                        prov | {"scale_source": scale.source})
    if not rec:
        return rec
    g = rec.provenance["g_fit_mps2"]
    if abs(g / G_MPS2 - 1) <= g_tol:
        return rec.replace(flags=rec.flags + tuple(scale.flags))
    for alt in scale.alternatives:
        if abs(g * alt / scale.mm_per_px / G_MPS2 - 1) <= g_tol:
            r2 = analyse_track(track, fps, alt, scale.mm_per_px_u * alt / scale.mm_per_px,
                               run_id, conditions, prov | {"scale_source": scale.source})
            if r2 and abs(r2.provenance["g_fit_mps2"] / G_MPS2 - 1) <= g_tol:
                return r2.replace(flags=r2.flags + tuple(scale.flags)
                                  + ("grid_family_from_gravity",))
    s_g = scale.mm_per_px * G_MPS2 / g
    return MeasurementFailure(
        f"gravity rules the scale out: the free fall's curvature gives g = {g:.2f} m/s2 at "
        f"{scale.mm_per_px:.4g} mm/px ({scale.source}) and {fps:g} fps, {100 * (g / G_MPS2 - 1):+.0f} % "
        f"off 9.81 (tolerance {100 * g_tol:.0f} %); gravity says {s_g:.4g} mm/px. Check "
        "grid_mm (the pitch of the finest lines), mm_per_px or fps"
        + ("; at this frame rate a rolling shutter (rows read one after another, as a "
           "phone's) also bends the fall" if fps <= 120 else ""), run_id,
        {"record": rec})
