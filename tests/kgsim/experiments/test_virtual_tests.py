"""The virtual bench tests against analytic physics and against the lab's own records."""
import math

import numpy as np
import pandas as pd
import pytest

from kgsim.experiments import LaunchState, Params, fly, simulate
from kgsim.experiments.bounce import BounceConfig, run_bounce
from kgsim.experiments.pile import PileConfig, filled_funnel, pile_photo
from kgsim.shapes import sphere_template
from kgvision.errors import UserError
from kgvision.measure.pile import measure_pile
from kgvision.records import BounceRecord, PileRecord, ThrowRecord

G = 9.81


@pytest.mark.parametrize("cr", [0.45, 0.656])
def test_sphere_bounce_reaches_e2_H0(cr):
    # one sphere: the contract's H1 is e^2 H0 (paper Eq. 3) when the contact restitutes e
    rec = run_bounce(BounceConfig(H0_mm=350.0, orientation="horizontal"),
                     Params(stalk_steel_cr=cr), seed=1, template=sphere_template(0.0045))
    assert isinstance(rec, BounceRecord) and rec.source == "sim"
    # the record uses the lab's definition (fall and rebound parabolas meet), which lies below
    # the first touch by e/(1+e) v t_c (the parabolas' straight ends meet inside the contact;
    # ~0.3 mm here)
    touch = rec.provenance["first_touch"]
    assert touch["H0_mm"] == pytest.approx(350.0, abs=0.05)
    assert 0.0 < rec.H0_mm - touch["H0_mm"] < 0.5
    assert rec.H1_mm - touch["H1_mm"] == pytest.approx(rec.H0_mm - touch["H0_mm"], abs=0.05)
    assert rec.H1_mm == pytest.approx(cr * cr * rec.H0_mm, rel=0.01)
    assert rec.e == pytest.approx(cr, rel=0.005)
    assert rec.provenance["lab_analysis"]["H1_mm"] == rec.H1_mm
    # heights are above the centroid at that contact: the release is at H0, the apex at H1
    h = np.asarray(rec.height_mm)
    assert h[0] == pytest.approx(rec.H0_mm, abs=0.01)
    assert h[np.asarray(rec.t_s) > rec.t_contact_s].max() == pytest.approx(rec.H1_mm, abs=0.05)
    assert rec.provenance["seed"] == 1 and rec.provenance["params"]["stalk_steel_cr"] == cr


def test_sphere_on_stalk_row_restitutes_stalk_stalk_cr():
    # head-on onto the crest of the middle stalk of the fixed row: the stalk-stalk pair's e
    rec = run_bounce(BounceConfig(H0_mm=300.0, surface="stalk", orientation="horizontal",
                                  drop_offset=0.0),
                     Params(stalk_stalk_cr=0.523, stalk_steel_cr=0.9), seed=0,
                     template=sphere_template(0.0045))
    assert rec.conditions["surface"] == "stalk"
    assert rec.provenance["first_touch"]["H0_mm"] == pytest.approx(300.0, abs=0.05)
    assert rec.H0_mm == pytest.approx(300.0, abs=0.5)
    assert rec.H1_mm == pytest.approx(0.523 ** 2 * rec.H0_mm, rel=0.01)


def _e_with_mass_ratio(e, ratio):
    """Restitution of a Hertz contact whose damping was set for a mass ``ratio`` times the
    mass it actually carries: the damping ratio grows by sqrt(ratio) (EDEM's Hertz-Mindlin
    damping, beta = ln e / sqrt(ln^2 e + pi^2) and e = exp(pi beta / sqrt(1 - beta^2)))."""
    ln = math.log(e)
    beta = ln / math.sqrt(ln * ln + math.pi ** 2) * math.sqrt(ratio)
    return math.exp(math.pi * beta / math.sqrt(1 - beta * beta))


def test_flat_stalk_bounce_and_tilted_stalk_bounce():
    from kgsim.experiments._engine import template
    tpl = template("medium")
    low = tpl.centers[:, 2] - tpl.radii
    n_low = int(np.sum(low < low.min() + 1e-9))      # spheres touching at once when flat
    # flat drop: n_low equal contacts share the body's mass, but each contact's damping is set
    # with the whole body's mass, so the achieved restitution is that of ratio n_low
    flat = simulate("bounce", {"orientation": "horizontal"}, Params(), seed=0)
    e_flat = _e_with_mass_ratio(0.656, n_low)
    assert flat.H1_mm == pytest.approx(e_flat ** 2 * 350, rel=0.03)
    # tilted: one end hits first and part of the energy goes into spin
    tilt = simulate("bounce", {"surface": "steel", "release_height_mm": 350,
                               "orientation": (30.0, 0.0)}, Params(), seed=0)
    assert 0.05 * 350 < tilt.H1_mm < 0.9 * 0.656 ** 2 * 350


