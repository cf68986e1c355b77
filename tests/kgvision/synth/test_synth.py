"""kgvision.synth: the truth written with the media is the truth drawn in the media."""
from __future__ import annotations

import math

import cv2
import numpy as np
import pandas as pd
import pytest

from kgvision import synth


# ----------------------------------------------------------------------------- motions

@pytest.mark.parametrize("H0,e", [(300.0, 0.529), (400.0, 0.462)])
def test_default_bounce_motion_truth(H0, e):
    shape = synth.StalkShape(24, 18.3)
    m = synth.bounce_motion(H0, e, shape, angle0_deg=20, spin0_dps=50, spin1_dps=-300)
    t = synth.bounce_truth(m)
    assert t["H0_mm"] == pytest.approx(H0, abs=1e-9)
    assert t["H1_mm"] == pytest.approx(e * e * H0, abs=1e-9)     # paper Eq. 3
    assert t["e"] == pytest.approx(e, abs=1e-12)
    # at first contact the stalk's lowest point is on the plate (y = 0)
    i = int(np.argmin(np.abs(m.t_s - m.t_contact_s)))
    low = m.y_mm[i] - shape.half_height_mm(m.angle_deg[i])
    assert low == pytest.approx(0.0, abs=1e-9)
    # and it never goes through the plate
    assert np.all(m.y_mm - shape.half_height_mm(m.angle_deg) > -0.05)
    # free fall: the centroid's height follows y0 - g t^2 / 2 (g = 9.81 m/s^2)
    k = np.nonzero((m.t_s > m.t_release_s) & (m.t_s < m.t_contact_s))[0][::500]
    tf = m.t_s[k] - m.t_release_s
    np.testing.assert_allclose(m.y_mm[0] - m.y_mm[k], 0.5 * 9810 * tf ** 2, atol=1e-6)


def test_throw_truth_is_analytic_range_without_drag():
    drop = 350.0
    for v, a in [(2.0, 15.0), (4.2, 8.0)]:
        m = synth.throw_motion(v, a, floor_mm=-drop, spin_dps=0)
        t = synth.throw_truth(m, -drop)
        # range to a level h below launch: x = vx (vy + sqrt(vy^2 + 2 g h)) / g
        vx, vy = v * math.cos(math.radians(a)), v * math.sin(math.radians(a))
        x = vx * (vy + math.sqrt(vy * vy + 2 * 9.81 * drop / 1000)) / 9.81 * 1000
        assert t["distance_mm"] == pytest.approx(x, abs=0.01)
        assert t["launch_speed_mps"] == pytest.approx(v, rel=1e-6)
        assert t["launch_angle_deg"] == pytest.approx(a, abs=1e-4)
    # air drag shortens the throw; speed_for_range inverts the range with drag too
    v = synth.speed_for_range(1324.2, 12.0, drop, drag_per_m=0.04)
    m = synth.throw_motion(v, 12.0, drag_per_m=0.04, floor_mm=-drop)
    assert synth.throw_truth(m, -drop)["distance_mm"] == pytest.approx(1324.2, abs=0.05)
    assert synth.ballistic_range_mm(v, 12.0, drop) > 1324.2 + 20


def test_slope_motion_sticks_until_atan_mu():
    mu = 0.41
    m = synth.slope_motion(mu, rate_dps=2.0, pre_s=0.5)
    onset = math.degrees(math.atan(mu))
    assert np.interp(m.t_onset_s, m.t_s, m.plate_angle_deg) == pytest.approx(onset, abs=1e-9)
    assert np.all(m.slide_mm[m.t_s <= m.t_onset_s] == 0)
    assert np.all(np.diff(m.slide_mm[m.t_s > m.t_onset_s]) > 0)
    assert m.plate_angle_deg[0] == 0.0


# ----------------------------------------------------------------------------- rendering

def _quiet_bounce_camera(**kw):
    base = dict(noise_sigma=0.0, light_strength=0.0, grid_rotation_deg=2.3, mm_per_px=0.8,
                fps=100.0, plate_row_px=545.3, x_center_px=203.7)
    base.update(kw)
    return synth.BounceCamera(**base)


