"""What real footage has and rendered benches lacked: a hand at the release, the object's
shadow, repeated frames, no coordinate paper, paper with bold lines, and values physics
rules out. Each case is drawn here in a few lines with known truth."""
import math

import cv2
import numpy as np
import pytest

from kgvision.errors import MeasurementFailure
from kgvision.measure import (analyse_run, background_model, find_grid_scale, gate,
                              measure_pile, resolve_scale, track_objects)
from kgvision.measure.scale import Scale, parallax_factor
from kgvision.records import BounceRecord, PileRecord, ThrowRecord

G = 9.80665


def _disc(img, x, y, r, val):
    cv2.circle(img, (int(round(x * 16)), int(round(y * 16))), int(round(r * 16)), float(val),
               -1, cv2.LINE_AA, shift=4)


def ball_frames(H0=250.0, e=0.7, s=1.0, fps=200.0, h=360, w=240, y_contact=320.0, r=9.0,
                hand=False, shadow=False, repeat=False, drift_px_s=0.0, x0=None, seed=0,
                pre_s=0.03, tail_s=0.03, noise=2.0, shake_px=0.0):
    """A ball released from rest, falling H0 (mm) onto a table at row ``y_contact`` and
    rebounding with restitution e (again at each bounce). ``hand``: a dark hand holds it and
    leaves upwards after the release; ``shadow``: its shadow on the wall, darker, moving in
    step (scaled 0.7, 50 px to the right); ``repeat``: every frame written twice (a 30 fps
    stream in a 60 fps container; frame times stay those of the container); ``shake_px``:
    the camera shakes, the whole view shifted by up to that much each frame."""
    rng = np.random.default_rng(seed)
    g = G * 1000 / s
    h0 = H0 / s
    t_f = math.sqrt(2 * h0 / g)
    v1 = e * math.sqrt(2 * g * h0)
    n = int((pre_s + t_f + 2 * v1 / g + tail_s) * fps)
    x0 = w / 2 - 30 if x0 is None else x0
    bg = np.full((h, w), 150, np.float32)
    bg[int(y_contact + r):] = 110                        # the table
    if shake_px:                                         # texture to register on
        bg += cv2.GaussianBlur(rng.normal(0, 25, (h, w)).astype(np.float32), (0, 0), 3)
    frames = []
    last = None
    for i in range(n):
        if repeat and i % 2 == 1:
            frames.append(last.copy())
            continue
        t = i / fps
        if t < pre_s:
            yc = y_contact - h0
        elif t < pre_s + t_f:
            tt = t - pre_s
            yc = y_contact - h0 + 0.5 * g * tt * tt
        else:
            tt, vv = t - pre_s - t_f, v1
            while tt > 2 * vv / g and vv > 1:
                tt -= 2 * vv / g
                vv *= e
            yc = y_contact - vv * tt + 0.5 * g * tt * tt
        xc = x0 + drift_px_s * t
        img = bg.copy()
        if shadow:
            _disc(img, xc + 50, y_contact + 5 - 0.7 * (y_contact - yc), r * 1.3, 125)
        _disc(img, xc, yc, r, 235)
        if hand:
            # the hand: above the ball while it holds it, then up and away at 1.5 m/s
            th = max(t - pre_s, 0.0)
            hy = y_contact - h0 - r - 14 - 1500 * th - 3000 * th * th
            hx = xc - 20 - 600 * th
            cv2.rectangle(img, (int(hx - 25), int(hy - 25)), (int(hx + 35), int(hy + 14)),
                          55, -1)
        if shake_px:
            d = rng.uniform(-shake_px, shake_px, 2)
            img = cv2.warpAffine(img, np.float32([[1, 0, d[0]], [0, 1, d[1]]]),
                                 (w, h), borderMode=cv2.BORDER_REPLICATE)
        img += rng.normal(0, noise, img.shape).astype(np.float32)
        last = np.clip(img, 0, 255).astype(np.uint8)
        frames.append(last)
    return frames, {"H0_mm": H0, "H1_mm": e * e * H0, "e": e}


def _bg(frames):
    return background_model(np.stack(frames[::6]))


