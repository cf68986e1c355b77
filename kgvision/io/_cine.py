"""Phantom ``.cine`` files (Vision Research), read directly.

The layout follows Vision Research's published "Cine File Format" (Phantom SDK, structures
``CINEFILEHEADER``, ``BITMAPINFOHEADER``, ``SETUP``, all little-endian and byte-packed):

* ``CINEFILEHEADER`` (44 bytes at 0): ``Type`` "CI", ``Headersize`` 44, ``Compression``
  (0 grey or interpolated colour, 1 JPEG, 2 uninterpolated raw sensor data), ``Version``,
  ``FirstMovieImage``, ``TotalImageCount``, ``FirstImageNo``, ``ImageCount`` and the byte
  offsets ``OffImageHeader``, ``OffSetup``, ``OffImageOffsets``, then ``TriggerTime``.
* ``BITMAPINFOHEADER`` (40 bytes at ``OffImageHeader``): width, height (positive: rows stored
  bottom-up, as in a Windows DIB), ``biBitCount`` (8, 16 mono; 24, 48 colour) and
  ``biSizeImage``.
* ``SETUP`` (at ``OffSetup``): ``Mark`` "ST" at byte 140, its ``Length`` at 142, the 16-bit
  legacy ``FrameRate16`` at 0, ``FrameRate`` (uint32, frames per second) at 768, ``CFA`` at
  808 and ``RealBPP`` (the sensor's bit depth: 8 to 16) at 896.
* ``OffImageOffsets``: one int64 file offset per image. Each image starts with an
  annotation block (``AnnotationSize`` uint32, that many bytes in all, the last four of them
  the ``ImageSize``), then ``ImageSize`` bytes of pixels.

Pixels are 8 or 16 bits per sample (16-bit samples hold ``RealBPP`` significant bits: a
12-bit camera writes 0..4095), or packed: 10 bits (4 pixels in 5 bytes) and 12 bits (2
pixels in 3 bytes), most significant bit first. Packed images are stored top-down (what
files from the cameras show, as documented by the ``pims`` Cine reader of Kleckner and
Caswell), unpacked ones bottom-up. The packing is told by ``ImageSize`` against the pixel
count. JPEG-compressed and raw (uninterpolated Bayer) cines are refused with a reason.

``write_cine`` writes the same layout (8- or 16-bit, or packed 10/12-bit; mono or BGR
colour): for tests and the realistic renderer's Phantom output.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kgvision.errors import UserError

HEADER = struct.Struct("<2sHHHiIiIIIIQ")          # CINEFILEHEADER, 44 bytes
BITMAP = struct.Struct("<IiiHHIIiiII")            # BITMAPINFOHEADER, 40 bytes
SETUP_FRAME_RATE16 = 0
SETUP_MARK = 140
SETUP_LENGTH = 142
SETUP_FRAME_RATE = 768
SETUP_CFA = 808
SETUP_REAL_BPP = 896
SETUP_SIZE = 1024           # what write_cine writes: every field read here, zeros elsewhere


class MediaError(UserError):
    """A media file that is truncated, corrupt or of a form the suite cannot decode. The
    message names the file (and the frame, where one frame is at fault)."""


@dataclass(frozen=True)
class CineHeader:
    path: Path
    n_frames: int
    width: int
    height: int
    bottom_up: bool
    bit_count: int           # biBitCount: 8 or 16 (mono), 24 or 48 (colour)
    real_bpp: int            # significant bits of a sample
    fps: float
    compression: int
    cfa: int
    image_size: int
    offsets: tuple[int, ...]

    @property
    def color(self) -> bool:
        return self.bit_count in (24, 48)


def _u32(buf: bytes, at: int) -> int:
    return struct.unpack_from("<I", buf, at)[0] if at + 4 <= len(buf) else 0


def read_cine_header(path) -> CineHeader:
    """Parse and check a cine file's headers and image offsets (no pixels are read).
    Raises MediaError naming the file, and the frame for a frame past the file's end."""
    path = Path(path)
    size = path.stat().st_size
    with open(path, "rb") as f:
        head = f.read(HEADER.size)
        if len(head) < HEADER.size or head[:2] != b"CI":
            raise MediaError(f"Phantom cine {path} is not a cine file (no 'CI' header)")
        (_, hsize, comp, _ver, _first_movie, _total, _first_no, count, off_bmp, off_setup,
         off_offsets, _trig) = HEADER.unpack(head)
        for name, off, need in (("image header", off_bmp, BITMAP.size),
                                ("setup", off_setup, 144),
                                ("image offsets", off_offsets, 8 * max(count, 1))):
            if off + need > size:
                raise MediaError(f"Phantom cine {path} is cut short: its {name} at byte {off} "
                                 f"lies past the end of the file ({size} bytes)")
        if count < 1:
            raise MediaError(f"Phantom cine {path} holds no image (ImageCount 0)")
        f.seek(off_bmp)
        (_bsize, width, height, _planes, bits, _bcomp, img_size, *_rest) = \
            BITMAP.unpack(f.read(BITMAP.size))
        f.seek(off_setup)
        setup = f.read(min(max(off_offsets - off_setup, 0), 1 << 16) or SETUP_SIZE)
        f.seek(off_offsets)
        offsets = struct.unpack(f"<{count}q", f.read(8 * count))
    if width <= 0 or height == 0:
        raise MediaError(f"Phantom cine {path} has an empty image ({width} x {height})")
    h = abs(height)
    fps = float(_u32(setup, SETUP_FRAME_RATE))
    if fps <= 0:      # files older than the 32-bit field: the 16-bit one
        fps = float(struct.unpack_from("<H", setup, SETUP_FRAME_RATE16)[0]) if setup else 0.0
    fps = fps if fps > 0 else math.nan
    real_bpp = _u32(setup, SETUP_REAL_BPP)
    if not 8 <= real_bpp <= 16:
        real_bpp = 8 if bits in (8, 24) else 16
    cfa = _u32(setup, SETUP_CFA)
    if comp == 1:
        raise MediaError(f"Phantom cine {path} is JPEG-compressed: save it uncompressed "
                         "(grey or interpolated colour) from the Phantom software")
    if comp == 2:
        raise MediaError(f"Phantom cine {path} holds raw (uninterpolated) sensor data: save it "
                         "as an interpolated colour or grey cine from the Phantom software")
    if bits not in (8, 16, 24, 48):
        raise MediaError(f"Phantom cine {path}: unsupported bit count {bits} "
                         "(8 or 16 mono, 24 or 48 colour)")
    if img_size <= 0:
        img_size = width * h * bits // 8
    for i, o in enumerate(offsets):
        if o <= 0 or o + 8 > size:
            raise MediaError(f"Phantom cine {path} is cut short: frame {i} of {count} starts at "
                             f"byte {o}, past the end of the file ({size} bytes)")
    hdr = CineHeader(path, count, width, h, height > 0, bits, real_bpp, fps, comp, cfa,
                     img_size, tuple(int(o) for o in offsets))
    # the last frame's pixels must be in the file (a cut file loses its last frames)
    _frame_span(hdr, count - 1, size)
    return hdr


