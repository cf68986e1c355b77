import numpy as np
import pytest

from kgvision.measure import detect_in_frames, detect_in_photo, link, measure_throw

OUT, FLOOR, S, FPS = (40.0, 100.0), 280.0, 2.0, 100.0


@pytest.mark.parametrize("v,ang,seed", [(3.0, 15.0, 0), (2.4, 5.0, 1)])
def test_frames_distance_and_launch(draw, v, ang, seed):
    frames, truth = draw.throw_scene(v=v, ang=ang, seed=seed)
    bg = np.median(np.stack(frames), axis=0).astype(np.uint8)
    tr = link(detect_in_frames(frames, bg, 15.0))
    assert len(tr) >= 20
    rec = measure_throw(tr[:, 1:], S, OUT, FLOOR, tr[:, 0] / FPS)
    assert abs(rec.distance_mm / truth["distance_mm"] - 1) < 0.005
    assert abs(rec.launch_speed_mps / v - 1) < 0.01
    assert abs(rec.launch_angle_deg - ang) < 0.5
    assert rec.poly_coef[0] < 0 and len(rec.x_mm) == len(rec.t_s)
    # lab coordinates: origin at the outlet, y up
    assert abs(rec.x_mm[0]) < 40 and abs(rec.y_mm[0]) < 20
    assert rec.distance_mm_u > 0


def test_multi_exposure_photo(draw):
    img, truth = draw.throw_scene(v=3.2, ang=12.0, photo=True, seed=3)
    pts = detect_in_photo(img)
    assert len(pts) >= 8 and np.all(np.diff(pts[:, 0]) > 0)   # ordered along the path
    rec = measure_throw(pts, S, OUT, FLOOR)
    assert abs(rec.distance_mm / truth["distance_mm"] - 1) < 0.005
    assert np.isnan(rec.launch_speed_mps)     # no frame times, no speed


def test_too_few_points_is_a_failure():
    rec = measure_throw(np.array([[50.0, 100.0], [60.0, 101.0]]), S, OUT, FLOOR)
    assert not rec and "only 2 stalk positions" in rec.message