def test_hand_and_shadow_rejected_by_physics():
    frames, truth = ball_frames(hand=True, shadow=True)
    bg = _bg(frames)
    track = track_objects(iter(frames), bg, 200.0, 1.0)
    rec = analyse_run(track, 200.0, Scale(1.0, 0.0, "mm_per_px"))
    assert rec, rec
    # the hand is larger and the shadow moves as well: the ball is the one in free flight
    assert abs(rec.e - truth["e"]) < 0.005
    assert abs(rec.H1_mm - truth["H1_mm"]) < 1.0
    reasons = [r for _, r in track.rejected]
    assert any("shadow" in r and "darker" in r for r in reasons), reasons
    # the hand: held still, then up and away faster and faster (not gravity's parabola)
    assert any("no free flight" in r or "curvature gives g" in r for r in reasons), reasons
    assert len(reasons) == 2


def test_scale_from_gravity_alone():
    # no paper, no mm_per_px, no scale bar: the free fall's curvature at the known frame
    # rate gives the scale (here 0.8 mm/px), with its uncertainty; e needs no scale at all
    frames, truth = ball_frames(s=0.8, H0=200.0, e=0.6)
    bg = _bg(frames)
    track = track_objects(iter(frames), bg, 200.0)
    rec = analyse_run(track, 200.0, None)
    assert rec, rec
    assert "scale_from_gravity" in rec.flags
    assert rec.mm_per_px == pytest.approx(0.8, rel=0.01)
    assert 0 < rec.mm_per_px_u < 0.01 * rec.mm_per_px
    assert abs(rec.e - truth["e"]) < 0.005
    assert abs(rec.H0_mm - truth["H0_mm"]) < 2.0


def test_repeated_frames_left_out():
    # a 30 fps stream in a 60 fps container: every frame twice; the repeats are no new
    # exposure and leave the fits
    frames, truth = ball_frames(fps=60.0, H0=300.0, e=0.8, s=2.0, y_contact=300.0, r=6,
                                repeat=True, pre_s=0.05)
    bg = _bg(frames)
    track = track_objects(iter(frames), bg, 60.0, 2.0)
    assert sum(track.repeat) >= len(frames) // 2 - 2
    rec = analyse_run(track, 60.0, Scale(2.0, 0.0, "mm_per_px"))
    assert rec, rec
    assert rec.provenance["frames_repeated"] == sum(track.repeat)
    assert abs(rec.e - truth["e"]) < 0.03


def test_no_scale_anywhere_message():
    # an object that moves at constant speed (no free flight): nothing gives a scale
    h, w, fps = 200, 200, 100.0
    rng = np.random.default_rng(1)
    frames = []
    for i in range(40):
        img = np.full((h, w), 150, np.float32)
        _disc(img, 100, 20 + 4 * i, 8, 235)
        frames.append(np.clip(img + rng.normal(0, 2, img.shape), 0, 255).astype(np.uint8))
    track = track_objects(iter(frames), _bg(frames), fps)
    rec = analyse_run(track, fps, None)
    assert not rec
    assert "no scale anywhere" in rec.message
    assert "mm_per_px" in rec.message and "grid_mm" in rec.message


def test_object_never_whole_in_view_message():
    # the ball's centre 4 px from the left edge: it touches the border in every frame
    frames, _ = ball_frames(x0=4.0)
    track = track_objects(iter(frames), _bg(frames), 200.0, 1.0)
    rec = analyse_run(track, 200.0, Scale(1.0, 0.0, "mm_per_px"))
    assert not rec
    assert "never whole in view" in rec.message


def test_gravity_rules_out_a_wrong_scale():
    # mm_per_px stated twice too large: the fall's curvature gives g 2x: a failure naming it
    frames, _ = ball_frames()
    track = track_objects(iter(frames), _bg(frames), 200.0, 2.0)
    rec = analyse_run(track, 200.0, Scale(2.0, 0.0, "mm_per_px"))
    assert not rec
    assert "gravity rules the scale out" in rec.message and "g = 19.6" in rec.message
    said = float(rec.message.split("gravity says ")[1].split(" mm/px")[0])
    assert said == pytest.approx(1.0, rel=0.01)
    assert rec.details["record"].e == pytest.approx(0.7, abs=0.01)


def test_grid_family_chosen_by_gravity():
    # grid_mm names the bold lines' pitch (50 mm) while the finest family is read: the
    # hierarchy's other reading is the one gravity confirms
    frames, _ = ball_frames()
    track = track_objects(iter(frames), _bg(frames), 200.0)
    wrong = Scale(0.2, 0.001, "grid", alternatives=(1.0, 2.0))
    rec = analyse_run(track, 200.0, wrong)
    assert rec, rec
    assert rec.mm_per_px == pytest.approx(1.0)
    assert "grid_family_from_gravity" in rec.flags