def test_first_frame_centroid_is_the_motion_projected():
    shape = synth.StalkShape(24, 17.1)
    cam = _quiet_bounce_camera()
    m = synth.bounce_motion(350.0, 0.53, shape, angle0_deg=23.0, x0_mm=-12.3)
    bg = synth.bounce_background(cam, "steel", np.random.default_rng(5), shape)
    first = next(synth.render_bounce(m, shape, cam, "steel", np.random.default_rng(5)))
    bg8 = np.clip(bg * 255 + 0.5, 0, 255).astype(np.int16)
    diff = np.abs(first.astype(np.int16) - bg8).sum(axis=2)
    rows, cols = np.nonzero(diff > 30)
    cx, cy = cam.to_px(m.x_mm[0], m.y_mm[0])
    assert abs(cols.mean() - cx) < 0.3 and abs(rows.mean() - cy) < 0.3
    # the silhouette's extent is the stalk's size in pixels (24 mm x 17.1 mm at 0.8 mm/px)
    assert len(rows) == pytest.approx(24 * 17.1 / 0.8 ** 2, rel=0.06)


def test_grid_pitch_and_rotation_in_the_image():
    cam = _quiet_bounce_camera(grid_mm=10.0, mm_per_px=0.8, grid_rotation_deg=2.3)
    img = synth.bounce_background(cam, "steel", np.random.default_rng(1),
                                  synth.StalkShape())[:500, :, 1]   # paper only
    g = (img - img.mean()) * np.outer(np.hanning(img.shape[0]), np.hanning(img.shape[1]))
    N = 4096
    F = np.abs(np.fft.fft2(g, (N, N)))
    F[0, 0] = 0
    fx = np.fft.fftfreq(N)
    # the fundamental: strongest peak with a period between 6 and 30 px
    fr = np.hypot(fx[:, None], fx[None, :])
    F[(fr < 1 / 30) | (fr > 1 / 6)] = 0
    i, j = np.unravel_index(np.argmax(F), F.shape)
    pitch = 1 / fr[i, j]
    assert pitch == pytest.approx(10.0 / 0.8, rel=0.004)
    ang = math.degrees(math.atan2(abs(fx[i]), abs(fx[j])))
    ang = min(ang, 90 - ang)
    assert ang == pytest.approx(2.3, abs=0.1)


def test_pile_flank_slope_equals_given_angle():
    prof = synth.PileProfile(angle_left_deg=24.5, angle_right_deg=28.0, height_mm=72,
                             top_radius_mm=30, toe_mm=12, x_apex_mm=6.0, seed=3)
    cam = synth.PileCamera()
    mask = synth.pile_mask(prof, cam)
    h_px = mask.sum(axis=0)                             # silhouette height per column
    x_mm = (np.arange(cam.width_px) - cam.x_center_px) * cam.mm_per_px
    for (lo, hi), truth, sign in zip(prof.straight_span_mm(), (24.5, 28.0), (1, -1)):
        sel = (x_mm > lo + 3) & (x_mm < hi - 3)
        assert sel.sum() > 100
        slope = np.polyfit(x_mm[sel], h_px[sel] * cam.mm_per_px, 1)[0]
        assert math.degrees(math.atan(sign * slope)) == pytest.approx(truth, abs=0.1)
    # the rendered photo: the pile region differs from the bare scene exactly there
    img = synth.render_pile(prof, cam, np.random.default_rng(2))
    assert img.shape == (cam.height_px, cam.width_px, 3)
    top_row = int(cam.plate_row_px - prof.height(np.array([6.0]))[0] / cam.mm_per_px)
    assert img[top_row + 8, int(cam.x_center_px + 6 / cam.mm_per_px), 1] < \
        img[top_row - 30, int(cam.x_center_px + 6 / cam.mm_per_px), 1]


def test_slope_photo_plate_edge_at_the_angle():
    cam = synth.SlopeCamera(noise_sigma=0.0, light_strength=0.0)
    angle = 22.4
    img = synth.render_slope_photo(angle, synth.StalkShape(), "longitudinal", cam,
                                   np.random.default_rng(0)).astype(float)
    g = img[..., 1]
    cols = np.arange(200, 420)
    # top edge of the plate: the first row from above darker than the wall by half
    wall = np.median(g[:40])
    edge = []
    for c in cols:
        col = g[:, c]
        r = int(np.argmax(col < wall - 0.5 * (wall - 0.52 * 255 * 0.85)))
        # sub-pixel by linear interpolation across the threshold
        thr = wall - 0.5 * (wall - 0.52 * 255 * 0.85)
        edge.append(r - 1 + (col[r - 1] - thr) / (col[r - 1] - col[r]))
    slope = np.polyfit(cols, edge, 1)[0]
    assert math.degrees(math.atan(slope)) == pytest.approx(angle, abs=0.1)


