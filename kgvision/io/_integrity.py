"""Structure checks that tell a truncated or corrupt media file from a good one.

Decoders are lenient: libjpeg decodes a JPEG cut short and fills its lower part with grey
(it only warns), FFmpeg stops reading a cut video without an error. So the suite checks the
files' own structure, from the published formats, before trusting the pixels:

* JPEG (ITU-T T.81, B.2): after the last start-of-scan marker (FF DA) the entropy-coded
  data must end with the end-of-image marker FF D9; inside it a data FF is always followed
  by 00 or a restart marker, so an FF D9 there is the real end.
* PNG (ISO/IEC 15948, 5.3): chunks of length, type, data and a CRC-32 of type and data,
  ending with IEND; a chunk whose data run past the file's end is a cut file, a CRC
  mismatch a corrupt chunk.
* TIFF: every strip or tile of every page must lie inside the file (tifffile's offsets).
* AVI (RIFF): each top-level ``RIFF`` chunk's declared size must fit in the file.
* MP4 / MOV (ISO/IEC 14496-12, 4.2): top-level boxes of 32- or 64-bit size must tile the
  file; a box (usually ``mdat``) that runs past the end is a cut file; a file without a
  ``moov`` box has no index of its frames.

Each check returns None or a message naming the file and what is wrong.
"""
from __future__ import annotations

import struct
import zlib
from pathlib import Path


def check_jpeg(path: Path) -> str | None:
    with open(path, "rb") as f:
        f.seek(0, 2)
        size = f.tell()
        f.seek(max(size - 256, 0))
        tail = f.read()
        if b"\xff\xd9" in tail:   # the common case; trailers after EOI are short
            f.seek(0)
            if f.read(2) == b"\xff\xd8":
                return None
        f.seek(0)
        data = f.read()
    if data[:2] != b"\xff\xd8":
        return f"image {path} is not a JPEG file (no start-of-image marker)"
    sos = data.rfind(b"\xff\xda")
    if sos < 0:
        return f"image {path} is truncated or corrupt: its JPEG data has no image scan"
    if data.find(b"\xff\xd9", sos) < 0:
        return (f"image {path} is truncated: its JPEG data ends after {size} bytes without "
                "the end-of-image marker (the missing lower part would decode grey)")
    return None


def check_png(path: Path, crc: bool = True) -> str | None:
    with open(path, "rb") as f:
        data = f.read()
    if data[:8] != b"\x89PNG\r\n\x1a\n":
        return f"image {path} is not a PNG file (no PNG signature)"
    at, size = 8, len(data)
    while at < size:
        if at + 8 > size:
            return f"image {path} is truncated: PNG chunk header at byte {at} is cut short"
        n, ctype = struct.unpack_from(">I4s", data, at)
        name = ctype.decode("latin-1", "replace")
        if at + 12 + n > size:
            return (f"image {path} is truncated: PNG chunk '{name}' at byte {at} declares "
                    f"{n} bytes of data, the file ends after {size} bytes")
        if crc:
            want = struct.unpack_from(">I", data, at + 8 + n)[0]
            if zlib.crc32(data[at + 4:at + 8 + n]) & 0xFFFFFFFF != want:
                return (f"image {path} is corrupt: PNG chunk '{name}' at byte {at} fails its "
                        "CRC check")
        if ctype == b"IEND":
            return None
        at += 12 + n
    return f"image {path} is truncated: its PNG data ends after {size} bytes without IEND"


