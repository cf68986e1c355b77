"""The files real cameras write, and what a truncated or corrupt one says.

Every file is written here (OpenCV, tifffile, ``write_cine``) except the two H.264 clips in
``data/`` (OpenCV's wheel cannot encode H.264; data/README.md says how they were made).
"""
import shutil
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile

from kgvision.errors import UserError
from kgvision.io import (MediaError, check_lab, iter_frames, iter_frames_native, media_info,
                         read_cine_header, read_image, sample_frames, write_cine)

DATA = Path(__file__).parent / "data"


def _ramp16(n=4, h=24, w=32, vmax=4095):
    """n frames of a 12-bit ramp (0 .. vmax along x) plus a bright spot moving along x."""
    x = np.linspace(0, vmax, w)
    out = []
    for i in range(n):
        f = np.tile(x, (h, 1)).round().astype(np.uint16)
        f[5:9, 2 + 3 * i:6 + 3 * i] = vmax
        f[-1, :] = np.arange(w)                # the bottom row: its order tells a flip
        out.append(f)
    return out


# ----------------------------------------------------------------------------- Phantom cine

@pytest.mark.parametrize("packed,dtype,bpp", [(None, np.uint16, 12), (None, np.uint8, 8),
                                              (10, np.uint16, 10), (12, np.uint16, 12)])
def test_cine_roundtrip_depths_and_frame_rate(tmp_path, packed, dtype, bpp):
    frames = _ramp16(vmax=(1 << bpp) - 1)
    frames = [f.astype(dtype) for f in frames]
    p = write_cine(tmp_path / "c.cine", frames, fps=10000, real_bpp=bpp, packed=packed)
    info = media_info(p)
    assert (info.kind, info.n_frames, info.width, info.height) == ("video", 4, 32, 24)
    assert info.fps == 10000.0 and info.bit_depth == bpp and info.container == "cine"
    native = list(iter_frames_native(p))
    assert all(np.array_equal(a, b) for a, b in zip(native, frames))   # bit-exact, unflipped
    f8 = list(iter_frames(p))
    assert f8[0].dtype == np.uint8 and f8[0].shape == (24, 32)
    # the full range is kept: the sensor's white maps to 255, not clipped and not dimmed
    assert f8[0][0, -1] == 255 and f8[0][0, 0] == 0
    mid = frames[0][0, 16] / ((1 << bpp) - 1) * 255
    assert abs(int(f8[0][0, 16]) - mid) <= 0.5 + 1e-9
    # the moving spot is where it was written, in every frame
    for i, f in enumerate(f8):
        assert f[6, 3 + 3 * i] == 255


def test_cine_colour_and_sampling(tmp_path):
    rng = np.random.default_rng(3)
    frames = [rng.integers(0, 256, (16, 20, 3), dtype=np.uint8) for _ in range(7)]
    p = write_cine(tmp_path / "col.cine", frames, fps=2000)
    info = media_info(p)
    assert info.color and info.fps == 2000.0 and info.bit_depth == 8
    bgr = list(iter_frames(p, gray=False))
    assert np.array_equal(bgr[5], frames[5])
    s, idx = sample_frames(p, n=3, return_index=True)
    assert list(idx) == [0, 3, 6]
    assert np.array_equal(s[1], cv2.cvtColor(frames[3], cv2.COLOR_BGR2GRAY))


def test_cine_header_fields_at_the_published_offsets(tmp_path):
    """FrameRate at SETUP+768 and RealBPP at SETUP+896, image offsets as int64 (the format)."""
    p = write_cine(tmp_path / "c.cine", _ramp16(n=2), fps=7500, real_bpp=12)
    raw = p.read_bytes()
    assert raw[:2] == b"CI" and struct.unpack_from("<H", raw, 2)[0] == 44
    off_setup, off_offsets = struct.unpack_from("<II", raw, 28)
    assert struct.unpack_from("<I", raw, off_setup + 768)[0] == 7500
    assert struct.unpack_from("<I", raw, off_setup + 896)[0] == 12
    assert raw[off_setup + 140:off_setup + 142] == b"ST"
    o0, o1 = struct.unpack_from("<2q", raw, off_offsets)
    assert o1 - o0 == 8 + 32 * 24 * 2
    h = read_cine_header(p)
    assert h.offsets == (o0, o1) and h.bottom_up


