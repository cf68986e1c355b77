import tracemalloc
import types

import cv2
import numpy as np
import pytest

from kgvision.errors import UserError
from kgvision.io import (check_lab, frame_files, iter_frames, media_info, read_manifest,
                         sample_frames)

HEADER = "run_id,test,media,surface,fps,grid_mm,release_height_mm,angle_deg,orientation," \
         "rpm,mm_per_px,outlet_x_px,outlet_y_px,floor_y_px"


def _video(path, n=20, fps=250.0, size=(64, 48)):
    wr = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), fps, size)
    for i in range(n):
        f = np.full((size[1], size[0], 3), (i * 10) % 255, np.uint8)
        wr.write(f)
    wr.release()
    return path


def _folder(path, n=12):
    path.mkdir()
    for i in range(n):      # no zero padding: frame_2 must come before frame_10
        cv2.imwrite(str(path / f"frame_{i}.png"), np.full((24, 32), i * 20, np.uint8))
    return path


@pytest.fixture
def lab(tmp_path):
    _video(tmp_path / "b1.avi")
    _folder(tmp_path / "b2")
    cv2.imwrite(str(tmp_path / "pile.png"), np.full((40, 60), 200, np.uint8))
    cv2.imwrite(str(tmp_path / "throw.jpg"), np.full((40, 60, 3), 30, np.uint8))
    rows = [HEADER,
            "b1,bounce,b1.avi,steel,,10,300,,,,,,,",
            "b2,bounce,b2,stalk,500,10,350,,,,,,,",
            "p1,pile,pile.png,,,,,,,,,,,",
            "s1,slope,pile.png,,,,,22.4,transverse,,,,,",
            "t1,throw,throw.jpg,,,,,,,400,1.6,60,170,390",
            ]
    (tmp_path / "runs.csv").write_text("\n".join(rows) + "\n")
    return tmp_path


def _write(lab, rows, header=HEADER):
    (lab / "runs.csv").write_text("\n".join([header] + rows) + "\n")


def test_clean_folder(lab):
    assert check_lab(lab) == []
    runs = read_manifest(lab)
    assert [r.run_id for r in runs] == ["b1", "b2", "p1", "s1", "t1"]
    assert runs[1].num("fps") == 500 and np.isnan(runs[0].num("fps"))
    assert runs[4].conditions()["rpm"] == 400.0 and runs[3].conditions()["orientation"] == \
        "transverse"


def test_extra_columns_pass_through(lab):
    _write(lab, ["p1,pile,pile.png,,,,,,,,,,,,Alice"], HEADER + ",operator")
    assert check_lab(lab) == []
    assert read_manifest(lab)[0].conditions()["operator"] == "Alice"


def test_missing_required_column(lab):
    (lab / "runs.csv").write_text("run_id,test\nb1,bounce\n")
    probs = check_lab(lab)
    assert len(probs) == 1
    msg = str(probs[0])
    assert "runs.csv" in msg and "column 'media'" in msg and "missing" in msg


def test_misspelt_column(lab):
    _write(lab, ["b1,bounce,b1.avi,steel,,10,300"],
           "run_id,test,media,surface,fps,grid_mn,release_height_mm")
    msgs = [str(p) for p in check_lab(lab)]
    assert any("unknown column 'grid_mn'" in m and "did you mean 'grid_mm'" in m for m in msgs)
    # grid_mm is optional (the scale may come from mm_per_px, a scale bar or gravity):
    # the misspelling is the only problem
    assert len(msgs) == 1


def test_unknown_test(lab):
    _write(lab, ["x1,bounse,b1.avi,steel,,10,300,,,,,,,"])
    (p,) = check_lab(lab)
    assert (p.row, p.column) == (1, "test")
    assert "runs.csv, row 1, column 'test'" in str(p) and "unknown test 'bounse'" in str(p)


def test_duplicate_run_id(lab):
    _write(lab, ["p1,pile,pile.png,,,,,,,,,,,", "p1,pile,pile.png,,,,,,,,,,,"])
    (p,) = check_lab(lab)
    assert (p.row, p.column) == (2, "run_id") and "duplicate run_id 'p1'" in p.message
    assert "first on row 1" in p.message


def test_media_not_found(lab):
    _write(lab, ["p1,pile,nothere.png,,,,,,,,,,,"])
    (p,) = check_lab(lab)
    assert (p.row, p.column) == (1, "media") and "not found" in p.message
    assert "nothere.png" in p.message


def test_media_unreadable(lab):
    (lab / "bad.avi").write_text("not a video")
    (lab / "bad.png").write_text("not an image")
    _write(lab, ["b1,bounce,bad.avi,steel,250,10,300,,,,,,,", "p1,pile,bad.png,,,,,,,,,,,"])
    probs = check_lab(lab)
    assert [(p.row, p.column) for p in probs] == [(1, "media"), (2, "media")]
    assert all("unreadable" in p.message for p in probs)
    assert "bad.avi" in probs[0].message and "bad.png" in probs[1].message


