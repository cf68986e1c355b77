"""Realistic renders measured back against the renderer's truth (kgvision.synth.realistic):
one small render per case that the measurement once got wrong (seconds each)."""
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

from kgvision.io import read_manifest
from kgvision.lab import measure_run
from kgvision.measure import measure_pile
from kgvision.synth import realistic as RS

DOUBTFUL = ("release_not_seen", "long_contact", "no_free_rebound", "gravity_mismatch",
            "poor_parabola_fit")


def _measure(tmp_path, trial, seed):
    truths = RS.write_realistic_lab(tmp_path, [trial], seed=seed)
    (run,) = read_manifest(tmp_path)
    rec, _ = measure_run(run)
    return rec, truths[0], pd.read_csv(tmp_path / "runs.csv")


def test_distorted_400fps_view_of_bold_lined_paper(tmp_path):
    """400 fps, barrel distortion k1 -0.15, the camera pitched 3 deg and yawed 4 deg, paper
    with bold 50 mm lines over 10 mm ones, tweezers at the release. One pitch for the whole
    view read H1 ~2 mm off and cut the bent parabolas into long_contact; the paper read as
    a ruler down the object's column gives H1 within 1.5 mm, e within 0.015, and no flag
    that doubts the values (the release, behind the tweezers, is extrapolated)."""
    sc = RS.Scene(obj="stalk", diameter_mm=16.0, length_mm=20.0, holder="tweezers",
                  obj_bgr=tuple(RS.STALK_BGR.tolist()), grid_phase_mm=(13.0, 31.0),
                  grid_rotation_deg=0.8)
    se = RS.Sensor(fps=400.0, exposure_s=1 / 2000, blur_samples=2, noise_sigma=0.012,
                   color=False)
    tr = RS.RealisticBounce("d1", H0_mm=150.0, e=0.7, scene=sc, sensor=se, media="avi",
                            jpeg_quality=85, camera_distance_mm=450.0, yaw_deg=4.0,
                            pitch_deg=3.0, roll_deg=0.5, dist=(-0.15, 0.05, 0.0, 0.0, 0.0),
                            width_px=200, height_px=320, angle0_deg=20.0, spin1_dps=150.0,
                            pre_s=0.03, post_s=0.02)
    rec, truth, _ = _measure(tmp_path, tr, seed=5)
    assert rec, getattr(rec, "message", "")
    assert not set(rec.flags) & set(DOUBTFUL), rec.flags
    assert abs(rec.H1_mm - truth.H1_mm) <= 1.5
    assert abs(rec.e - truth.e) <= 0.015


def test_phone_rebound_of_eight_frames(tmp_path):
    """A phone at 30 fps, a 40 mm ball dropped by hand, e 0.49: the rebound flies 8 frames.
    Dropping two frames after the contact (right at 400 fps, 5 ms) left 4 and refused the
    run; at 30 fps the frame after the contact is 33 ms later, in flight. e within 0.03;
    runs.csv gives the paper's offset behind the drop plane and the camera's distance."""
    tr = RS.setup_trial("phone30_ball_hand", "p1", np.random.default_rng([2026, 13, 0, 1]))
    rec, truth, runs = _measure(tmp_path, tr, seed=2026)
    assert runs.grid_offset_mm[0] == 15.0 and runs.camera_distance_mm[0] > 600
    assert rec, getattr(rec, "message", "")
    assert "parallax_corrected" in rec.flags
    assert abs(rec.e - truth.e) <= 0.03


@pytest.mark.parametrize("k", [0, 1])
def test_pile_photo_from_above_the_plate(k):
    """A pile photo taken from 1-3 deg above the plate, with barrel distortion: the plate's
    top is a band, its front face and a dark table lie below it. The background field was
    bent into the table and the pile refused ("pile only 9 px tall", "no pile found");
    now the mean angle is within 1 deg and each flank within 1.5 deg."""
    pl = RS.pile_trial(f"p{k}", np.random.default_rng([2026, 17, k]))
    pl = replace(pl, width_px=360, height_px=240)
    img = RS.render_pile_photo(pl, np.random.default_rng([k, 3]))
    rec = measure_pile(img, pl.run_id)
    assert rec, getattr(rec, "message", "")
    assert abs(rec.angle_deg - 0.5 * (pl.angle_left_deg + pl.angle_right_deg)) <= 1.0
    assert abs(rec.angle_left_deg - pl.angle_left_deg) <= 1.5
    assert abs(rec.angle_right_deg - pl.angle_right_deg) <= 1.5