def _paper(h, w, fine, bold_every, rot=1.0, seed=0, mid_every=None):
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    th = math.radians(rot)
    u = xx * math.cos(th) + yy * math.sin(th)
    v = -xx * math.sin(th) + yy * math.cos(th)

    def d(q, p):
        return np.abs(((q / p) + 0.5) % 1 - 0.5) * p

    thin = np.clip(1.2 - np.minimum(d(u, fine), d(v, fine)), 0, 1)
    bold = np.clip(2.5 - np.minimum(d(u, fine * bold_every), d(v, fine * bold_every)), 0, 1)
    img = 215 - 45 * thin - 80 * bold
    if mid_every:
        mid = np.clip(1.8 - np.minimum(d(u, fine * mid_every), d(v, fine * mid_every)), 0, 1)
        img -= 30 * mid
    return img + rng.normal(0, 2, (h, w))


@pytest.mark.parametrize("fine,bold,mid", [(10.0, 5, None), (8.0, 5, None),
                                           (6.3, 10, 5)])
def test_coordinate_paper_with_bold_lines(fine, bold, mid):
    # bold lines every 5 (or 10) fine ones: the scale is the fine lines' pitch, not 5x off
    sc = find_grid_scale(_paper(400, 400, fine, bold, mid_every=mid), 1.0)
    assert sc.pitch_px == pytest.approx(fine, rel=2e-3)
    assert sc.mm_per_px == pytest.approx(1.0 / fine, rel=2e-3)
    assert len(sc.families) >= 2 and sc.families[0] > sc.families[-1]


def _num(values):
    return lambda k: float(values.get(k, math.nan))


def test_mm_per_px_and_scale_bar_columns():
    sc = resolve_scale(_num({"mm_per_px": 0.25, "grid_mm": 10.0}))
    assert (sc.mm_per_px, sc.source) == (0.25, "mm_per_px")
    # a 300 mm ruler from (100, 50) to (100, 650): 0.5 mm/px, +-0.29 px at each end
    bar = {"scale_x1_px": 100, "scale_y1_px": 50, "scale_x2_px": 100, "scale_y2_px": 650,
           "scale_mm": 300}
    sc = resolve_scale(_num(bar))
    assert sc.source == "scale_bar" and sc.mm_per_px == pytest.approx(0.5)
    assert sc.mm_per_px_u == pytest.approx(0.5 * math.sqrt(2) * 0.5 / math.sqrt(3) / 600)
    # the ruler 50 mm behind the drop plane, the camera 1000 mm in front of it: the drop
    # plane's scale is the ruler's times d / (d + offset)
    sc = resolve_scale(_num(bar | {"camera_distance_mm": 1000, "grid_offset_mm": 50}))
    assert sc.mm_per_px == pytest.approx(0.5 * 1000 / 1050)
    assert "parallax_corrected" in sc.flags
    assert parallax_factor(math.nan, 50.0) == 1.0
    short = resolve_scale(_num(bar | {"scale_y2_px": 55}))
    assert not short and "scale bar too short" in short.message and "scale_mm" in short.message
    assert resolve_scale(_num({})) is None


def test_gate_refuses_e_above_one():
    rec = BounceRecord("b1", H0_mm=100.0, H1_mm=121.0, e=1.1)
    out = gate(rec)
    assert isinstance(out, MeasurementFailure) and out.run_id == "b1"
    assert "e = 1.100 > 1" in out.message and "H1 = 121.0 mm" in out.message
    assert out.details["record"] is rec
    ok = BounceRecord("b2", H0_mm=100.0, H1_mm=49.0, e=0.7)
    assert gate(ok) is ok


def test_gate_refuses_a_pile_flank_at_90_deg():
    rec = PileRecord("p1", angle_left_deg=5.9, angle_right_deg=90.0, angle_deg=47.9)
    out = gate(rec)
    assert not out and "right flank at 90.0 deg" in out.message
    out = gate(PileRecord("p2", angle_left_deg=3.0, angle_right_deg=30.0, angle_deg=16.5))
    assert not out and "left flank at 3.0 deg" in out.message


def test_gate_on_a_pile_photo_cut_short(draw):
    # the lower part of the photo decodes grey (a truncated JPEG): flanks come out at 90 deg
    img = draw.pile_image()
    assert gate(measure_pile(img))
    cut = img.copy()
    cut[200:] = 128
    out = gate(measure_pile(cut))
    assert not out and "implausible pile" in out.message and "flank at 89" in out.message


