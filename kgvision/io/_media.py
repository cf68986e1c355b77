"""Media: videos (anything OpenCV reads: AVI/MJPG, MP4/MOV with H.264 or MPEG-4), Phantom
``.cine`` files, multi-page TIFF stacks, frame folders (natural sort) and single images.

Frames are streamed one at a time (generators), so memory does not grow with the number of
frames; only ``sample_frames`` holds a few frames at once, for background models.

What the measurements get (``iter_frames``, ``sample_frames``, ``read_image``): 8-bit frames,
(H, W) grey or (H, W, 3) BGR. Deeper frames (12-bit cine, 16-bit PNG/TIFF) are mapped to 8 bits
by one linear map for the whole media, from 0 .. 2**bit_depth - 1 onto 0 .. 255, so a 12-bit
frame's full range is kept (not clipped at 255, not divided by 256 into the dark) and every
frame of a recording gets the same map (a per-frame stretch would turn lamp flicker or a
passing object into a change of the background). ``bit_depth`` is the file's own statement
where it has one (a cine's ``RealBPP``), else the smallest of 8, 10, 12, 14 and 16 bits that
holds the brightest pixel of a few frames spread over the media. ``iter_frames_native`` gives
the frames at their own depth.

A media file that is truncated or corrupt is refused with a ``MediaError`` (a ``UserError``)
that says so and names the file, and the frame where one frame is at fault: the files'
structure is checked (``kgvision.io._integrity``) because decoders are lenient (a JPEG cut
short decodes with a grey lower part, a cut video just ends early), and a video that ends
before the frame count its container states is named with the first frame that is missing.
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
from kgvision.io import _integrity
from kgvision.io._cine import MediaError, read_cine_frame, read_cine_header

IMAGE_EXT = (".png", ".tif", ".tiff", ".jpg", ".jpeg", ".bmp")
TIFF_EXT = (".tif", ".tiff")
CINE_EXT = (".cine",)


@dataclass(frozen=True)
class MediaInfo:
    path: Path
    kind: str            # "video" (a container: AVI, MP4, MOV, cine), "stack" (multi-page
    #                      TIFF), "folder" or "image"
    n_frames: int
    width: int
    height: int
    fps: float           # container frame rate, NaN for folders, stacks and images
    bit_depth: int = 8   # significant bits of a sample (the 8-bit map's white is 2**b - 1)
    color: bool = False  # the media has colour (frames come as BGR with gray=False)
    container: str = ""  # "opencv", "cine", "tiff", "image" or "folder": who decodes it


def natural_key(name: str):
    """Natural sort: frame2 before frame10."""
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", name)]


def frame_files(folder: Path) -> list[Path]:
    files = [p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in IMAGE_EXT]
    return sorted(files, key=lambda p: natural_key(p.name))


# ------------------------------------------------------------------------- depth and colour

def depth_from_max(vmax: float, dtype) -> int:
    """Significant bits of a frame whose brightest sample is ``vmax``: 8 for 8-bit data, else
    the smallest of 8, 10, 12, 14 and 16 bits that holds it."""
    if np.dtype(dtype) == np.uint8:
        return 8
    for b in (8, 10, 12, 14, 16):
        if vmax <= (1 << b) - 1:
            return b
    return 16


def to_uint8(frame: np.ndarray, bit_depth: int) -> np.ndarray:
    """One frame at its native depth to 8 bits by the media's fixed map (module docstring)."""
    if frame.dtype == np.uint8:
        return frame
    if frame.dtype.kind == "f":
        # floating-point TIFF: 0..1 is the photometric range of such files
        return np.clip(frame * 255.0 + 0.5, 0, 255).astype(np.uint8)
    scale = 255.0 / ((1 << bit_depth) - 1)
    return np.clip(frame.astype(np.float32) * scale + 0.5, 0, 255).astype(np.uint8)


def _to_gray(frame: np.ndarray) -> np.ndarray:
    if frame.ndim == 3:
        return cv2.cvtColor(frame, cv2.COLOR_BGR2GRAY if frame.shape[2] == 3
                            else cv2.COLOR_BGRA2GRAY)
    return frame


def _to_bgr(frame: np.ndarray) -> np.ndarray:
    if frame.ndim == 2:
        return cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
    if frame.shape[2] == 4:
        return cv2.cvtColor(frame, cv2.COLOR_BGRA2BGR)
    return frame


def _shape_out(frame: np.ndarray, gray: bool) -> np.ndarray:
    return _to_gray(frame) if gray else _to_bgr(frame)


# ------------------------------------------------------------------------------- images