def test_throw_photo_shows_one_stalk_per_flash():
    cam = synth.ThrowCamera(noise_sigma=0.0, light_strength=0.0, strobe_hz=40.0)
    m = synth.throw_motion(3.5, 10.0, floor_mm=-cam.drop_mm, spin_dps=0)
    img = synth.render_throw_photo(m, synth.StalkShape(), cam, np.random.default_rng(0))
    bg = synth._throw.throw_background(cam, np.random.default_rng(0))
    diff = np.abs(img.astype(float) - bg * 255).sum(axis=2) > 60
    diff[:, : int(cam.outlet_x_px) + 2] = False
    n, labels, stats, cents = cv2.connectedComponentsWithStats(diff.astype(np.uint8))
    big = stats[1:, cv2.CC_STAT_AREA] > 20
    ts = np.arange(0, m.t_s[-1], 1 / 40.0)
    x, y, _ = m.at(ts)
    cx, cy = cam.to_px(x, y)
    expect = cx - 24 / cam.mm_per_px >= cam.outlet_x_px
    assert big.sum() == expect.sum()
    got = cents[1:][big]
    got = got[np.argsort(got[:, 0])]
    np.testing.assert_allclose(got[:, 0], cx[expect], atol=0.6)
    np.testing.assert_allclose(got[:, 1], cy[expect], atol=0.6)


# ----------------------------------------------------------------------------- lab folder

def _tiny_runs():
    cam = synth.BounceCamera(fps=120.0)
    return [
        synth.BounceRun("b1", surface="stalk", release_height_mm=300, e=0.46, camera=cam,
                        media="png"),
        synth.PileRun("p1", angle_left_deg=25.0, angle_right_deg=27.0),
        synth.ThrowRun("t1", rpm=400, distance_mm=603.0, media="photo"),
        synth.ThrowRun("t2", rpm=500, distance_mm=664.7, media="avi",
                       camera=synth.ThrowCamera(fps=60.0)),
        synth.SlopeRun("s1", orientation="oblique", mu=0.41),
        synth.SlopeRun("s2", orientation="transverse", mu=0.40, video=True,
                       motion=synth.slope_motion(0.40, rate_dps=8.0, pre_s=0.2, post_s=0.4),
                       camera=synth.SlopeCamera(fps=15.0)),
    ]


def test_write_lab_follows_the_contract(tmp_path):
    truth = synth.write_lab(tmp_path / "lab", _tiny_runs(), seed=4)
    lab = tmp_path / "lab"
    runs = pd.read_csv(lab / "runs.csv", keep_default_na=False)
    assert list(runs.run_id) == ["b1", "p1", "t1", "t2", "s1", "s2"]
    from kgvision.io import check_lab
    assert [str(p) for p in check_lab(lab)] == []
    by = runs.set_index("run_id")
    assert by.loc["b1", "fps"] == "120.0" and by.loc["b1", "grid_mm"] == "10.0"
    assert by.loc["t1", "fps"] == "" and by.loc["t2", "fps"] == "60.0"
    assert float(by.loc["s1", "angle_deg"]) == pytest.approx(math.degrees(math.atan(0.41)),
                                                             abs=0.005)
    assert by.loc["s2", "angle_deg"] == ""
    tr = truth.set_index("run_id")
    assert tr.loc["b1", "e"] == pytest.approx(0.46, abs=1e-9)
    assert tr.loc["b1", "H0_mm"] == pytest.approx(300.0, abs=1e-9)
    assert tr.loc["p1", "angle_deg"] == pytest.approx(26.0)
    assert tr.loc["t2", "distance_mm"] == pytest.approx(664.7, abs=0.05)
    assert math.isnan(tr.loc["t1", "launch_speed_mps"])      # a photo has no frame times
    assert tr.loc["s2", "mu"] == pytest.approx(0.40)
    from kgvision.measure.extras import BOUNCE_EXTRAS, PILE_EXTRAS
    assert set(pd.read_csv(lab / "truth.csv").columns) <= {
        "run_id", "H0_mm", "H1_mm", "e", "angle_left_deg", "angle_right_deg", "angle_deg",
        "distance_mm", "launch_speed_mps", "launch_angle_deg", "mu"} | set(BOUNCE_EXTRAS) \
        | set(PILE_EXTRAS)
    # the observables beyond the paper's: the exact motion's and profile's
    assert tr.loc["b1", "e2"] == pytest.approx(0.46, abs=0.002)      # the generator's e again
    assert tr.loc["p1", "height_mm"] > 0 and by.loc["p1", "mm_per_px"] != ""
    # frame count of the bounce: the whole motion at the camera's rate
    frames = sorted((lab / "bounce" / "b1").iterdir())
    m_end = len(frames) / 120.0
    assert 0.45 < m_end < 0.8


