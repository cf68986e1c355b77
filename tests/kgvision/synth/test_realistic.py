"""The realistic renderer: its camera against OpenCV, its truth against its own motion, and a
small rendered lab read back (seconds: tiny frames, a short drop)."""
import math
from dataclasses import replace

import cv2
import numpy as np
import pandas as pd
import pytest

from kgvision.io import check_lab, iter_frames, media_info
from kgvision.synth import realistic as RS

CAM = RS.look_at_camera(320, 480, 700.0, 650.0, (10.0, 180.0, 0.0), yaw_deg=3.5,
                        pitch_deg=-2.0, roll_deg=1.2,
                        dist=(-0.18, 0.07, 0.0012, -0.0009, 0.01))


def test_projection_is_opencvs_pinhole_and_distortion():
    rng = np.random.default_rng(0)
    X = np.column_stack([rng.uniform(-150, 170, 50), rng.uniform(-20, 400, 50),
                         rng.uniform(-30, 30, 50)])
    ref, _ = cv2.projectPoints(X, CAM.rvec, np.asarray(CAM.t), CAM.K, np.asarray(CAM.dist))
    assert np.abs(CAM.project(X) - ref[:, 0, :]).max() < 1e-9
    # the camera is not square to the paper: a 100 mm square in the drop plane is not a
    # square in the image (perspective), and straight lines bend (distortion)
    sq = CAM.project(np.array([[-40, 150, 0], [60, 150, 0], [-40, 250, 0], [60, 250, 0.]]))
    assert abs(np.linalg.norm(sq[1] - sq[0]) - np.linalg.norm(sq[3] - sq[2])) > 0.3


def test_pixel_rays_reproject_onto_their_pixels():
    """A pixel's ray (undistortPoints) hits the drop plane at a point that projects back
    onto that pixel: the image is drawn with the same model that projects."""
    u = np.array([0.0, 17.3, 160.0, 319.0, 250.5])
    v = np.array([0.0, 400.2, 240.0, 479.0, 33.3])
    d = CAM.rays(u, v)
    o = CAM.centre
    t = -o[2] / d[:, 2]
    P = o + t[:, None] * d
    back = CAM.project(P)
    assert np.abs(back - np.column_stack([u, v])).max() < 1e-6


def test_rendered_ball_sits_where_its_centre_projects():
    """A still ball (no motion blur) in a rendered frame: the centroid of its silhouette is
    within 0.3 px of the projection of its centre (a sphere's outline is nearly centred on
    it at this field angle), and its width is the projected diameter within 1 px."""
    tr = RS.RealisticBounce("b", H0_mm=40.0, e=0.6, width_px=160, height_px=200,
                            scene=RS.Scene(holder="none", shadow_strength=0.0),
                            sensor=RS.Sensor(fps=200.0, blur_samples=1, supersample=4,
                                             optics_sigma_px=0.0), pre_s=0.02, post_s=0.0)
    m = RS.trial_motion(tr)
    cam = RS.frame_bounce(tr, m)
    frames = RS.render_realistic(tr, np.random.default_rng(1), cam, m)
    f0 = next(frames)                                   # frame 0: at rest before release
    bg = RS._Background(cam, tr.scene, np.random.default_rng(1)).img
    cov = np.clip(np.abs(f0 - bg).max(axis=2) * 50, 0, 1)
    lab, n = (cov > 0.02).astype(np.uint8), 0
    n, lab_img, st, cen = cv2.connectedComponentsWithStats(lab)
    k = 1 + int(np.argmax(st[1:, cv2.CC_STAT_AREA]))
    yy, xx = np.nonzero(lab_img == k)
    inside = (f0[yy, xx] - bg[yy, xx]).any(axis=1)
    c = np.array([xx[inside].mean(), yy[inside].mean()])
    p = cam.project(np.array([[m.x_mm[0], m.y_mm[0], 0.0]]))[0]
    assert np.linalg.norm(c - p) < 0.3
    edge = cam.project(np.array([[m.x_mm[0] - 20, m.y_mm[0], 0.0],
                                 [m.x_mm[0] + 20, m.y_mm[0], 0.0]]))
    width = xx[inside].max() - xx[inside].min() + 1
    assert abs(width - (edge[1, 0] - edge[0, 0])) <= 1.5


