"""The diagnosis' model pieces against closed forms and the full DEM.

* the point-mass flight replay vs the analytic parabola (no effect) and vs the DEM's free flight
  (``kgsim.experiments.fly``) with quadratic drag and with the air jet;
* the launch state and station observables recovered from an exact parabola;
* the bounce impact replay vs the full DEM bounce test (a stalk dropped 350 mm level and at
  a 20 deg tilt), and the lab model replaying each drop's measured tilt;
* the ledger's versions; the hidden-effect spec parser's errors.
"""
import math

import numpy as np
import pandas as pd
import pytest

from kgsim.experiments import LaunchState, Params, fly
from kgvision.errors import UserError
from pipelines import ledger as L
from pipelines.uncertainty import station_type_b
from pipelines.models import (BounceCond, bounce_e, flight, throw_observations,
                              _throw_predict)


def test_flight_without_effects_is_the_parabola():
    tr = flight([], 0.0, 0.0, 3.0, 1.0, z_end_mm=-300.0)
    t, x, y = tr[:, 0], tr[:, 1], tr[:, 2]
    assert np.allclose(x, 3000.0 * t, atol=1e-6)
    assert np.allclose(y, 1000.0 * t - 0.5 * 9.81e3 * t ** 2, atol=1e-6)


def test_point_mass_replay_matches_the_dem_free_flight():
    # the centroid of a rigid body under orientation-independent forces moves as a point mass
    # (the air jet, a position-dependent force, is checked end to end by hidden_3: the DEM
    # made that lab and the replay recovers its U0)
    effect = ("quadratic_drag", {"cd": 2.0})
    ls = LaunchState(vel_mps=(3.2, 0.9, 0.0), spin_rad_s=(0.0, 0.0, 40.0))
    rec = fly([ls], Params(effects=(effect,)), drop_mm=300.0, fps=1000.0)
    tr = flight([effect], 0.0, 0.0, 3.2, 0.9, z_end_mm=-300.0)
    for i in (100, 200, 300):
        assert rec.x_mm[i] == pytest.approx(np.interp(rec.t_s[i], tr[:, 0], tr[:, 1]), abs=0.2)
        assert rec.y_mm[i] == pytest.approx(np.interp(rec.t_s[i], tr[:, 0], tr[:, 2]), abs=0.2)
    free = flight([], 0.0, 0.0, 3.2, 0.9, z_end_mm=-300.0)
    # and the effect matters at that precision (drag: 22 mm shorter at 0.3 s)
    assert np.interp(0.3, free[:, 0], free[:, 1]) - np.interp(0.3, tr[:, 0], tr[:, 1]) > 15


def _parabola_tables(vx=3.0, vy=0.8, fps=120.0, drop=300.0):
    t = np.arange(0, 0.5, 1 / fps)
    x = 20.0 + vx * 1000 * t
    y = 5.0 + vy * 1000 * t - 0.5 * 9810 * t ** 2
    keep = y > -drop - 30
    traj = pd.DataFrame({"run_id": "r1", "test": "throw", "t_s": t[keep], "x_mm": x[keep],
                         "y_mm": y[keep]})
    table = pd.DataFrame([{"run_id": "r1", "test": "throw", "rpm": 500.0, "mm_per_px": 1.6,
                           "outlet_y_px": 170.0, "floor_y_px": 170.0 + drop / 1.6,
                           "distance_mm": np.nan, "distance_mm_u": np.nan}])
    return table, traj


def test_launch_state_and_stations_from_an_exact_parabola():
    table, traj = _parabola_tables()
    (o,) = throw_observations(traj, table)
    assert (o.x0, o.y0, o.vx, o.vy) == pytest.approx((20.0, 5.0, 3.0, 0.8), abs=1e-6)
    assert o.drop_mm == pytest.approx(300.0)
    # station heights above the landing level: y(x) of the parabola + drop
    for X in (200.0, 400.0, 600.0):
        tt = (X - 20.0) / 3000.0
        h = 5.0 + 800 * tt - 0.5 * 9810 * tt ** 2 + 300.0
        if h < 20:
            continue
        assert o.measured[f"h_at_{X:g}mm"][0] == pytest.approx(h, abs=1e-6)
        assert o.measured[f"t_at_{X:g}mm"][0] == pytest.approx(tt, abs=1e-9)
        # no noise left, but the folder's lines and scale (pipelines.uncertainty)
        slope = (800 - 9810 * tt) / 3000.0
        vh, vt = station_type_b(h, slope, X, 3000.0, 1.6)
        assert o.measured[f"h_at_{X:g}mm"][1] == pytest.approx(math.sqrt(vh), rel=0.05)
        assert o.measured[f"t_at_{X:g}mm"][1] == pytest.approx(math.sqrt(vt), rel=0.05)
    pred = _throw_predict(o, [], 0.007)
    for q, (v, u) in o.measured.items():
        assert pred[q] == pytest.approx(v, abs=1e-3 if q[0] == "h" else 1e-6)