@pytest.mark.parametrize("mu,orientation", [(0.30, "transverse"), (0.50, "longitudinal")])
def test_pinned_pair_slides_at_friction_angle(mu, orientation):
    rec = simulate("slope", {"orientation": orientation}, Params(stalk_steel_csf=mu), seed=2,
                   quick=True)
    # the onset is the instant the load exceeds the static friction (paper Eq. 1): a rigid
    # pinned pair under Coulomb friction at tan(angle) = mu; the record reads it from its
    # slip (kgsim.experiments._series.onset_of_sliding) to a few 200 Hz samples
    assert rec.angle_deg == pytest.approx(math.degrees(math.atan(mu)), abs=0.05)
    assert rec.mu == pytest.approx(math.tan(math.radians(rec.angle_deg)))


def test_flight_replay_matches_projectile_range():
    # no drag, launched at the outlet: x where y = -drop (Halliday, projectile motion)
    v, a, drop = 4.0, 10.0, 150.0
    ls = LaunchState(vel_mps=(v * math.cos(math.radians(a)), v * math.sin(math.radians(a)), 0.0),
                     spin_rad_s=(0.0, 0.0, 30.0))
    rec = fly([ls], Params(), drop_mm=drop, fps=240.0)
    vx, vy = v * math.cos(math.radians(a)), v * math.sin(math.radians(a))
    t = (vy + math.sqrt(vy * vy + 2 * G * drop / 1000)) / G
    assert isinstance(rec, ThrowRecord)
    assert rec.distance_mm == pytest.approx(vx * t * 1000, rel=0.005)
    assert rec.launch_speed_mps == pytest.approx(v, rel=0.01)
    assert rec.launch_angle_deg == pytest.approx(a, abs=0.5)


def test_pile_photo_of_a_known_heap_measures_its_angle():
    # spheres filling a symmetric heap with 30 deg flanks: the photo bridge + kgvision's pile
    # code must give 30 deg (the DEM's piles are measured exactly this way)
    r = 0.004
    cfg = PileConfig()
    pts = []
    tan = math.tan(math.radians(30))
    for z in np.arange(r, 0.07, 1.5 * r):
        half = (0.075 - z) / tan
        for x in np.arange(-half + r, half - r + 1e-9, 1.5 * r):
            pts.append((x, 0.0, z))
    P = np.array(pts)
    img, mask, x0 = pile_photo(P, np.full(len(P), r), cfg)
    rec = measure_pile(img, polarity=-1)
    assert isinstance(rec, PileRecord)
    # the flank is a staircase of 8 mm discs in 6 mm layers, eight steps over the fitted band:
    # a line through it is fixed to within about a step's depth over the band's length
    # (~1.6 deg for the lower-quartile line of kgvision's definition, which follows the dents)
    assert rec.angle_left_deg == pytest.approx(30.0, abs=2.0)
    assert rec.angle_right_deg == pytest.approx(30.0, abs=2.0)


def test_filled_funnel_is_cached(tmp_path):
    cfg = PileConfig(n_stalks=6, fill_settle_s=0.05)
    st1, hit1, _ = filled_funnel(cfg, 3, cache_dir=tmp_path)
    st2, hit2, sec2 = filled_funnel(cfg, 3, cache_dir=tmp_path)
    assert (hit1, hit2) == (False, True) and sec2 == 0.0
    assert np.array_equal(st1["pos"], st2["pos"])
    assert list(st2["names"]) == list(st1["names"])
    # resting on the gate inside the funnel, below its rim
    assert np.all(st1["pos"][:, 2] > cfg.outlet_z)
    assert np.all(st1["pos"][:, 2] < cfg.outlet_z + cfg.funnel_height_mm / 1000)
    st3, hit3, _ = filled_funnel(cfg, 4, cache_dir=tmp_path)
    assert not hit3 and not np.array_equal(st3["pos"], st1["pos"])


def test_sim_and_lab_records_share_one_table(tmp_path):
    # a lab slope trial (instrument reading, paper's method) measured by kgvision, and the
    # virtual trial of the same condition: one table, same columns, same definitions
    from kgvision.lab import GROUP_BY, measure_lab
    from kgvision.records import SlopeRecord
    from kgvision.synth import SlopeRun, write_lab
    write_lab(tmp_path, [SlopeRun("lab_s1", orientation="transverse", mu=0.41)], seed=5)
    lab = measure_lab(tmp_path).records
    assert len(lab) == 1 and lab[0].source == "lab"
    sim = simulate("slope", {"orientation": "transverse"}, Params(stalk_steel_csf=0.41),
                   seed=0, quick=True)
    df = pd.DataFrame([r.to_row() for r in lab + [sim]])
    assert list(df["source"]) == ["lab", "sim"]
    lab_cols, sim_cols = set(lab[0].to_row()), set(sim.to_row())
    shared = {"run_id", "test", "source", "flags", *GROUP_BY["slope"]}
    shared |= {c for k in SlopeRecord.values_ for c in (k, k + "_u")}
    assert shared <= lab_cols and shared <= sim_cols
    assert sim_cols <= lab_cols            # the virtual trial adds no column of its own
    assert (df["orientation"] == "transverse").all()
    # same definition (mu = tan(angle), paper Eq. 1) and the same value within the bench's
    # instrument resolution and the model's onset accuracy
    for _, row in df.iterrows():
        assert row["mu"] == pytest.approx(math.tan(math.radians(row["angle_deg"])), rel=1e-9)
    assert df.loc[1, "angle_deg"] == pytest.approx(df.loc[0, "angle_deg"], abs=0.5)