def _tiff_ifd_chain(path: Path, size: int) -> str | None:
    """Walk the chain of image file directories (TIFF 6.0, section 2; BigTIFF): each must
    lie inside the file (a cut file loses the directories written after the pixels)."""
    with open(path, "rb") as f:
        head = f.read(16)
        if head[:2] not in (b"II", b"MM"):
            return f"image {path} is not a TIFF file (no byte-order mark)"
        e = "<" if head[:2] == b"II" else ">"
        magic = struct.unpack_from(e + "H", head, 2)[0]
        if magic == 42:
            off, cnt_fmt, ent, nxt = struct.unpack_from(e + "I", head, 4)[0], "H", 12, "I"
        elif magic == 43:
            off, cnt_fmt, ent, nxt = struct.unpack_from(e + "Q", head, 8)[0], "Q", 20, "Q"
        else:
            return f"image {path} is not a TIFF file (version {magic})"
        k, seen = 0, set()
        while off:
            if off in seen:
                return f"image {path} is corrupt: its TIFF directories form a loop"
            seen.add(off)
            cs = struct.calcsize(cnt_fmt)
            if off + cs > size:
                return (f"image {path} is truncated: TIFF page {k}'s directory at byte {off} "
                        f"lies past the end of the file ({size} bytes)")
            f.seek(off)
            n = struct.unpack(e + cnt_fmt, f.read(cs))[0]
            end = off + cs + n * ent + struct.calcsize(nxt)
            if end > size:
                return (f"image {path} is truncated: TIFF page {k}'s directory at byte {off} "
                        f"ends past the end of the file ({size} bytes)")
            f.seek(off + cs + n * ent)
            off = struct.unpack(e + nxt, f.read(struct.calcsize(nxt)))[0]
            k += 1
    return None


def check_tiff(path: Path) -> str | None:
    import tifffile
    size = path.stat().st_size
    msg = _tiff_ifd_chain(path, size)
    if msg:
        return msg
    try:
        with tifffile.TiffFile(path) as tf:
            pages = tf.pages
            for k in range(len(pages)):
                p = pages[k]
                for o, n in zip(p.dataoffsets, p.databytecounts):
                    if o + n > size:
                        return (f"image {path} is truncated: TIFF page {k} has image data "
                                f"at bytes {o}-{o + n}, the file ends after {size} bytes")
    except Exception as exc:      # noqa: BLE001  tifffile's errors for a broken header
        return f"image {path} is corrupt: not a readable TIFF file ({exc})"
    return None


def check_avi(path: Path) -> str | None:
    size = path.stat().st_size
    at = 0
    with open(path, "rb") as f:
        while at + 8 <= size:
            f.seek(at)
            tag, n = struct.unpack("<4sI", f.read(8))
            if tag != b"RIFF":
                if at == 0:
                    return None           # not RIFF: left to the decoder
                break                     # padding or junk after the last RIFF: harmless
            if at + 8 + n > size:
                return (f"video {path} is cut short: its RIFF chunk at byte {at} declares "
                        f"{n + 8} bytes, the file ends after {size} bytes")
            at += 8 + n + (n & 1)
    return None


def check_isobmff(path: Path) -> str | None:
    size = path.stat().st_size
    at, seen = 0, set()
    with open(path, "rb") as f:
        while at + 8 <= size:
            f.seek(at)
            n, btype = struct.unpack(">I4s", f.read(8))
            if n == 1:
                n = struct.unpack(">Q", f.read(8))[0]
            elif n == 0:                  # the last box runs to the end of the file
                n = size - at
            name = btype.decode("latin-1", "replace")
            if at == 0 and btype not in (b"ftyp", b"moov", b"mdat", b"wide", b"free",
                                          b"skip", b"pnot"):
                return None               # not an ISO media file: left to the decoder
            if n < 8 or at + n > size:
                return (f"video {path} is cut short: its '{name}' box at byte {at} declares "
                        f"{n} bytes, the file ends after {size} bytes")
            seen.add(btype)
            at += n
    if b"moov" not in seen:
        return f"video {path} is corrupt or unfinished: it has no 'moov' box (no frame index)"
    return None


_PASSED: dict[tuple, None] = {}     # files that passed, by (path, size, mtime): checked once


def check_file(path: Path) -> str | None:
    """The structure check for the file's type (by its extension); None if it passes or the
    type has no check here. A file that passed is not read again while its size and time
    stamp stay the same (a frame folder is opened several times per measurement)."""
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key in _PASSED:
        return None
    msg = _check_file(path)
    if msg is None:
        if len(_PASSED) > 100_000:
            _PASSED.clear()
        _PASSED[key] = None
    return msg


def _check_file(path: Path) -> str | None:
    ext = path.suffix.lower()
    if ext in (".jpg", ".jpeg"):
        return check_jpeg(path)
    if ext == ".png":
        return check_png(path)
    if ext in (".tif", ".tiff"):
        return check_tiff(path)
    if ext == ".avi":
        return check_avi(path)
    if ext in (".mp4", ".mov", ".m4v", ".3gp"):
        return check_isobmff(path)
    return None