def test_gate_refuses_a_throw_landing_behind_the_outlet():
    x = np.array([10.0, 20.0, 30.0])
    rec = ThrowRecord("t1", distance_mm=50.0, x_mm=x, y_mm=x,
                      provenance={"x_landing_mm": -50.0})
    out = gate(rec)
    assert not out and "50 mm behind the outlet" in out.message
    rec = ThrowRecord("t2", distance_mm=500.0, x_mm=x, y_mm=x,
                      provenance={"x_landing_mm": 500.0, "g_fit_mps2": 12.5})
    out = gate(rec)
    assert not out and "g = 12.50" in out.message


def test_throw_path_chosen_by_physics_not_the_hand(draw):
    # the thrower's hand (larger, brighter than the stalk) swings up and out of the view
    from kgvision.measure import choose_path, detect_in_frames, measure_throw
    frames, truth = draw.throw_scene(v=3.0, ang=15.0, seed=4)
    for i, f in enumerate(frames[:25]):
        y = 200 - 6 * i
        cv2.rectangle(f, (60 + 3 * i, y), (110 + 3 * i, y + 30), 250, -1)
    bg = np.median(np.stack(frames), axis=0).astype(np.uint8)
    path, rejected = choose_path(detect_in_frames(frames, bg, 15.0), 100.0, 2.0, bg.shape)
    assert len(path) >= 20
    rec = measure_throw(path[:, 1:], 2.0, (40.0, 100.0), 280.0, path[:, 0] / 100.0)
    assert abs(rec.distance_mm / truth["distance_mm"] - 1) < 0.005
    assert any("hand" in r or "curvature gives g" in r for _, r in rejected), rejected


def test_lab_fails_the_impossible_run_and_measures_the_others(tmp_path, draw):
    from kgvision.lab import measure_lab
    from kgvision.overlay import draw_overlay
    img = draw.pile_image()
    cut = img.copy()
    cut[200:] = 128
    cv2.imwrite(str(tmp_path / "good.png"), img)
    cv2.imwrite(str(tmp_path / "cut.png"), cut)
    (tmp_path / "runs.csv").write_text("run_id,test,media\ngood,pile,good.png\n"
                                       "cut,pile,cut.png\n")
    res = measure_lab(tmp_path, keep_details=True)
    assert [r.run_id for r in res.records] == ["good"]
    assert [f.run_id for f in res.failures] == ["cut"]
    assert "implausible pile" in res.failures[0].message
    tab = res.table().set_index("run_id")
    assert np.isnan(tab.loc["cut", "angle_deg"]) and tab.loc["cut", "flags"] == "failed"
    # the overlay draws what was measured, with the reason
    run = next(r for r in res.runs if r.run_id == "cut")
    ov = draw_overlay(run, res.failures[0], res.details["cut"])
    assert ov.shape[0] > cut.shape[0] and ov.shape[1] >= cut.shape[1]


def test_release_and_apex_above_the_view():
    # released 80 px above the top edge, rebounding above it again (e = 0.95): the fall
    # and the rebound are fitted where the ball is whole, release and apex extrapolated
    frames, truth = ball_frames(H0=400.0, e=0.95, y_contact=320.0, tail_s=0.0)
    track = track_objects(iter(frames), _bg(frames), 200.0, 1.0)
    rec = analyse_run(track, 200.0, Scale(1.0, 0.0, "mm_per_px"))
    assert rec, rec
    assert "release_not_seen" in rec.flags and "apex_extrapolated" in rec.flags
    assert abs(rec.e - truth["e"]) < 0.005
    assert abs(rec.H0_mm - truth["H0_mm"]) < 1.5 and abs(rec.H1_mm - truth["H1_mm"]) < 1.5


def test_camera_shake_registered_away():
    # a hand-held camera: the view jumps by up to 4 px each frame; registered to the
    # background, the ball's path is a clean parabola again
    frames, truth = ball_frames(shake_px=4.0, seed=3)
    bg = background_model(np.stack(frames[::3]))
    track = track_objects(iter(frames), bg, 200.0, 1.0)
    assert track.shake_px > 2.0
    rec = analyse_run(track, 200.0, Scale(1.0, 0.0, "mm_per_px"))
    assert rec, rec
    assert abs(rec.e - truth["e"]) < 0.005
    assert abs(rec.H1_mm - truth["H1_mm"]) < 1.0