def test_bad_conditions_are_user_errors():
    with pytest.raises(UserError, match="unknown key 'colour'"):
        simulate("bounce", {"colour": "red"})
    with pytest.raises(UserError, match="unknown test"):
        simulate("drop", {})
    with pytest.raises(UserError, match="orientation"):
        simulate("slope", {"orientation": "sideways"})


def test_dem_lab_is_a_valid_lab_measured_back(tmp_path):
    # the DEM's slope trial rendered as a tilting-plate video: kg check passes and kgvision's
    # video measurement recovers the DEM's onset angle within its accuracy target (0.5 deg)
    from kgvision.io import check_lab
    from kgvision.lab import measure_lab
    from pipelines.render_lab.from_dem import write_dem_lab
    truth = write_dem_lab(tmp_path, tests=("slope",), quick=True, seed=3)
    assert check_lab(tmp_path) == []
    runs = pd.read_csv(tmp_path / "runs.csv")
    # the quick lab films QUICK_SLOPE_TRIALS placements (a repeat scatter for the interval)
    from pipelines.render_lab.from_dem import QUICK_SLOPE_TRIALS
    assert list(runs["test"]) == ["slope"] * QUICK_SLOPE_TRIALS
    assert all((tmp_path / m).exists() for m in runs["media"])
    assert set(truth.columns) == {"run_id", "angle_deg", "mu"}
    assert truth["angle_deg"][0] == pytest.approx(math.degrees(math.atan(0.372)), abs=0.5)
    meas = measure_lab(tmp_path).table().merge(truth, on="run_id", suffixes=("", "_true"))
    assert len(meas) == QUICK_SLOPE_TRIALS
    assert (meas["angle_deg"] - meas["angle_deg_true"]).abs().max() < 0.5


def test_flight_replay_uses_the_active_drag_effect():
    # quadratic drag switched on through the effects registry: the flight follows the point-
    # mass ODE x'' = -k |v| v, k = rho C_d A / (2 m), A = kappa V^(2/3) (the effect's own law)
    from scipy.integrate import solve_ivp
    from kgsim.experiments._engine import template
    cd, rho, kappa, drop = 1.2, 1.205, 1.395, 150.0
    p = Params(effects=(("quadratic_drag", {"cd": cd}),))
    rec = fly([LaunchState(vel_mps=(6.0, 1.0, 0.0))], p, drop_mm=drop, fps=240.0)
    m = template("medium").mass(1090.0)
    k = rho * cd * kappa * (m / 1090.0) ** (2 / 3) / (2 * m)

    def rhs(t, s):
        v = math.hypot(s[2], s[3])
        return [s[2], s[3], -k * v * s[2], -G - k * v * s[3]]

    def land(t, s):
        return s[1] + drop / 1000
    land.terminal = True
    sol = solve_ivp(rhs, (0, 2), [0, 0, 6.0, 1.0], events=land, rtol=1e-10, atol=1e-12)
    x_true = sol.y_events[0][0][0] * 1000
    free = fly([LaunchState(vel_mps=(6.0, 1.0, 0.0))], Params(), drop_mm=drop)
    assert rec.distance_mm < free.distance_mm - 5
    # the record's distance is the lab's quadratic fit to the points (paper Fig. 14), which
    # under drag is not exact: within 0.5 % of the integrated path
    assert rec.distance_mm == pytest.approx(x_true, rel=0.005)
    assert rec.provenance["params"]["effects"] == [["quadratic_drag", {"cd": cd}]]


def test_kg_synth_from_dem_cli(tmp_path, capsys):
    from pipelines.cli import main
    pfile = tmp_path / "p.json"
    pfile.write_text('{"stalk_steel_csf": 0.45}')
    out = tmp_path / "lab"
    assert main(["synth", str(out), "--from-dem", "--tests", "slope", "--quick",
                 "--params", str(pfile), "--seed", "2"]) == 0
    truth = pd.read_csv(out / "truth.csv")
    assert truth["mu"][0] == pytest.approx(0.45, abs=0.01)      # the file's parameters were used
    pfile.write_text('{"stalk_steel_csf": 0.45, "colour": 1}')
    assert main(["synth", str(tmp_path / "lab2"), "--from-dem", "--tests", "slope",
                 "--params", str(pfile)]) == 2
    assert "unknown parameter 'colour'" in capsys.readouterr().err