def _frame_span(hdr: CineHeader, i: int, size: int | None = None) -> tuple[int, int]:
    """(start of pixels, their byte count) of frame ``i``, checked against the file size."""
    size = hdr.path.stat().st_size if size is None else size
    with open(hdr.path, "rb") as f:
        f.seek(hdr.offsets[i])
        ann = f.read(4)
        ann_size = struct.unpack("<I", ann)[0] if len(ann) == 4 else 0
        if ann_size < 8 or hdr.offsets[i] + ann_size > size:
            raise MediaError(f"Phantom cine {hdr.path} is corrupt or cut short at frame {i} of "
                             f"{hdr.n_frames}: its annotation block (byte {hdr.offsets[i]}) "
                             "is broken")
        f.seek(hdr.offsets[i] + ann_size - 4)
        n = struct.unpack("<I", f.read(4))[0]
    start = hdr.offsets[i] + ann_size
    if start + n > size:
        raise MediaError(f"Phantom cine {hdr.path} is cut short at frame {i} of {hdr.n_frames}: "
                         f"its {n} bytes of pixels end past the end of the file ({size} bytes)")
    return start, n


def _unpack10(b: np.ndarray) -> np.ndarray:
    """4 pixels in 5 bytes, most significant bit first."""
    a = b.reshape(-1, 5).astype(np.uint16)
    out = np.empty((a.shape[0], 4), np.uint16)
    out[:, 0] = (a[:, 0] << 2) | (a[:, 1] >> 6)
    out[:, 1] = ((a[:, 1] & 0x3F) << 4) | (a[:, 2] >> 4)
    out[:, 2] = ((a[:, 2] & 0x0F) << 6) | (a[:, 3] >> 2)
    out[:, 3] = ((a[:, 3] & 0x03) << 8) | a[:, 4]
    return out.ravel()


def _unpack12(b: np.ndarray) -> np.ndarray:
    """2 pixels in 3 bytes, most significant bit first."""
    a = b.reshape(-1, 3).astype(np.uint16)
    out = np.empty((a.shape[0], 2), np.uint16)
    out[:, 0] = (a[:, 0] << 4) | (a[:, 1] >> 4)
    out[:, 1] = ((a[:, 1] & 0x0F) << 8) | a[:, 2]
    return out.ravel()


def _pack10(v: np.ndarray) -> bytes:
    a = v.astype(np.uint16).reshape(-1, 4)
    out = np.empty((a.shape[0], 5), np.uint8)
    out[:, 0] = a[:, 0] >> 2
    out[:, 1] = ((a[:, 0] & 0x03) << 6) | (a[:, 1] >> 4)
    out[:, 2] = ((a[:, 1] & 0x0F) << 4) | (a[:, 2] >> 6)
    out[:, 3] = ((a[:, 2] & 0x3F) << 2) | (a[:, 3] >> 8)
    out[:, 4] = a[:, 3] & 0xFF
    return out.tobytes()