def test_cine_cut_short_names_the_frame(tmp_path):
    p = write_cine(tmp_path / "c.cine", _ramp16(n=5), fps=1000, real_bpp=12)
    cut = tmp_path / "cut.cine"
    cut.write_bytes(p.read_bytes()[:-700])        # part of the last frame's pixels is gone
    with pytest.raises(MediaError) as ei:
        media_info(cut)
    msg = str(ei.value)
    assert "cut.cine" in msg and "cut short" in msg and "frame 4 of 5" in msg
    assert isinstance(ei.value, UserError)


def test_cine_not_a_cine_and_compressed(tmp_path):
    bad = tmp_path / "x.cine"
    bad.write_bytes(b"RIFF" + bytes(100))
    with pytest.raises(MediaError, match=r"x\.cine is not a cine file"):
        media_info(bad)
    p = write_cine(tmp_path / "j.cine", _ramp16(n=2), fps=1000)
    raw = bytearray(p.read_bytes())
    struct.pack_into("<H", raw, 4, 1)             # Compression = JPEG
    p.write_bytes(bytes(raw))
    with pytest.raises(MediaError, match="JPEG-compressed"):
        media_info(p)


# ----------------------------------------------------------------------------- H.264, MJPG

@pytest.mark.parametrize("name,fps", [("h264_12f_30fps.mp4", 30.0), ("h264_12f_60fps.mov", 60.0)])
def test_h264_mp4_and_mov(name, fps):
    p = DATA / name
    info = media_info(p)
    assert info.kind == "video" and info.n_frames == 12 and info.fps == pytest.approx(fps)
    assert info.color
    grey = [f for f in iter_frames(p)]
    assert len(grey) == 12 and grey[0].shape == (48, 64) and grey[0].dtype == np.uint8
    for i, g in enumerate(grey):                  # the grey background, frame by frame:
        # grey frames are the decoder's luma plane, in video range (ITU-R BT.601: 16-235)
        assert abs(float(np.median(g[30:, :])) - (16 + 219 / 255 * (40 + 15 * i))) <= 2
    bgr = list(iter_frames(p, gray=False))
    for i in (0, 6, 11):                          # the red square, in colour
        b, g, r = bgr[i][15, 10 + 4 * i].astype(int)
        assert r > 180 and b < 80 and g < 80