def test_bounce_replay_matches_the_full_dem_bounce():
    from kgsim.experiments import run_bounce
    from kgsim.experiments.bounce import BounceConfig
    p = Params()
    full = run_bounce(BounceConfig(H0_mm=350.0, surface="steel", orientation=(0.0, 0.0),
                                   after_contact_s=0.25), p, seed=1)
    e, H1 = bounce_e(BounceCond("steel", 350.0), p, [])
    assert e == pytest.approx(full.e, abs=0.004)
    assert H1 == pytest.approx(full.H1_mm, rel=0.02)
    # the viscoelastic law lowers e in a fast impact and raises it in a slow one
    pv = p.replace(effects=(("viscoelastic_restitution", {"x_ref": 0.02}),))
    e_slow = bounce_e(BounceCond("steel", 100.0), pv, [])[0]
    e_fast = bounce_e(BounceCond("steel", 600.0), pv, [])[0]
    assert e_slow > e + 0.02 and e_fast < e - 0.005


def test_bounce_replay_at_a_measured_tilt_is_the_full_dem_bounce():
    """A tilted stalk strikes with one end and turns: its e is far from a level drop's (here
    0.42 against 0.47), and the lab model replays each drop at the tilt its video shows."""
    from kgsim.experiments import run_bounce
    from kgsim.experiments.bounce import BounceConfig
    from pipelines.models import bounce_measured_table, lab_model
    p = Params()
    full = run_bounce(BounceConfig(H0_mm=350.0, surface="steel", orientation=(20.0, 0.0),
                                   after_contact_s=0.25), p, seed=1)
    e20, _ = bounce_e(BounceCond("steel", 350.0), p, [], tilt_deg=20.0)
    e0, _ = bounce_e(BounceCond("steel", 350.0), p, [])
    assert e20 == pytest.approx(full.e, abs=0.004)
    assert e0 - e20 > 0.04
    # two drops whose fall shows the axis at -20 and +20 deg (a mirror image drops alike),
    # one whose tracker gave no axis: the model predicts their mean at the measured tilts
    table = pd.DataFrame({"run_id": ["b1", "b2", "b3"], "test": "bounce", "surface": "steel",
                          "release_height_mm": 350.0, "H0_mm": 350.6, "H1_mm": 61.0,
                          "e": full.e, "e_u": 0.002, "flags": ""})
    t = np.linspace(0.0, 0.3, 61)
    h = np.where(t < 0.267, 350.0 - 4905.0 * t ** 2, 5.0)
    traj = pd.concat([pd.DataFrame({"run_id": r, "test": "bounce", "t_s": t, "height_mm": h,
                                    "orientation_deg": a})
                      for r, a in (("b1", -20.0), ("b2", 20.0), ("b3", np.nan))])
    obs, model = lab_model((table, traj))
    assert model.bounce == [BounceCond("steel", 350.0, (-20.0, 20.0))]
    pred = model({}, None, {})
    e_pred, u_pred = pred["predicted"].iloc[0], pred["predicted_u"].iloc[0]
    # the impact at the measured 20 deg (a node of the tilt grid), far from level
    assert e_pred == pytest.approx(e20, abs=1e-9) and e_pred == pytest.approx(full.e, abs=0.004)
    assert u_pred == 0.0
    assert obs["mean"].iloc[0] == pytest.approx(full.e)
    # without the tilts (no axis series) the condition is dropped level, as before
    _, conds, _ = bounce_measured_table(table)
    assert conds == [BounceCond("steel", 350.0)]