def _pack12(v: np.ndarray) -> bytes:
    a = v.astype(np.uint16).reshape(-1, 2)
    out = np.empty((a.shape[0], 3), np.uint8)
    out[:, 0] = a[:, 0] >> 4
    out[:, 1] = ((a[:, 0] & 0x0F) << 4) | (a[:, 1] >> 8)
    out[:, 2] = a[:, 1] & 0xFF
    return out.tobytes()


def read_cine_frame(hdr: CineHeader, i: int) -> np.ndarray:
    """Frame ``i`` at its native depth: uint8 or uint16, (H, W) mono or (H, W, 3) BGR."""
    if not 0 <= i < hdr.n_frames:
        raise IndexError(i)
    start, n = _frame_span(hdr, i)
    w, h = hdr.width, hdr.height
    npx = w * h * (3 if hdr.color else 1)
    with open(hdr.path, "rb") as f:
        f.seek(start)
        raw = np.frombuffer(f.read(n), np.uint8)
    bits = n * 8 / npx
    top_down = not hdr.bottom_up
    if bits == 8:
        px = raw[:npx]
    elif bits == 16:
        px = raw[:2 * npx].view("<u2")
    elif bits == 10 and npx % 4 == 0:
        px, top_down = _unpack10(raw[:npx * 5 // 4]), True
    elif bits == 12 and npx % 2 == 0:
        px, top_down = _unpack12(raw[:npx * 3 // 2]), True
    else:
        raise MediaError(f"Phantom cine {hdr.path}, frame {i}: {n} bytes of pixels for "
                         f"{w} x {h} pixels is neither 8/16-bit nor packed 10/12-bit")
    img = px.reshape((h, w, 3) if hdr.color else (h, w))
    return np.ascontiguousarray(img if top_down else img[::-1])


def write_cine(path, frames, fps: float, real_bpp: int | None = None,
               packed: int | None = None) -> Path:
    """Write ``frames`` (uint8 or uint16, (H, W) mono or (H, W, 3) BGR, all one shape) as
    a Phantom cine with frame rate ``fps``. ``real_bpp``: significant bits of the samples
    (default 8 for uint8, 16 for uint16); ``packed`` 10 or 12 packs mono frames that many
    bits per pixel (values must fit)."""
    frames = [np.asarray(f) for f in frames]
    if not frames:
        raise ValueError("write_cine: no frames")
    f0 = frames[0]
    h, w = f0.shape[:2]
    color = f0.ndim == 3
    bits = (8 if f0.dtype == np.uint8 else 16) * (3 if color else 1)
    real_bpp = real_bpp or (8 if f0.dtype == np.uint8 else 16)
    if packed is not None and (packed not in (10, 12) or color):
        raise ValueError("packed must be 10 or 12, for mono frames")
    if packed:
        img_size = w * h * packed // 8
    else:
        img_size = w * h * bits // 8
    n = len(frames)
    off_bmp = HEADER.size
    off_setup = off_bmp + BITMAP.size
    off_offsets = off_setup + SETUP_SIZE
    first = off_offsets + 8 * n
    ann = 8                      # the smallest annotation block: its size and ImageSize
    offsets = [first + k * (ann + img_size) for k in range(n)]
    setup = bytearray(SETUP_SIZE)
    struct.pack_into("<H", setup, SETUP_FRAME_RATE16, min(int(round(fps)), 65535))
    setup[SETUP_MARK:SETUP_MARK + 2] = b"ST"
    struct.pack_into("<H", setup, SETUP_LENGTH, SETUP_SIZE)
    struct.pack_into("<I", setup, SETUP_FRAME_RATE, int(round(fps)))
    struct.pack_into("<I", setup, SETUP_REAL_BPP, packed or real_bpp)
    path = Path(path)
    with open(path, "wb") as out:
        out.write(HEADER.pack(b"CI", HEADER.size, 0, 1, 0, n, 0, n, off_bmp, off_setup,
                              off_offsets, 0))
        out.write(BITMAP.pack(BITMAP.size, w, h, 1, bits, 256 if packed else 0, img_size,
                              0, 0, 0, 0))
        out.write(bytes(setup))
        out.write(struct.pack(f"<{n}q", *offsets))
        for fr in frames:
            if fr.shape != f0.shape or fr.dtype != f0.dtype:
                raise ValueError("write_cine: frames differ in shape or type")
            out.write(struct.pack("<II", ann, img_size))
            if packed:
                v = fr.ravel()
                out.write(_pack10(v) if packed == 10 else _pack12(v))   # top-down
            else:
                out.write(np.ascontiguousarray(fr[::-1]).astype(
                    "<u2" if fr.dtype != np.uint8 else np.uint8).tobytes())
    return path