def _imread(path: Path, gray: bool) -> np.ndarray | None:
    """A still image at its native depth (8 or 16 bits), grey or BGR. TIFF through tifffile
    (any sample layout), the others through OpenCV (EXIF orientation applied)."""
    if path.suffix.lower() in TIFF_EXT:
        try:
            import tifffile
            img = tifffile.imread(path, key=0)
        except Exception:         # noqa: BLE001  left to the structure check's message
            return None
        img = _tiff_channels_last(img)
        if img.ndim == 3 and img.shape[-1] in (3, 4):
            img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR if img.shape[-1] == 3
                               else cv2.COLOR_RGBA2BGR)
        elif img.ndim != 2:
            return None
        return _shape_out(img, gray)
    flag = cv2.IMREAD_GRAYSCALE if gray else cv2.IMREAD_COLOR
    return cv2.imread(str(path), flag | cv2.IMREAD_ANYDEPTH)


def _tiff_channels_last(img: np.ndarray) -> np.ndarray:
    """A TIFF page of colour in separate planes (3 or 4, H, W) as (H, W, 3 or 4)."""
    if img.ndim == 3 and img.shape[0] in (3, 4) and img.shape[-1] not in (3, 4):
        return np.moveaxis(img, 0, -1)
    return img


def _read_checked(path: Path, gray: bool, what: str = "image") -> np.ndarray:
    """Read one image file or raise MediaError saying why (truncated, corrupt, unreadable)."""
    msg = _integrity.check_file(path)
    if msg:
        raise MediaError(msg if what == "image" else f"{what}: {msg}")
    img = _imread(path, gray)
    if img is None:
        raise MediaError(f"{what} {path} is unreadable (not a valid {path.suffix} file)"
                         if what == "image" else f"{what}: {path} is unreadable (not a valid "
                         f"{path.suffix} file)")
    return img


def _tiff_pages(path: Path) -> int:
    import tifffile
    try:
        with tifffile.TiffFile(path) as tf:
            return len(tf.pages)
    except Exception:             # noqa: BLE001
        return 0


# ------------------------------------------------------------------------------- sources

class _Source:
    """One media: its info, and its frames at native depth (random access or a stream)."""

    info: MediaInfo

    def frame(self, i: int, gray: bool) -> np.ndarray:
        raise NotImplementedError

    def stream(self, start: int, stop: int | None, gray: bool) -> Iterator[np.ndarray]:
        n = self.info.n_frames
        stop = n if stop is None else min(stop, n)
        for i in range(max(start, 0), stop):
            yield self.frame(i, gray)

    def native(self, i: int, gray: bool = True) -> np.ndarray:
        return self.frame(i, gray)

    def close(self):
        pass


def _depth_of(frames: list[np.ndarray]) -> int:
    dt = frames[0].dtype
    if dt == np.uint8:
        return 8
    if dt.kind == "f":
        return 8
    return depth_from_max(max(float(f.max()) for f in frames), dt)


def _spread(n: int, k: int = 5) -> list[int]:
    return sorted({int(round(v)) for v in np.linspace(0, n - 1, min(n, k))})


class _ImageSource(_Source):
    def __init__(self, path: Path):
        self.path = path
        img = _read_checked(path, gray=False)
        self._color = img.ndim == 3 and not _is_grey_bgr(img)
        self.info = MediaInfo(path, "image", 1, img.shape[1], img.shape[0], math.nan,
                              _depth_of([img]), self._color, "image")

    def frame(self, i, gray):
        if i != 0:
            raise IndexError(i)
        return _read_checked(self.path, gray)


def _is_grey_bgr(img: np.ndarray) -> bool:
    s = img[::8, ::8]
    return bool(np.array_equal(s[..., 0], s[..., 1]) and np.array_equal(s[..., 1], s[..., 2]))


class _FolderSource(_Source):
    def __init__(self, path: Path):
        self.path = path
        self.files = frame_files(path)
        if not self.files:
            raise MediaError(f"frame folder {path} holds no PNG/TIFF/JPEG frames")
        for i, f in enumerate(self.files):   # structure checks of every frame, no decoding
            msg = _integrity.check_file(f)
            if msg:
                raise MediaError(f"frame folder {path}, frame {i}: {msg}")
        picks = _spread(len(self.files), 3)
        imgs = [self._read(i, False) for i in picks]
        f0 = imgs[0]
        self.shape = f0.shape[:2]
        self.info = MediaInfo(path, "folder", len(self.files), f0.shape[1], f0.shape[0],
                              math.nan, _depth_of(imgs),
                              f0.ndim == 3 and not _is_grey_bgr(f0), "folder")

    def _read(self, i, gray):
        f = self.files[i]
        img = _imread(f, gray)
        if img is None:
            msg = _integrity.check_file(f) or f"{f} is unreadable (not a valid {f.suffix} file)"
            raise MediaError(f"frame folder {self.path}, frame {i}: {msg}")
        return img

    def frame(self, i, gray):
        img = self._read(i, gray)
        if img.shape[:2] != self.shape:
            raise MediaError(f"frame folder {self.path}, frame {i} ({self.files[i].name}): "
                             f"{img.shape[1]} x {img.shape[0]} px, the first frame is "
                             f"{self.shape[1]} x {self.shape[0]} px")
        return img