def test_fps_missing_for_frame_folder(lab):
    _write(lab, ["b2,bounce,b2,stalk,,10,350,,,,,,,"])
    (p,) = check_lab(lab)
    assert (p.row, p.column) == (1, "fps") and "frame folder" in p.message


def test_non_numeric_cell(lab):
    _write(lab, ["t1,throw,throw.jpg,,,,,,,400,1.6mm,60,170,390"])
    (p,) = check_lab(lab)
    assert (p.row, p.column) == (1, "mm_per_px") and "'1.6mm' is not a number" in p.message
    assert str(p).startswith(str(lab / "runs.csv"))


def test_every_problem_at_once(lab):
    _write(lab, ["b1,bounce,b1.avi,steel,,ten,300,,,,,,,",       # non-numeric grid_mm
                 "b1,pile,pile.png,,,,,,,,,,,",                   # duplicate run_id
                 "x,jump,pile.png,,,,,,,,,,,",                    # unknown test
                 "b2,bounce,b2,stalk,,10,350,,,,,,,",             # fps missing for folder
                 "t1,throw,gone.jpg,,,,,,,400,1.6,60,170,390"])   # media not found
    probs = check_lab(lab)
    where = sorted((p.row, p.column) for p in probs)
    assert where == [(1, "grid_mm"), (2, "run_id"), (3, "test"), (4, "fps"), (5, "media")]
    with pytest.raises(UserError) as ei:
        read_manifest(lab)
    assert "5 problem(s)" in str(ei.value) and "row 4, column 'fps'" in str(ei.value)


def test_no_manifest(tmp_path):
    (p,) = check_lab(tmp_path)
    assert "runs.csv" in p.file and "not found" in p.message


def test_frame_folder_natural_sort_and_streaming(lab):
    names = [f.name for f in frame_files(lab / "b2")]
    assert names[:4] == ["frame_0.png", "frame_1.png", "frame_2.png", "frame_3.png"]
    assert names[-2:] == ["frame_10.png", "frame_11.png"]
    it = iter_frames(lab / "b2")
    assert isinstance(it, types.GeneratorType)
    vals = [int(f[0, 0]) for f in it]
    assert vals == [i * 20 for i in range(12)]


def test_video_fps_from_container_and_sampling(lab):
    info = media_info(lab / "b1.avi")
    assert info.kind == "video" and info.fps == pytest.approx(250.0) and info.n_frames == 20
    s = sample_frames(lab / "b1.avi", n=5)
    assert s.shape == (5, 48, 64)
    assert abs(int(s[-1].mean()) - 190) <= 3   # the last frame (i = 19) is in the sample


def test_streaming_memory_does_not_grow(tmp_path):
    """Peak traced memory while reading 40 vs 400 frames: frames are not accumulated."""
    peaks = []
    for n in (40, 400):
        path = _video(tmp_path / f"v{n}.avi", n=n, size=(160, 120))
        tracemalloc.start()
        total = 0
        for f in iter_frames(path):
            total += int(f[0, 0])
        peaks.append(tracemalloc.get_traced_memory()[1])
        tracemalloc.stop()
    assert peaks[1] < 1.5 * peaks[0] + 50_000


def test_fps_missing_for_slope_video_frame_folder(lab):
    _write(lab, ["s2,slope,b2,,,,,,transverse,,,,,"])
    (p,) = check_lab(lab)
    assert (p.row, p.column) == (1, "fps") and "frame folder" in p.message
    _write(lab, ["s2,slope,b2,,,,,21.5,transverse,,,,,"])      # instrument angle: no fps needed
    assert check_lab(lab) == []


def test_scale_columns_optional_and_checked(lab):
    # grid_mm blank: the scale comes from mm_per_px, a scale bar or gravity (e needs none)
    h = "run_id,test,media,surface,fps,grid_mm,mm_per_px,scale_x1_px,scale_y1_px," \
        "scale_x2_px,scale_y2_px,scale_mm,camera_distance_mm,grid_offset_mm"
    _write(lab, ["b1,bounce,b1.avi,steel,,,,,,,,,,",
                 "b2,bounce,b2,steel,500,,0.5,,,,,,,",
                 "b3,bounce,b1.avi,steel,,,,10,20,10,620,300,1000,40"], h)
    assert check_lab(lab) == []
    runs = read_manifest(lab)
    assert runs[2].num("scale_mm") == 300 and runs[2].num("grid_offset_mm") == 40
    _write(lab, ["b1,bounce,b1.avi,steel,,,,10,20,,620,300,,",
                 "b2,bounce,b1.avi,steel,,,,,,,,,1000,",
                 "b3,bounce,b1.avi,steel,,,,10,20,10,620,-3,,"], h)
    msgs = [str(p) for p in check_lab(lab)]
    assert any("row 1" in m and "a scale bar needs all of" in m and
               "column 'scale_x2_px'" in m for m in msgs), msgs
    assert any("row 2" in m and "camera_distance_mm given without grid_offset_mm" in m
               for m in msgs), msgs
    assert any("row 3" in m and "column 'scale_mm'" in m and "must be positive" in m
               for m in msgs), msgs
