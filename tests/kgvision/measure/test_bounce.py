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