def test_runs_are_reproducible_per_seed(tmp_path):
    run = synth.PileRun("p1", angle_left_deg=25.0, angle_right_deg=27.0)
    a, _ = synth.render_run(run, tmp_path / "a", seed=3)
    b, _ = synth.render_run(run, tmp_path / "b", seed=3)
    c, _ = synth.render_run(run, tmp_path / "c", seed=4)
    ia, ib, ic = (cv2.imread(str(tmp_path / d / a["media"])) for d in "abc")
    assert np.array_equal(ia, ib)
    assert not np.array_equal(ia, ic)
    # the campaign of the paper's conditions is seeded too
    c1 = synth.default_campaign(seed=2, runs_per_condition=2)
    c2 = synth.default_campaign(seed=2, runs_per_condition=2)
    assert c1 == c2
    assert len([r for r in c1 if r.test == "bounce"]) == 12
    assert {r.rpm for r in c1 if r.test == "throw"} == {400, 500, 600, 700}
    e_steel = [r.e for r in c1 if r.test == "bounce" and r.surface == "steel"]
    assert abs(np.mean(e_steel) - 0.53) < 0.03


def test_cli_errors_name_the_option(tmp_path, capsys):
    from pipelines.cli import main

    assert main(["synth", str(tmp_path / "x"), "--tests", "bounce,jump"]) == 2
    assert "--tests" in capsys.readouterr().err
    (tmp_path / "y").mkdir()
    (tmp_path / "y" / "runs.csv").write_text("run_id,test,media\n")
    assert main(["synth", str(tmp_path / "y"), "--tests", "pile"]) == 2
    err = capsys.readouterr().err
    assert "runs.csv" in err and "--force" in err


def test_cli_writes_a_lab(tmp_path):
    from pipelines.cli import main

    assert main(["synth", str(tmp_path / "lab"), "--tests", "pile", "--seed", "3",
                 "--runs-per-condition", "2"]) == 0
    runs = pd.read_csv(tmp_path / "lab" / "runs.csv")
    assert list(runs.run_id) == ["pile_1", "pile_2"]
    assert (tmp_path / "lab" / "truth.csv").exists()


def test_sample_media_is_what_kg_synth_small_renders(tmp_path):
    """sample_media/ is regenerable by its documented command: the specs of
    ``kg synth sample_media --seed 1 --small`` render the same truth and the same photos."""
    from pathlib import Path

    from kgvision.io import check_lab

    sample = Path(__file__).resolve().parents[3] / "sample_media"
    assert [str(p) for p in check_lab(sample)] == []
    runs = synth.default_campaign(seed=1, small=True)
    truth = pd.read_csv(sample / "truth.csv").set_index("run_id")
    listed = pd.read_csv(sample / "runs.csv")
    assert list(listed.run_id) == [r.run_id for r in runs]
    assert set(listed.test) == {"bounce", "pile", "throw", "slope"}
    for run in runs:
        if run.test not in ("pile", "slope") or getattr(run, "video", False):
            continue                                   # the stills are quick to re-render
        row, tr = synth.render_run(run, tmp_path, seed=1)
        for k, v in tr.items():
            if k != "run_id":
                assert truth.loc[run.run_id, k] == pytest.approx(v, abs=2e-6)
        assert np.array_equal(cv2.imread(str(tmp_path / row["media"])),
                              cv2.imread(str(sample / row["media"])))
    # the bounce truth obeys the contract's e = sqrt(H1 / H0)
    b = truth[truth.index.str.startswith("bounce")]
    np.testing.assert_allclose(b.e, np.sqrt(b.H1_mm / b.H0_mm), atol=2e-6)


def test_lamp_flicker_modulates_whole_frames():
    """flicker: the frame's brightness follows 1 + a sin(2 pi f t) (AC lamps at 100 Hz)."""
    shape = synth.StalkShape()
    m = synth.bounce_motion(300.0, 0.5, shape, pre_s=0.05)        # at rest for 20 frames
    cam = _quiet_bounce_camera(fps=400.0, flicker=0.05, frame_phase_s=0.0)
    it = synth.render_bounce(m, shape, cam, "steel", np.random.default_rng(0))
    means = np.array([next(it)[:400].astype(float).mean() for _ in range(8)])
    t = np.arange(8) / 400.0
    expect = 1 + 0.05 * np.sin(2 * np.pi * 100 * t)
    np.testing.assert_allclose(means / means[0], expect / expect[0], rtol=2e-3)