def test_h264_cut_short(tmp_path):
    """An MP4 whose 'mdat' was cut: named as cut short before any frame is trusted."""
    raw = (DATA / "h264_12f_30fps.mp4").read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(raw[:len(raw) * 2 // 3])
    with pytest.raises(MediaError) as ei:
        media_info(cut)
    assert "cut.mp4" in str(ei.value) and "cut short" in str(ei.value)


def _mjpg(path, n=10, size=(64, 48), fps=120.0):
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for i in range(n):
        wr.write(np.full((size[1], size[0], 3), 20 * i, np.uint8))
    wr.release()
    return path


def test_avi_mjpg_cut_short(tmp_path):
    p = _mjpg(tmp_path / "v.avi")
    assert media_info(p).n_frames == 10
    raw = p.read_bytes()
    cut = tmp_path / "cut.avi"
    cut.write_bytes(raw[:len(raw) // 2])
    with pytest.raises(MediaError) as ei:
        media_info(cut)
    assert "cut.avi" in str(ei.value) and "cut short" in str(ei.value)
    assert "RIFF" in str(ei.value)


def test_video_with_fewer_frames_than_its_index_names_the_frame(tmp_path):
    """A container that lists 10 frames of which the last ones do not decode (the RIFF sizes
    patched to fit, as a recorder that crashed may leave it): the first missing frame."""
    p = _mjpg(tmp_path / "v.avi")
    raw = bytearray(p.read_bytes())
    idx = raw.rfind(b"00dc", 0, raw.find(b"idx1"))      # the last frame's chunk
    n = struct.unpack_from("<I", raw, idx + 4)[0]
    raw[idx + 8:idx + 8 + n] = bytes(n)                 # its JPEG data zeroed: undecodable
    # the seventh and later frames also lose their data
    for _ in range(3):
        idx = raw.rfind(b"00dc", 0, idx)
        n = struct.unpack_from("<I", raw, idx + 4)[0]
        raw[idx + 8:idx + 8 + n] = bytes(n)
    bad = tmp_path / "bad.avi"
    bad.write_bytes(bytes(raw))
    with pytest.raises(MediaError) as ei:
        list(iter_frames(bad))
    msg = str(ei.value)
    assert "bad.avi" in msg and "of 10 cannot be decoded" in msg and "frame 6 of 10" in msg


# ----------------------------------------------------------------------------- TIFF stacks

@pytest.mark.parametrize("imagej", [False, True])
def test_tiff_stack_12_bit(tmp_path, imagej):
    frames = np.stack(_ramp16(n=6))
    p = tmp_path / "s.tif"
    tifffile.imwrite(p, frames, imagej=imagej, photometric="minisblack")
    info = media_info(p)
    assert (info.kind, info.n_frames, info.bit_depth) == ("stack", 6, 12)
    assert np.isnan(info.fps)
    f8 = list(iter_frames(p))
    assert len(f8) == 6 and f8[2][0, -1] == 255 and f8[2][6, 3 + 6] == 255
    assert np.array_equal(list(iter_frames_native(p))[4], frames[4])


def test_tiff_stack_needs_fps_in_runs(tmp_path):
    tifffile.imwrite(tmp_path / "s.tif", np.stack(_ramp16(n=3)), photometric="minisblack")
    (tmp_path / "runs.csv").write_text("run_id,test,media,surface,fps,grid_mm\n"
                                       "b1,bounce,s.tif,steel,,10\n")
    assert check_lab(tmp_path) == []          # a stack is media; its fps comes from runs.csv


def test_tiff_truncated(tmp_path):
    p = tmp_path / "s.tif"
    tifffile.imwrite(p, np.stack(_ramp16(n=4)), photometric="minisblack")
    cut = tmp_path / "cut.tif"
    cut.write_bytes(p.read_bytes()[:-500])
    msg, _ = __import__("kgvision.io", fromlist=["probe_media"]).probe_media(cut)
    assert msg is not None and "cut.tif" in msg and "truncated" in msg


# ----------------------------------------------------------------------------- stills, depth

def test_16_bit_png_holding_12_bit_data_keeps_its_range(tmp_path):
    f = _ramp16(n=1)[0]
    cv2.imwrite(str(tmp_path / "a.png"), f)
    info = media_info(tmp_path / "a.png")
    assert info.bit_depth == 12 and info.kind == "image"
    img = read_image(tmp_path / "a.png")
    assert img[0, -1] == 255 and abs(int(img[0, 16]) - f[0, 16] / 4095 * 255) <= 0.5


def test_frame_folder_one_map_for_all_frames(tmp_path):
    """16-bit frames of a folder: one map for the whole folder, not a stretch per frame (a
    dark frame stays dark)."""
    d = tmp_path / "fr"
    d.mkdir()
    for i, scale in enumerate((1.0, 0.5, 1.0)):
        cv2.imwrite(str(d / f"f{i}.png"), (np.full((10, 12), 4000) * scale).astype(np.uint16))
    fr = list(iter_frames(d))
    assert media_info(d).bit_depth == 12
    assert fr[0][0, 0] == round(4000 / 4095 * 255) and fr[1][0, 0] == round(2000 / 4095 * 255)


def test_colour_jpeg_and_16_bit_colour_tiff(tmp_path):
    img = np.zeros((20, 30, 3), np.uint8)
    img[:, :, 2] = 200                                  # red in BGR
    cv2.imwrite(str(tmp_path / "c.jpg"), img, [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert media_info(tmp_path / "c.jpg").color
    c = read_image(tmp_path / "c.jpg", gray=False)
    assert c.shape == (20, 30, 3) and c[10, 15, 2] > 190 and c[10, 15, 0] < 15
    rgb16 = np.zeros((20, 30, 3), np.uint16)
    rgb16[..., 0] = 65535                               # red in RGB (TIFF's order)
    tifffile.imwrite(tmp_path / "c.tif", rgb16)
    planar = np.ascontiguousarray(np.moveaxis(rgb16, -1, 0))       # RGB in separate planes
    tifffile.imwrite(tmp_path / "p.tif", planar, photometric="rgb", planarconfig="separate")
    assert read_image(tmp_path / "p.tif", gray=False)[5, 5].tolist() == [0, 0, 255]
    t = read_image(tmp_path / "c.tif", gray=False)
    assert t.dtype == np.uint8 and t[5, 5].tolist() == [0, 0, 255]


# ----------------------------------------------------------------------------- bad stills

def test_truncated_jpeg_is_named(tmp_path):
    """The issue's pile photo: a JPEG cut short decodes with a grey lower part; refused."""
    rng = np.random.default_rng(1)
    cv2.imwrite(str(tmp_path / "pile.jpg"), rng.integers(0, 255, (120, 160), dtype=np.uint8))
    raw = (tmp_path / "pile.jpg").read_bytes()
    (tmp_path / "cut.jpg").write_bytes(raw[:len(raw) // 2])
    with pytest.raises(MediaError) as ei:
        read_image(tmp_path / "cut.jpg")
    msg = str(ei.value)
    assert "cut.jpg" in msg and "truncated" in msg and "end-of-image marker" in msg
    (tmp_path / "runs.csv").write_text("run_id,test,media\np1,pile,cut.jpg\n")
    (p,) = check_lab(tmp_path)
    assert (p.row, p.column) == (1, "media") and "truncated" in p.message


def test_png_broken_chunk_and_cut_png(tmp_path):
    img = np.arange(40 * 50, dtype=np.uint16).reshape(40, 50).astype(np.uint8)
    cv2.imwrite(str(tmp_path / "a.png"), img)
    raw = bytearray((tmp_path / "a.png").read_bytes())
    at = raw.find(b"IDAT")
    raw[at + 10] ^= 0xFF                                # one byte of the image data flipped
    (tmp_path / "crc.png").write_bytes(bytes(raw))
    with pytest.raises(MediaError) as ei:
        read_image(tmp_path / "crc.png")
    assert "crc.png" in str(ei.value) and "chunk 'IDAT'" in str(ei.value) and \
        "CRC" in str(ei.value)
    ok = (tmp_path / "a.png").read_bytes()
    (tmp_path / "cut.png").write_bytes(ok[:at + 20])
    with pytest.raises(MediaError) as ei:
        read_image(tmp_path / "cut.png")
    assert "cut.png" in str(ei.value) and "truncated" in str(ei.value) and "'IDAT'" in str(ei.value)


def test_corrupt_frame_in_folder_names_the_frame(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(6):
        cv2.imwrite(str(d / f"img_{i}.jpg"), np.full((16, 16), 10 * i, np.uint8))
    raw = (d / "img_4.jpg").read_bytes()
    (d / "img_4.jpg").write_bytes(raw[:len(raw) - 40])
    with pytest.raises(MediaError) as ei:
        media_info(d)
    msg = str(ei.value)
    assert "frame 4" in msg and "img_4.jpg" in msg and "truncated" in msg


def test_folder_frame_of_another_size(tmp_path):
    d = tmp_path / "frames"
    d.mkdir()
    for i in range(4):
        cv2.imwrite(str(d / f"f{i}.png"), np.zeros((16, 16 if i != 2 else 20), np.uint8))
    with pytest.raises(MediaError, match=r"frame 2 \(f2\.png\): 20 x 16 px, the first frame is "
                                         r"16 x 16 px"):
        list(iter_frames(d))


def test_mp4_without_index(tmp_path):
    """An MP4 whose recorder stopped before writing its 'moov' (the frame index)."""
    raw = (DATA / "h264_12f_30fps.mp4").read_bytes()
    at = raw.find(b"moov") - 4
    n = struct.unpack_from(">I", raw, at)[0]
    p = tmp_path / "nomoov.mp4"
    p.write_bytes(raw[:at] + raw[at + n:])
    with pytest.raises(MediaError, match=r"nomoov\.mp4 is corrupt or unfinished: it has no "
                                         "'moov' box"):
        media_info(p)


def test_copy_of_good_files_still_reads(tmp_path):
    """The structure checks pass good files (the fixtures copied elsewhere)."""
    for f in (DATA / "h264_12f_30fps.mp4", DATA / "h264_12f_60fps.mov"):
        shutil.copy(f, tmp_path / f.name)
        assert media_info(tmp_path / f.name).n_frames == 12


def test_a_cut_video_fails_its_run_only(tmp_path):
    """A video that cannot be decoded fails that run with the file's name; measuring goes on."""
    from kgvision.errors import MeasurementFailure
    from kgvision.io import Run
    from kgvision.lab import measure_run
    raw = (DATA / "h264_12f_30fps.mp4").read_bytes()
    cut = tmp_path / "cut.mp4"
    cut.write_bytes(raw[:len(raw) * 2 // 3])
    run = Run("b1", "bounce", cut, 1, {"surface": "steel", "release_height_mm": 350.0})
    rec, _ = measure_run(run)
    assert isinstance(rec, MeasurementFailure) and rec.run_id == "b1"
    assert "media cannot be read" in rec.message and "cut.mp4" in rec.message
    assert "cut short" in rec.message