class _StackSource(_Source):
    """A multi-page TIFF: one frame per page (tifffile)."""

    def __init__(self, path: Path):
        import tifffile
        self.path = path
        msg = _integrity.check_tiff(path)
        if msg:
            raise MediaError(msg.replace("image ", "TIFF stack ", 1))
        self.tf = tifffile.TiffFile(path)
        n = len(self.tf.pages)
        picks = _spread(n, 5)
        imgs = [self._page(i) for i in picks]
        f0 = imgs[0]
        self.shape = f0.shape
        self.info = MediaInfo(path, "stack", n, f0.shape[1], f0.shape[0], math.nan,
                              _depth_of(imgs), f0.ndim == 3, "tiff")

    def _page(self, i):
        try:
            img = _tiff_channels_last(self.tf.asarray(key=i))
        except Exception as exc:  # noqa: BLE001
            raise MediaError(f"TIFF stack {self.path}, frame {i}: cannot be decoded ({exc})")
        if img.ndim == 3 and img.shape[-1] in (3, 4):
            img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR if img.shape[-1] == 3
                               else cv2.COLOR_RGBA2BGR)
        elif img.ndim != 2:
            raise MediaError(f"TIFF stack {self.path}, frame {i}: pages of shape {img.shape} "
                             "are neither grey nor RGB images")
        return img

    def frame(self, i, gray):
        img = self._page(i)
        if img.shape != self.shape:
            raise MediaError(f"TIFF stack {self.path}, frame {i}: shape {img.shape}, the first "
                             f"page is {self.shape}")
        return _shape_out(img, gray)

    def close(self):
        self.tf.close()


class _CineSource(_Source):
    def __init__(self, path: Path):
        self.hdr = read_cine_header(path)
        h = self.hdr
        self.info = MediaInfo(path, "video", h.n_frames, h.width, h.height, h.fps,
                              h.real_bpp, h.color, "cine")

    def frame(self, i, gray):
        return _shape_out(read_cine_frame(self.hdr, i), gray)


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


# the longest run of frames ``sample`` decodes through rather than seek across (x264's
# default keyframe interval: a seek costs up to that many decodes anyway)
_SEEK_GAP = 250

# containers whose frame count is their index's (exact); others' is an estimate from the
# duration, and a stream may end a frame or two short of it
EXACT_COUNT_EXT = (".avi", ".mp4", ".mov", ".m4v")


