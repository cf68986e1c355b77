import numpy as np
import pytest

from kgvision.measure import (background_model, find_grid_scale, measure_bounce,
                              motion_window, track_frames)


def _measure(frames, fps=500.0, grid=True):
    bg = background_model(np.stack(frames[::8]))
    if grid:
        sc = find_grid_scale(bg.image[:250], 10.0)
        return measure_bounce(iter(frames), bg, fps, sc.mm_per_px, sc.mm_per_px_u), sc
    return measure_bounce(iter(frames), bg, fps, 1.0), None


@pytest.mark.parametrize("H0,e,seed", [(200.0, 0.53, 1), (180.0, 0.46, 2)])
def test_tumbling_stalk_heights_and_restitution(draw, H0, e, seed):
    frames, truth = draw.bounce_frames(H0=H0, e=e, seed=seed)
    rec, sc = _measure(frames)
    assert sc.mm_per_px == pytest.approx(1.0, rel=1e-3)
    assert abs(rec.H0_mm - truth["H0_mm"]) < 1.0
    assert abs(rec.H1_mm - truth["H1_mm"]) < 0.5
    assert abs(rec.e - truth["e"]) < 0.005
    # uncertainties are stated, positive and consistent with the errors
    assert 0 < rec.H1_mm_u < 1.0 and 0 < rec.e_u < 0.01
    assert abs(rec.e - truth["e"]) < 5 * rec.e_u + 1e-3
    # height-time series: zero at the contact, the apex height after it
    assert np.nanmax(rec.height_mm[int(rec.t_contact_s * 500) + 2:]) == pytest.approx(
        truth["H1_mm"], abs=1.0)
    assert rec.t_s.shape == rec.height_mm.shape == rec.orientation_deg.shape
    # the stalk tumbles: its orientation changes through the fall
    o = rec.orientation_deg[np.isfinite(rec.orientation_deg)]
    assert np.ptp(o) > 20
    assert "gravity_mismatch" not in rec.flags
    assert rec.provenance["g_fit_mps2"] == pytest.approx(9.81, rel=0.01)


def test_subpixel_centroid(draw):
    frames, _ = draw.bounce_frames(H0=150.0, noise=1.0, spin=0.0)
    bg = background_model(np.stack(frames[::8]))
    x, y, ang, found, border = track_frames(frames[:5], bg).arrays()
    # the stalk is drawn at column 80 exactly, at rest: sub-pixel centroid
    assert found.all() and not border.any()
    assert np.all(np.abs(x - 80.0) < 0.1)


def test_stalk_never_found(draw):
    frames, _ = draw.bounce_frames(visible=False, n=60)
    rec, _ = _measure(frames, grid=False)
    assert not rec and "never found" in rec.message


def test_stalk_leaves_the_frame(draw):
    # drifts sideways out of the 160 px wide view during the fall
    frames, _ = draw.bounce_frames(drift_px_s=500.0)
    rec, _ = _measure(frames, grid=False)
    assert not rec and "leaves the frame" in rec.message


def test_stalk_never_bounces(draw):
    frames, _ = draw.bounce_frames(e=0.0)
    rec, _ = _measure(frames, grid=False)
    assert not rec and "never bounces" in rec.message


def test_other_runs_still_measured_after_failure(draw):
    bad, _ = draw.bounce_frames(e=0.0)
    good, truth = draw.bounce_frames(H0=160.0, e=0.5, seed=4)
    out = [_measure(f, grid=False)[0] for f in (bad, good)]
    assert not out[0] and out[1]
    assert abs(out[1].e - truth["e"]) < 0.005


def test_stalk_resting_for_most_of_the_recording(draw, tmp_path):
    """A long recording where the stalk lies still for 70 % of the frames: a plain median
    background would contain it; the pipeline resamples the moving part."""
    import cv2

    from kgvision.lab import measure_lab

    frames, truth = draw.bounce_frames(H0=160.0, e=0.5, seed=5, n=700)
    d = tmp_path / "drop"
    d.mkdir()
    for i, f in enumerate(frames):
        cv2.imwrite(str(d / f"img{i}.png"), f)
    (tmp_path / "runs.csv").write_text("run_id,test,media,fps,grid_mm\nr1,bounce,drop,500,10\n")
    res = measure_lab(tmp_path)
    (rec,) = res.records
    assert abs(rec.H1_mm - truth["H1_mm"]) < 0.5 and abs(rec.e - truth["e"]) < 0.005
    assert abs(rec.H0_mm - truth["H0_mm"]) < 1.0
    # the stalk lies still from about frame 350: the background came from the moving part
    samples = np.stack(frames[::35])
    a, b = motion_window(samples, background_model(samples).threshold)
    assert a == 0 and 6 <= b <= 12 < len(samples) - 1