def test_ledger_versions(tmp_path):
    t = pd.DataFrame({"test": "throw", "condition": ["a", "a", "b"], "quantity": ["x", "y", "x"],
                      "rel_error": [0.03, -0.04, 0.1], "flag": [True, False, True]})
    v1 = L.version_id({"cr": 0.656}, {})
    assert v1 == L.version_id({"cr": 0.656}, {}) != L.version_id({"cr": 0.657}, {})
    assert L.version_id({"cr": 0.6}, {"quadratic_drag": {"cd": 2}}) != L.version_id({"cr": 0.6}, {})
    r = L.rows_for(t, {"cr": 0.656}, {}, lab="lab")
    assert list(r["error"]) == pytest.approx([math.sqrt((0.03 ** 2 + 0.04 ** 2) / 2), 0.1])
    assert list(r["n_flagged"]) == [1, 1]
    f = tmp_path / "ledger.csv"
    L.append(f, r)
    L.append(f, L.rows_for(t.assign(rel_error=t["rel_error"] / 10), {"cr": 0.656},
                           {"quadratic_drag": {"cd": 2.0}}, lab="lab"))
    L.append(f, r)                     # the first version again: replaced, keeps its place
    s = L.summary(L.read(f))
    assert list(s["label"]) == ["baseline", "quadratic_drag"]
    assert s["error"].iloc[1] == pytest.approx(s["error"].iloc[0] / 10)
    (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
    with pytest.raises(UserError, match="lacks column"):
        L.read(tmp_path / "bad.csv")


def test_hidden_spec_errors():
    from pipelines.render_lab.hidden import parse_hidden
    assert parse_hidden("none").effect is None
    s = parse_hidden("quadratic_drag:cd=2")
    assert (s.effect, s.values) == ("quadratic_drag", {"cd": 2.0})
    for text, msg in [("warp", "unknown effect 'warp'"),
                      ("quadratic_drag:cd", "expected param=value"),
                      ("quadratic_drag:cd=x", "expected a number"),
                      ("quadratic_drag:foo=1", "unknown parameter 'foo'"),
                      ("quadratic_drag:cd=99", "outside")]:
        with pytest.raises(UserError, match=msg):
            parse_hidden(text)


def test_measurements_are_reused_only_for_the_same_folder(tmp_path):
    import json
    import os

    from pipelines.models import measure_or_reuse
    lab = tmp_path / "lab"
    (lab / "throw").mkdir(parents=True)
    (lab / "runs.csv").write_text("run_id,test,media\nt1,throw,throw/t1.mp4\n")
    (lab / "throw" / "t1.mp4").write_bytes(b"not a video")
    out = tmp_path / "out"
    with pytest.raises(UserError):                 # nothing cached: it measures (and fails)
        measure_or_reuse(lab, out, progress=False)
    # a cache written from this very folder is reused as it is
    import hashlib
    h = hashlib.sha1((lab / "runs.csv").read_bytes())
    for f in sorted(lab.rglob("*")):
        if f.is_file():
            st = f.stat()
            h.update(f"{f.relative_to(lab)}:{st.st_size}:{st.st_mtime_ns}".encode())
    out.mkdir(exist_ok=True)
    pd.DataFrame({"run_id": ["t1"], "test": ["throw"]}).to_csv(out / "measurements.csv")
    pd.DataFrame({"run_id": ["t1"], "t_s": [0.0]}).to_csv(out / "trajectories.csv")
    (out / "measured_from.json").write_text(json.dumps({"runs_sha1": h.hexdigest()}))
    table, traj = measure_or_reuse(lab, out, progress=False)
    assert list(table["run_id"]) == ["t1"]
    # a changed medium under the same runs.csv invalidates it
    os.utime(lab / "throw" / "t1.mp4", ns=(1, 1))
    with pytest.raises(UserError):
        measure_or_reuse(lab, out, progress=False)


def test_launch_state_read_with_the_replays_own_acceleration():
    """The launch state is read from the first frames with the model's acceleration
    (``pipelines.models.launch_state``): exact on a flight with drag when the drag is the
    model's, biased when it is not; and its covariance covers the truth on held-out labs,
    with a velocity error about a third of a free quadratic's."""
    from pipelines.heldout import heldout_lab
    from pipelines.models import ThrowObs, _launch_fit, launch_state, stalk_mass

    m = stalk_mass()
    effect = [("quadratic_drag", {"cd": 3.0})]
    tr = flight(effect, 15.0, 4.0, 3.4, 1.1, t0=0.004, z_end_mm=-300.0, m=m)
    tl = 0.004 + np.arange(6) / 120.0
    xl, yl = np.interp(tl, tr[:, 0], tr[:, 1]), np.interp(tl, tr[:, 0], tr[:, 2])
    th0, cov = _launch_fit(tl, xl, yl)
    o = ThrowObs("r", 500.0, 0.004, *th0, cov + np.eye(4) * 1e-6, tl, 300.0, (),
                 launch=np.stack([tl, xl, yl], 1))
    assert launch_state(o, effect, m) == pytest.approx([15.0, 4.0, 3.4, 1.1], abs=1e-5)
    # read as gravity alone, the drag's deceleration over the six frames biases the speed
    assert abs(launch_state(o, [], m)[2] - 3.4) > 2e-3

    z, err_v = [], []
    for su in "ac":
        for seed in range(4):
            table, traj, truth = heldout_lab(None, su, 60 + seed)
            trt = truth.set_index("run_id")
            for o in throw_observations(traj, table):
                r = trt.loc[o.run_id]
                if abs(r["nf_t0_s"] - o.t0) > 1e-9:
                    continue                     # a track cut at a collision: other frame
                d = np.array([o.x0 - r["nf_x0_mm"], o.y0 - r["nf_y0_mm"], o.vx - r["nf_vx"],
                              o.vy - r["nf_vy"]])
                z.append(d / np.sqrt(np.diag(o.cov)))
                err_v.append(d[2:])
    z, err_v = np.array(z), np.array(err_v)
    assert len(z) > 50
    # the sandwich covariance with the folder's frame-to-frame correlation: rms z near 1
    # (the white-noise covariance gave 1.1-1.2 on the velocities of these set-ups)
    assert np.all((0.8 < np.sqrt(np.mean(z ** 2, 0))) & (np.sqrt(np.mean(z ** 2, 0)) < 1.2))
    # the velocity to 0.02-0.03 m/s rms (a free quadratic: 0.07-0.09 m/s on these set-ups)
    assert np.sqrt(np.mean(err_v ** 2)) < 0.04