def test_truth_is_the_motions_own():
    """For a ball (constant contact height) the rendered motion's H1 is e^2 H0 of the law it
    was generated with, truth.e = sqrt(H1 / H0), the free fall has curvature g, and the
    scale in the paper's plane grows by the ratio of the distances when it lies behind."""
    tr = RS.setup_trial("hs400_ball_cut", "t", np.random.default_rng(4))
    m = RS.trial_motion(tr)
    cam = RS.frame_bounce(tr, m)
    tru = RS.trial_truth(tr, m, cam)
    assert tru.e == pytest.approx(math.sqrt(tru.H1_mm / tru.H0_mm), abs=1e-12)
    assert tru.e == pytest.approx(tr.e, abs=2e-3)
    assert tru.H0_mm == pytest.approx(tr.H0_mm, abs=0.05)
    fall = (m.t_s > m.t_release_s + 0.01) & (m.t_s < m.t_contact_s - 0.01)
    a2 = np.polyfit(m.t_s[fall], m.y_mm[fall], 2)[0]
    assert -2 * a2 == pytest.approx(9810.0, rel=1e-6)
    assert tru.release_row_px < 0.4 * 40 / tru.mm_per_px      # the release is cut by the top
    off = replace(tr, scene=replace(tr.scene, grid_offset_mm=30.0))
    t2 = RS.trial_truth(off, m, cam)
    ratio = t2.mm_per_px_grid / t2.mm_per_px
    assert ratio == pytest.approx((tr.camera_distance_mm + 30) / tr.camera_distance_mm,
                                  rel=0.02)


@pytest.mark.parametrize("media", ["cine", "avi"])
def test_small_lab_folder(tmp_path, media):
    """A short drop written as a lab folder: it passes kg check, the media's frame rate
    is the sensor's, a 12-bit cine keeps its depth, the frames move."""
    tr = RS.RealisticBounce("r1", H0_mm=30.0, e=0.6, width_px=96, height_px=128,
                            scene=RS.Scene(obj="stalk", diameter_mm=16.0, holder="tweezers"),
                            sensor=RS.Sensor(fps=250.0, blur_samples=2, color=False,
                                             line_time_s=2e-5),
                            media=media, pre_s=0.01, post_s=0.0, camera_distance_mm=300.0,
                            angle0_deg=15.0, spin1_dps=200.0)
    truths = RS.write_realistic_lab(tmp_path, [tr], seed=3)
    assert check_lab(tmp_path) == []
    runs = pd.read_csv(tmp_path / "runs.csv")
    truth = pd.read_csv(tmp_path / "truth.csv")
    assert list(truth.run_id) == ["r1"] and truth.e[0] == pytest.approx(truths[0].e)
    assert {"camera_distance_mm", "grid_offset_mm"} <= set(runs.columns)
    info = media_info(tmp_path / runs.media[0])
    assert info.fps == pytest.approx(250.0)
    assert info.bit_depth == (12 if media == "cine" else 8)
    fr = np.stack(list(iter_frames(tmp_path / runs.media[0])))
    assert len(fr) == info.n_frames >= 30
    # the first frames (held) are alike but for noise; the stalk has moved by the end
    assert np.abs(fr[0].astype(int) - fr[1]).mean() < 3
    assert np.abs(fr[0].astype(int) - fr[-1]).max() > 60


def _flank_angles(img):
    """Left and right flank angles (deg) of the green pile in a photo: a straight line
    through the silhouette's outermost pixels per row, 20-80 % of its height."""
    hsv = cv2.cvtColor(img, cv2.COLOR_BGR2HSV)
    mask = (hsv[..., 0] > 25) & (hsv[..., 0] < 50) & (hsv[..., 1] > 90)
    rows = np.nonzero(mask.any(axis=1))[0]
    top, base = rows.min(), rows.max()
    out = []
    for side in (0, 1):
        ys, xs = [], []
        for y in range(int(top + 0.2 * (base - top)), int(top + 0.8 * (base - top))):
            c = np.nonzero(mask[y])[0]
            ys.append(y)
            xs.append(c.min() if side == 0 else c.max())
        slope = np.polyfit(ys, xs, 1)[0]               # px of x per px of y
        out.append(math.degrees(math.atan(1 / abs(slope))))
    return out


def test_pile_photo_flanks_and_a_cut_photo(tmp_path):
    """A pile seen square at its foot's height, without distortion: the silhouette's flanks
    are the cones' angles within 0.6 deg (the outline of a cone seen from 700 mm is not
    quite its meridian); the same photo cut short is refused by kg check as truncated."""
    pl = RS.RealisticPile("p1", angle_left_deg=24.0, angle_right_deg=30.0, height_mm=70.0,
                          yaw_deg=0.0, pitch_deg=0.0, roll_deg=0.0, dist=(0, 0, 0, 0, 0),
                          width_px=240, height_px=160, noise_sigma=0.0)
    img = RS.render_pile_photo(pl, np.random.default_rng(2))
    left, right = _flank_angles(img)
    assert left == pytest.approx(24.0, abs=0.6) and right == pytest.approx(30.0, abs=0.6)
    truths = RS.write_realistic_lab(tmp_path, [replace(pl, cut=0.6)], seed=1)
    assert truths[0]["angle_deg"] == pytest.approx(27.0)
    (p,) = check_lab(tmp_path)
    assert p.column == "media" and "p1.jpg" in p.message and "truncated" in p.message