class _VideoSource(_Source):
    def __init__(self, path: Path):
        self.path = path
        msg = _integrity.check_file(path)
        if msg:
            raise MediaError(msg)
        cap = cv2.VideoCapture(str(path))
        try:
            if not cap.isOpened():
                raise MediaError(f"media {path} is unreadable (OpenCV cannot open it as "
                                 "video or image)")
            ok, frame = cap.read()
            if not ok or frame is None:
                raise MediaError(f"video {path} has no readable frame (corrupt or empty)")
            n = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
            fps = float(cap.get(cv2.CAP_PROP_FPS))
        finally:
            cap.release()
        fps = fps if fps > 0 and math.isfinite(fps) else math.nan
        self.exact = path.suffix.lower() in EXACT_COUNT_EXT and n > 0
        self.info = MediaInfo(path, "video", max(n, 1), frame.shape[1], frame.shape[0], fps,
                              8, not _is_grey_bgr(frame), "opencv")

    def _missing(self, i: int) -> MediaError:
        n = self.info.n_frames
        return MediaError(f"video {self.path}: frame {i} of {n} cannot be decoded (the "
                          f"container lists {n} frames; the file is cut short or corrupt)")

    def stream(self, start, stop, gray):
        cap, raw = _open_video(self.path, gray)
        if not cap.isOpened():
            raise MediaError(f"video {self.path} is unreadable")
        n = self.info.n_frames
        try:
            if start:
                cap.set(cv2.CAP_PROP_POS_FRAMES, start)
            i = start
            while stop is None or i < stop:
                ok, frame = cap.read()
                if not ok or frame is None:
                    short = n - i if stop is None else min(stop, n) - i
                    if short > (0 if self.exact else max(2, n // 100)):
                        raise self._missing(i)
                    break
                if frame.shape[:2] != (self.info.height, self.info.width):
                    raise MediaError(f"video {self.path}: frame {i} is {frame.shape[1]} x "
                                     f"{frame.shape[0]} px, the first is {self.info.width} x "
                                     f"{self.info.height} px (corrupt stream)")
                yield frame if raw or not gray else _to_gray(frame)
                i += 1
        finally:
            cap.release()

    def frame(self, i, gray):
        cap, raw = _open_video(self.path, gray)
        try:
            cap.set(cv2.CAP_PROP_POS_FRAMES, int(i))
            ok, frame = cap.read()
        finally:
            cap.release()
        if not ok or frame is None:
            raise self._missing(i)
        return frame if raw or not gray else _to_gray(frame)

    def sample(self, idx, gray):
        # Read forward, seeking only across a long gap: a seek (CAP_PROP_POS_FRAMES) makes
        # FFmpeg decode again from the keyframe before the target, which in a short clip with
        # few keyframes is most of the frames before it: the bounce measurement's 36 seeks
        # into a 280-frame video cost 7 times what reading on costs (grab: decode without the
        # copy out; sample_media's 93 videos, 459 s of seeking against 62 s). The pictures
        # are the decoder's same output either way (tests/kgvision/io/test_sample_frames.py
        # compares them with a seek per frame).
        cap, raw = _open_video(self.path, gray)
        out = []
        pos = 0                       # the frame the next read returns (-1: unknown)
        try:
            for i in (int(j) for j in idx):
                if pos < 0 or i < pos or i - pos > _SEEK_GAP:
                    cap.set(cv2.CAP_PROP_POS_FRAMES, i)
                    pos = i
                ok = True
                while ok and pos < i:
                    ok = cap.grab()
                    pos += 1
                ok, frame = cap.read() if ok else (False, None)
                pos = pos + 1 if ok else -1
                out.append(None if not ok else
                           frame if raw or not gray else _to_gray(frame))
        finally:
            cap.release()
        return out


def open_media(path) -> _Source:
    """The frame source for ``path``; raises MediaError (a UserError) naming the file if it
    is not readable media or is truncated or corrupt."""
    path = Path(path)
    if path.is_dir():
        return _FolderSource(path)
    if not path.exists():
        raise MediaError(f"media {path} not found")
    ext = path.suffix.lower()
    if ext in CINE_EXT:
        return _CineSource(path)
    if ext in TIFF_EXT and _tiff_pages(path) > 1:
        return _StackSource(path)
    if ext in IMAGE_EXT:
        return _ImageSource(path)
    return _VideoSource(path)


def probe_media(path: Path) -> tuple[str | None, MediaInfo | None]:
    """(message, None) if the media cannot be read or is truncated or corrupt, else
    (None, info)."""
    try:
        src = open_media(path)
    except UserError as exc:
        return str(exc), None
    src.close()
    return None, src.info


def media_info(path) -> MediaInfo:
    msg, info = probe_media(Path(path))
    if msg:
        raise MediaError(msg)
    return info


def iter_frames_native(path, gray: bool = True, start: int = 0,
                       stop: int | None = None) -> Iterator[np.ndarray]:
    """Stream the frames at their own depth (uint8 or uint16; ``media_info(path).bit_depth``
    significant bits), grey or BGR."""
    src = open_media(path)
    try:
        yield from src.stream(start, stop, gray)
    finally:
        src.close()


def iter_frames(path, gray: bool = True, start: int = 0,
                stop: int | None = None) -> Iterator[np.ndarray]:
    """Stream the frames of a video, cine, TIFF stack, frame folder or image (one frame),
    8-bit (the media's fixed map from its bit depth, module docstring)."""
    src = open_media(path)
    try:
        b = src.info.bit_depth
        for f in src.stream(start, stop, gray):
            yield to_uint8(f, b)
    finally:
        src.close()


def read_image(path, gray: bool = True) -> np.ndarray:
    """The first frame of any media (the photo itself for an image), 8-bit."""
    for f in iter_frames(path, gray=gray, stop=1):
        return f
    raise MediaError(f"media {path} has no readable frame")


def sample_frames(path, n: int = 25, gray: bool = True, start: int = 0,
                  stop: int | None = None, return_index: bool = False):
    """``n`` frames spread evenly over the media (or frames ``start`` to ``stop``), stacked
    (n, H, W), 8-bit: for background models. ``return_index`` also gives the frame numbers."""
    src = open_media(path)
    try:
        info = src.info
        count = info.n_frames
        stop = count if stop is None else min(stop, count)
        start = min(max(start, 0), max(stop - 1, 0))
        idx = np.unique(np.linspace(start, max(stop - 1, start), min(n, stop - start))
                        .round().astype(int))
        if isinstance(src, _VideoSource):
            out = src.sample(idx, gray)   # the same decoding path as iter_frames
        else:
            out = [src.frame(int(i), gray) for i in idx]
        keep = [i for i, o in zip(idx, out) if o is not None]
        out = [to_uint8(o, info.bit_depth) for o in out if o is not None]
    finally:
        src.close()
    if not out:
        raise MediaError(f"media {path} has no readable frame")
    return (np.stack(out), np.array(keep)) if return_index else np.stack(out)
