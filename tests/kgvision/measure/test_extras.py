"""The observables beyond the paper's against ground truth: an analytic drop with a known
tilt, sideways speed and second bounce; a pile silhouette of known shape; a funnel video of
known exit times; bad input named."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from kgvision.errors import MeasurementFailure
from kgvision.measure.extras import (bounce_extras, contact_apex, pile_shape,
                                     with_pile_extras)
from kgvision.measure.funnel import measure_funnel
from kgvision.records import PileRecord
from kgvision.synth._funnel import FunnelCamera, exit_times, render_funnel_video

G = 9810.0          # mm/s^2


def drop(H0=350.0, e=0.6, e2=0.5, vx=0.4, tilt=20.0, spin=900.0, fps=1000.0, T=1.2):
    """A point's exact bounce series: free fall from rest, rebounds e and e2 at the same
    contact height, then at rest; sideways vx (m/s) and spin (deg/s) after the contact."""
    t = np.arange(0.0, T, 1.0 / fps)
    t1 = math.sqrt(2 * H0 / G)
    v1 = e * G * t1
    t2 = t1 + 2 * v1 / G
    v2 = e2 * v1
    t3 = t2 + 2 * v2 / G
    h = np.where(t < t1, H0 - 0.5 * G * t ** 2, 0.0)
    s = (t >= t1) & (t < t2)
    h[s] = v1 * (t[s] - t1) - 0.5 * G * (t[s] - t1) ** 2
    s = (t >= t2) & (t < t3)
    h[s] = v2 * (t[s] - t2) - 0.5 * G * (t[s] - t2) ** 2
    x = np.where(t < t1, 0.0, vx * 1000.0 * (t - t1))
    a = np.where(t < t1, tilt, tilt + spin * (t - t1))
    return t, h, x, a, {"H1": e * e * H0, "H2": e2 * e2 * e * e * H0}


def test_bounce_extras_recover_an_exact_drop():
    t, h, x, a, tr = drop()
    ex = bounce_extras(t, h, x, a, 0.5)
    assert ex["release_tilt_deg"] == pytest.approx(20.0, abs=0.01)
    assert ex["rebound_vx_mps"] == pytest.approx(0.4, rel=1e-3)
    assert ex["e2"] == pytest.approx(0.5, abs=0.005)
    assert ex["H2_mm"] == pytest.approx(tr["H2"], abs=0.5)
    assert 0 < ex["e2_u"] < 0.01 and 0 < ex["H2_mm_u"] < 1.0
    # a mirror image (tilt -20 deg, moving left) bounces alike
    ex2 = bounce_extras(t, h, -x, -a, 0.5)
    assert ex2["release_tilt_deg"] == pytest.approx(20.0, abs=0.01)
    assert ex2["rebound_vx_mps"] == pytest.approx(0.4, rel=1e-3)


@pytest.mark.parametrize("fps", [30.0, 1000.0])
def test_contact_and_apex_found_at_a_phones_and_a_high_speed_frame_rate(fps):
    # a 30 fps phone has no frame within 30 ms after the contact: the rise window follows
    # the frame interval, so the same drop is found at both rates
    from pipelines.campaign.observables import spin_from_series
    H0, e = 350.0, 0.6
    t, h, x, a, _ = drop(H0=H0, e=e, fps=fps)
    t1 = math.sqrt(2 * H0 / G)
    t_apex = t1 + e * G * t1 / G
    ev = contact_apex(t, h)
    assert ev is not None
    i_low, i_apex = ev
    assert abs(t[i_low] - t1) <= 1.0 / fps
    assert abs(t[i_apex] - t_apex) <= 0.5 / fps           # the sample nearest the vertex
    ex = bounce_extras(t, h, x, a, 0.5)
    assert "no bounce in the series" not in ex["reasons"].values()
    assert ex["release_tilt_deg"] == pytest.approx(20.0, abs=0.01)
    # the simulated side finds the same contact and apex (one function)
    spin = spin_from_series(t, h, a)
    assert spin == pytest.approx(900.0, rel=0.01)


def test_a_fall_without_a_rebound_has_no_contact():
    t = np.arange(0.0, 0.4, 1 / 30.0)
    assert contact_apex(t, np.maximum(300.0 - 0.5 * G * t ** 2, 0.0)) is None


def test_second_bounce_higher_than_its_fall_is_no_measurement():
    t, h, x, a, _ = drop(e2=1.08)
    ex = bounce_extras(t, h, x, a, 0.5)
    assert math.isnan(ex["e2"]) and math.isnan(ex["H2_mm"])
    assert "physically impossible" in ex["reasons"]["e2"] and "e2 = 1.0" in ex["reasons"]["e2"]
    assert ex["rebound_vx_mps"] == pytest.approx(0.4, rel=1e-3)     # the rest is measured


def test_second_bounce_not_recorded_has_its_reason():
    t, h, x, a, _ = drop(T=0.5)         # the recording stops before the second contact
    ex = bounce_extras(t, h, x, a, 0.5)
    assert math.isnan(ex["e2"]) and ex["reasons"]["e2"]
    assert ex["release_tilt_deg"] == pytest.approx(20.0, abs=0.01)


def test_simulated_drop_goes_through_the_same_function():
    from pipelines.campaign.observables import bounce_extras as sim_extras
    t, h, x, a, tr = drop(fps=5000.0)
    rec = SimpleNamespace(t_s=t, height_mm=h, orientation_deg=a, provenance={"x_mm": x})
    ex = sim_extras(rec)
    assert ex["e2"] == pytest.approx(0.5, abs=0.005)
    assert ex["rebound_vx_mps"] == pytest.approx(0.4, rel=2e-3)
    assert ex["release_tilt_deg"] == pytest.approx(20.0, abs=0.01)
    assert ex["rebound_spin_deg_s"] == pytest.approx(900.0, rel=0.01)


def cone(H=80.0, angle=30.0, s=0.5, skew=0.0):
    """A pile profile (x, h in px at s mm/px): flanks at ``angle``, the apex ``skew`` mm
    right of the middle of the base."""
    half = H / math.tan(math.radians(angle))
    x = np.arange(-half - 20, half + 20, s)
    h = np.clip(H - np.abs(x - skew) * math.tan(math.radians(angle)), 0, None)
    keep = h > 0
    return x[keep] / s, h[keep] / s, half


def test_pile_shape_of_a_cone():
    s = 0.5
    x, h, half = cone(s=s)
    v, u, why = pile_shape(x, h, s, s)
    assert why == ""
    assert v["height_mm"] == pytest.approx(80.0, abs=s)
    assert v["base_width_mm"] == pytest.approx(2 * 0.9 * half, abs=2 * s)
    for q in (25, 50, 75):
        for side in ("left", "right"):
            assert v[f"flank_{side}_h{q}_mm"] == pytest.approx((1 - q / 100) * half, abs=s)
    assert v["height_ratio"] == pytest.approx(80.0 / (0.85 * half), rel=0.01)
    # an edge's u: the line's (its residuals' spread, at least a whole column's 1/sqrt(12)
    # px) and the level's (the height's HEIGHT_U_PX) along the flank's run over rise: a
    # gentler flank reads its edge less well
    from kgvision.measure.extras import HEIGHT_U_PX
    run = 1 / math.tan(math.radians(30.0))
    assert s * HEIGHT_U_PX * run <= u["flank_left_h50_mm"] < 1.5 * s
    assert u["height_mm"] == pytest.approx(HEIGHT_U_PX * s)
    x2, h2, _ = cone(s=s, angle=50.0)
    u2 = pile_shape(x2, h2, s, s)[1]
    assert u2["flank_left_h50_mm"] < u["flank_left_h50_mm"]
    assert 0 < u["height_mm"] < s and 0 < u["height_ratio"] < 0.01
    # without a scale only the ratio
    v2, _, _ = pile_shape(x, h)
    assert math.isnan(v2["height_mm"]) and v2["height_ratio"] == pytest.approx(v["height_ratio"])


def test_pile_shape_sees_an_asymmetric_flank():
    s, H = 0.5, 80.0
    tl, tr = math.tan(math.radians(30.0)), math.tan(math.radians(40.0))
    x = np.arange(-H / tl - 10, H / tr + 10, s)
    h = np.clip(np.minimum(H + x * tl, H - x * tr), 0, None)
    keep = h > 0
    v, _, _ = pile_shape(x[keep] / s, h[keep] / s, s, s)
    axis = 0.5 * (-0.9 * H / tl + 0.9 * H / tr)
    for q in (25, 50, 75):
        assert v[f"flank_left_h{q}_mm"] == pytest.approx(axis + (1 - q / 100) * H / tl, abs=s)
        assert v[f"flank_right_h{q}_mm"] == pytest.approx((1 - q / 100) * H / tr - axis, abs=s)


def test_flat_silhouette_is_a_failure_with_its_reason():
    rec = PileRecord(run_id="p1", profile_x=np.arange(10.0), profile_h=np.zeros(10))
    f = with_pile_extras(rec, 0.5)
    assert isinstance(f, MeasurementFailure) and "height 0 <= 0" in f.message


def test_pile_without_scale_or_funnel_video_says_which_column_is_missing():
    x = np.arange(-100.0, 101.0)          # a cone 40 px high, flanks 0.6 px per px
    rec = PileRecord(run_id="p1", profile_x=x, profile_h=np.clip(40.0 - 0.6 * np.abs(x), 0, None))
    out = with_pile_extras(rec)                     # no mm_per_px, no funnel video
    why = out.provenance["extras_reasons"]
    assert math.isnan(out.height_mm) and "mm_per_px" in why["height_mm"]
    assert "mm_per_px" in why["flank_left_h50_mm"] and "funnel_media" in why["funnel_empty_s"]
    # the ratio needs no scale: 40 px over the half width at 15 % of the height, 34 / 0.6 px
    assert "height_ratio" not in why and abs(out.height_ratio - 40.0 * 0.6 / 34.0) < 0.005
    scaled = with_pile_extras(rec, 0.5, funnel=(1.2, 0.02))
    assert abs(scaled.height_mm - 20.0) < 0.3 and abs(scaled.base_width_mm - 60.0) < 0.5
    assert scaled.funnel_empty_s == 1.2 and not scaled.provenance["extras_reasons"]


def test_funnel_time_against_known_exits():
    t = np.arange(0, 4, 0.02)
    f = np.clip(t / 1.3, 0, 1) ** 1.2
    true95 = float(np.interp(0.95, f, t))
    cam = FunnelCamera()
    res = measure_funnel(render_funnel_video(exit_times(t, f, 300), cam,
                                             np.random.default_rng(1)), cam.fps)
    s, u, _ = res
    assert abs(s - true95) < 2.5 * u and u < 0.04


def test_funnel_video_that_stops_early_fails_with_its_reason():
    t = np.arange(0, 4, 0.02)
    f = np.clip(t / 1.3, 0, 1)
    cam = FunnelCamera()
    frames = render_funnel_video(exit_times(t, f, 300), cam, np.random.default_rng(1))
    res = measure_funnel(frames[:200], cam.fps)
    assert isinstance(res, MeasurementFailure) and "still flows in the last frames" in res.message


def test_manifest_names_a_missing_funnel_video(tmp_path):
    import cv2
    from kgvision.io import check_lab
    img = np.full((200, 300, 3), 200, np.uint8)
    cv2.imwrite(str(tmp_path / "p.png"), img)
    (tmp_path / "runs.csv").write_text("run_id,test,media,mm_per_px,funnel_media\n"
                                       "p1,pile,p.png,0.4,funnel/none.avi\n"
                                       "p2,pile,p.png,-1,\n")
    probs = [str(p) for p in check_lab(tmp_path)]
    assert any("funnel_media" in p and "none.avi" in p and "row 1" in p for p in probs), probs
    assert any("mm_per_px" in p and "row 2" in p for p in probs), probs



def _silhouette_track(length_px, area_px, tilt_deg, fps=500.0, mm_per_px=0.5, H0=300.0,
                      e=0.6):
    """A drop's track as the tracker reports it: a centroid on two parabolas and a blob of
    the given second-moment length and area at a fixed axis angle."""
    from kgvision.measure.bounce import Detection, Track
    g = 9810.0
    tc = math.sqrt(2 * H0 / g)
    v1 = e * math.sqrt(2 * g * H0)
    t = np.arange(-0.05, tc + 2 * v1 / g * 0.9, 1 / fps)
    z = np.where(t < 0, H0, np.where(t < tc, H0 - 0.5 * g * t ** 2,
                                     v1 * (t - tc) - 0.5 * g * (t - tc) ** 2))
    tr = Track()
    for zi in z:
        tr.add(Detection(True, 200.0, 900.0 - zi / mm_per_px, area_px, tilt_deg, length_px,
                         False))
    return tr, fps, mm_per_px


@pytest.mark.parametrize("shape, withheld", [("disc", True), ("square", True),
                                             ("stalk", False), ("thick_stalk", False)])
def test_release_tilt_withheld_for_a_near_round_silhouette(shape, withheld):
    from kgvision.measure.bounce import ROUND_ELONGATION, analyse_track
    from kgvision.measure.extras import with_bounce_extras
    D = 40.0                                     # px
    length, area = {"disc": (math.sqrt(12 / 16) * D, math.pi * D * D / 4),
                    "square": (D, D * D),
                    "stalk": (48.0, 48.0 * 36.6),          # 24 x 18.3 mm side-on at 0.5 mm/px
                    "thick_stalk": (48.0, 48.0 * 42.0)}[shape]  # 24 x 21 mm
    tr, fps, s = _silhouette_track(length, area, 65.0)
    rec = with_bounce_extras(analyse_track(tr, fps, s))
    assert rec, rec
    el = rec.provenance["silhouette_elongation"]
    assert el == pytest.approx(length ** 2 / area, rel=1e-9)
    assert (el < ROUND_ELONGATION) == withheld
    if withheld:
        # no axis: no angle series, no tilt, and the reason says why
        assert np.isnan(rec.orientation_deg).all()
        assert math.isnan(rec.release_tilt_deg)
        assert "near-round" in rec.provenance["extras_reasons"]["release_tilt_deg"]
        assert "near-round" in rec.provenance["axis_withheld"]
    else:
        assert rec.release_tilt_deg == pytest.approx(65.0, abs=1e-6)
        assert rec.provenance["axis_withheld"] is None
    # the heights do not depend on the blob's shape
    assert rec.e == pytest.approx(0.6, abs=2e-3)


def test_rebound_speed_of_a_rolled_camera_is_the_drops_own():
    """A camera rolled by 1 deg turns the vertical rise into an apparent sideways speed of
    ~15 mm/s; the fall (released from rest, so vertical) shows the roll, and the rebound's
    speed comes back to 0.05 m/s within its u."""
    t, h, x, a, _ = drop(vx=0.05)
    r = math.radians(1.0)
    xr, hr = x * math.cos(r) + h * math.sin(r), h * math.cos(r) - x * math.sin(r)
    hr = hr - hr[np.argmin(np.where(t < 0.3, hr, np.inf))]
    ex = bounce_extras(t, hr, xr, a, 0.5)
    assert ex["rebound_vx_mps"] == pytest.approx(0.05, abs=2e-3)
    # the old reading (x alone) was off by the roll's 15 mm/s; the fall's drift removes it
    from kgvision.measure.extras import fall_drift, rebound_vx, contact_apex
    i_low, i_apex = contact_apex(t, hr)
    vx_raw, _ = rebound_vx(t, xr, t[i_low], t[i_apex])
    assert abs(vx_raw - 0.05) > 0.01
    k, se = fall_drift(t, hr, xr, i_low)
    assert k == pytest.approx(math.tan(r), rel=0.02) and se < 1e-3
    assert abs(ex["rebound_vx_mps"] - 0.05) < 2 * ex["rebound_vx_mps_u"] + 1e-3