def _synth_lab(tmp_path, seed, **cam_kw):
    """Two small rendered bounce runs (kgvision.synth: blur, shading, AVI compression)."""
    from kgvision import synth
    from kgvision.lab import measure_lab

    cam = synth.BounceCamera(width_px=160, height_px=300, plate_row_px=270.3, x_center_px=80,
                             mm_per_px=1.0, fps=300, blur_samples=2, **cam_kw)
    runs = [synth.BounceRun("b", e=0.5, release_height_mm=180, media="avi", camera=cam),
            synth.BounceRun("c", surface="stalk", e=0.45, release_height_mm=160,
                            media="avi", camera=cam)]
    truth = synth.write_lab(tmp_path, runs, seed=seed).set_index("run_id")
    return measure_lab(tmp_path), truth


@pytest.mark.parametrize("cam_kw,seed", [({"flicker": 0.02}, 1), ({"flicker": 0.06}, 2),
                                         ({"noise_sigma": 0.035}, 3)])
def test_lamp_flicker_and_sensor_noise(tmp_path, cam_kw, seed):
    """A +-2 % / +-6 % frame-wide brightness swing at 100 Hz crossed the background
    difference threshold in every frame, and noise 0.035 (about 9 grey levels) split the
    stalk at the coordinate paper's lines: every run failed ('no free fall seen'). With a
    per-frame gain, a MAD-based threshold and opening/closing, every run is measured within
    the accuracy targets (H1 0.5 mm, e 0.005), inside three stated uncertainties."""
    res, truth = _synth_lab(tmp_path, seed, **cam_kw)
    assert [f.message for f in res.failures] == []
    for rec in res.records:
        t = truth.loc[rec.run_id]
        assert abs(rec.H1_mm - t.H1_mm) < 0.5 and abs(rec.H0_mm - t.H0_mm) < 1.0
        assert abs(rec.e - t.e) < 0.005
        assert abs(rec.H1_mm - t.H1_mm) < 3 * rec.H1_mm_u
        assert abs(rec.e - t.e) < 3 * rec.e_u
        assert rec.provenance["g_fit_mps2"] == pytest.approx(9.81, rel=0.01)


def test_background_and_gain_under_flicker(draw):
    """The background is brought to the samples' common brightness; a frame's gain against
    it is the lamp's factor; the noise estimate is the sensor's, not the flicker's."""
    from kgvision.measure.bounce import _sample_index, frame_gain

    frames, _ = draw.bounce_frames(H0=150.0, flicker=0.06, noise=2.0, seed=3)
    flat, _ = draw.bounce_frames(H0=150.0, noise=2.0, seed=3)
    bg = background_model(np.stack(frames[::8]))
    assert 1.5 < bg.noise < 2.6                      # sensor sigma 2 (+ 8-bit rounding)
    assert bg.threshold < 15                         # 6 % of 215 would be 13 grey levels
    idx = _sample_index(bg.image.shape)
    for i in (1, 3, 7):
        g = 1 + 0.06 * np.sin(2 * np.pi * 100.0 * i / 500.0)
        ref = background_model(np.stack(flat[::8])).image
        assert frame_gain(frames[i], ref, idx) == pytest.approx(g, abs=0.004)


def test_stated_uncertainty_covers_the_error(draw):
    """Across seeded trials (flicker, noise 4 grey levels) |error| < 3 u for H0, H1 and e in
    most trials; the pixel scale's uncertainty enters H0 and H1 in full, e not at all."""
    hits, n = np.zeros(3), 0
    for seed in range(6):
        H0, e = 150.0 + 10 * seed, 0.45 + 0.02 * seed
        frames, truth = draw.bounce_frames(H0=H0, e=e, seed=10 + seed, noise=4.0,
                                           flicker=0.04)
        bg = background_model(np.stack(frames[::8]))
        rec = measure_bounce(iter(frames), bg, 500.0, 1.0, 0.0)
        assert rec, rec
        err = np.abs([rec.H0_mm - H0, rec.H1_mm - truth["H1_mm"], rec.e - e])
        u = np.array([rec.H0_mm_u, rec.H1_mm_u, rec.e_u])
        assert np.all(err < 0.5) and err[2] < 0.005
        hits += err < 3 * u
        n += 1
        # a scale known to 0.3 %: H0 and H1 take it in full, e does not change
        r2 = measure_bounce(iter(frames), bg, 500.0, 1.0, 0.003)
        assert r2.H1_mm_u == pytest.approx(np.hypot(rec.H1_mm_u, 0.003 * rec.H1_mm), rel=1e-6)
        assert r2.H0_mm_u >= 0.003 * rec.H0_mm and r2.e_u == pytest.approx(rec.e_u)
        # and the stated e_u is an honest size, not the fit's 3e-5
        assert 5e-5 < rec.e_u < 2e-3
    assert np.all(hits >= 5), hits
