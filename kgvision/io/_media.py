"""Media: videos (anything OpenCV reads), frame folders (natural sort) and single images.

Frames are streamed one at a time (generators), so memory does not grow with the number of
frames; only ``sample_frames`` holds a few frames at once, for background models.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np

from kgvision.errors import UserError

IMAGE_EXT = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")


@dataclass(frozen=True)
class MediaInfo:
    path: Path
    kind: str            # "video", "folder" or "image"
    n_frames: int
    width: int
    height: int
    fps: float           # container frame rate, NaN for folders and images


def natural_key(name: str):
    """Natural sort: frame2 before frame10."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def frame_files(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXT]
    return sorted(files, key=lambda p: natural_key(p.name))


def _read_image(path: Path, gray: bool = True) -> np.ndarray | None:
    flag = cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR
    img = cv2.imread(str(path), flag | cv2.IMREAD_ANYDEPTH)
    if img is None:
        return None
    if img.dtype != np.uint8:  # 16-bit TIFF and friends: scale to 8 bits
        img = cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return img


def probe_media(path: Path) -> tuple[str | None, MediaInfo | None]:
    """(message, None) if the media cannot be read, else (None, info)."""
    path = Path(path)
    if path.is_dir():
        files = frame_files(path)
        if not files:
            return f"frame folder {path} holds no PNG/TIFF/JPEG frames", None
        img = _read_image(files[0])
        if img is None:
            return f"frame {files[0]} is unreadable", None
        return None, MediaInfo(path, "folder", len(files), img.shape[1], img.shape[0], math.nan)
    if path.suffix.lower() in IMAGE_EXT:
        img = _read_image(path)
        if img is None:
            return f"image {path} is unreadable (not a valid {path.suffix} file)", None
        return None, MediaInfo(path, "image", 1, img.shape[1], img.shape[0], math.nan)
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return f"media {path} is unreadable (OpenCV cannot open it as video or image)", None
        ok, frame = cap.read()
        if not ok or frame is None:
            return f"video {path} has no readable frame", None
        n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        fps = float(cap.get(cv2.CAP_PROP_FPS))
        fps = fps if fps > 0 and math.isfinite(fps) else math.nan
        return None, MediaInfo(path, "video", max(n, 1), frame.shape[1], frame.shape[0], fps)
    finally:
        cap.release()


def media_info(path) -> MediaInfo:
    msg, info = probe_media(Path(path))
    if msg:
        raise UserError(msg)
    return info


def _gray(frame: np.ndarray) -> np.ndarray:
    if frame.ndim == 3:
        return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY)
    return frame


def _open_video(path: Path, gray: bool):
    """(capture, raw): with ``gray``, ask FFmpeg for the decoded picture without colour
    conversion; for YUV codecs that is the luma plane, the grey image, at about twice the
    speed of decoding to BGR and converting back. ``raw`` False: frames come as BGR."""
    if gray:
        cap = cv2.VideoCapture(str(path))
        if cap.isOpened() and cap.set(cv2.CAP_PROP_CONVERT_RGB, 0):
            w = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))
            h = int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
            # FFmpeg's backend warns once per process that it hands out the YUV picture as
            # 8UC1, which is what is wanted here: OpenCV's warnings are silenced from here on
            cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_ERROR)
            ok, f = cap.read()
            if ok and f is not None and f.ndim == 2 and f.shape == (h, w) and \
                    f.dtype == np.uint8:
                cap.set(cv2.CAP_PROP_POS_FRAMES, 0)
                return cap, True
        cap.release()
    return cv2.VideoCapture(str(path)), False


def iter_frames(path, gray: bool = True, start: int = 0,
                stop: int | None = None) -> Iterator[np.ndarray]:
    """Stream the frames of a video, frame folder or image (one frame), 8-bit."""
    path = Path(path)
    if path.is_dir():
        for f in frame_files(path)[start:stop]:
            img = _read_image(f, gray)
            if img is None:
                raise UserError(f"frame {f} is unreadable")
            yield img
        return
    if path.suffix.lower() in IMAGE_EXT:
        if start == 0 and (stop is None or stop > 0):
            img = _read_image(path, gray)
            if img is None:
                raise UserError(f"image {path} is unreadable")
            yield img
        return
    cap, raw = _open_video(path, gray)
    if not cap.isOpened():
        raise UserError(f"video {path} is unreadable")
    try:
        if start:
            cap.set(cv2.CAP_PROP_POS_FRAMES, start)
        i = start
        while stop is None or i < stop:
            ok, frame = cap.read()
            if not ok:
                break
            yield frame if raw or not gray else _gray(frame)
            i += 1
    finally:
        cap.release()


def read_image(path, gray: bool = True) -> np.ndarray:
    """The first frame of any media (the photo itself for an image)."""
    for f in iter_frames(path, gray=gray, stop=1):
        return f
    raise UserError(f"media {path} has no readable frame")


def sample_frames(path, n: int = 25, gray: bool = True, start: int = 0,
                  stop: int | None = None, return_index: bool = False):
    """``n`` frames spread evenly over the media (or frames ``start`` to ``stop``), stacked
    (n, H, W): for background models. ``return_index`` also gives the frame numbers."""
    info = media_info(path)
    count = info.n_frames
    stop = count if stop is None else min(stop, count)
    start = min(max(start, 0), max(stop - 1, 0))
    idx = np.unique(np.linspace(start, max(stop - 1, start), min(n, stop - start))
                    .round().astype(int))
    if info.kind == "folder":
        files = frame_files(Path(path))
        out = [_read_image(files[i], gray) for i in idx]
    elif info.kind == "image":
        out = [read_image(path, gray)]
    else:
        cap, raw = _open_video(Path(path), gray)   # the same decoding path as iter_frames
        out = []
        try:
            for i in idx:
                cap.set(cv2.CAP_PROP_POS_FRAMES, int(i))
                ok, frame = cap.read()
                if ok:
                    out.append(frame if raw or not gray else _gray(frame))
        finally:
            cap.release()
    keep = [i for i, o in zip(idx, out) if o is not None]
    out = [o for o in out if o is not None]
    if not out:
        raise UserError(f"media {path} has no readable frame")
    return (np.stack(out), np.array(keep[:len(out)])) if return_index else np.stack(out)
