"""Identifiability before any run: which parameters each planned observable pins, and the
smallest set of observables that pins all of them (Fisher information with a box prior)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from pipelines.campaign.lab import LabSummary
from pipelines.campaign.plan import plan_for_lab
from pipelines.identifiability import PlannedObservable, plan_identifiability

B = {"a": (0.0, 1.0), "b": (0.0, 1.0), "c": (0.0, 1.0)}


def _o(name, grad, sd, in_lab=True):
    return PlannedObservable("t", name, "y", grad, sd, in_lab)


def test_plan_pins_what_the_information_allows():
    obs = [_o("1", {"a": 10.0}, 0.1),                      # a alone: sd 0.01 -> pinned
           _o("2", {"b": 10.0, "c": 10.0}, 0.1),          # b + c only: one equation
           _o("3", {"b": 20.0, "c": 20.0}, 0.2),          # collinear with 2: no new equation
           _o("4", {"b": 10.0, "c": -10.0}, 0.1, False)]  # not measured: separates b and c
    plan = plan_identifiability(obs, B, halfwidth=0.03)
    assert plan.pins_alone["t[1] y"] == ["a"]
    assert plan.pins_alone["t[2] y"] == []
    # the lab's three observables pin a only; b and c are perfectly anti-correlated
    assert plan.pinned_lab == ["a"]
    assert plan.correlation_lab.loc["b", "c"] == pytest.approx(-1.0, abs=0.01)
    # Cramer-Rao: a's posterior sd is sd / gradient, shrunk slightly by the box prior
    assert plan.sd_lab["a"] == pytest.approx(1 / math.sqrt(100 / 0.01 + 12), rel=1e-9)
    assert plan.minimal_set_lab is None
    # the smallest set of all candidates: 1 (for a), 4 and one of 2/3 (the better: 2 ties
    # 3 in information, 2 is listed first)
    assert plan.minimal_set == ["t[1] y", "t[2] y", "t[4] y"]
    assert plan.unpinnable == []
    d = plan.to_dict()
    assert d["smallest_set_pinning_all"] == plan.minimal_set
    assert any("pins a" in line for line in plan.lines())


def test_a_parameter_nothing_sees_keeps_its_box():
    plan = plan_identifiability([_o("1", {"a": 10.0}, 0.1)], B)
    assert plan.unpinnable == ["b", "c"] and plan.minimal_set is None
    assert plan.sd_lab["b"] == pytest.approx(1 / math.sqrt(12), rel=1e-9)
    with pytest.raises(ValueError, match="positive sd"):
        plan_identifiability([_o("1", {"a": 1.0}, 0.0)], B)


def test_plan_for_lab_matches_conditions_and_scales_with_release_height():
    table = pd.DataFrame([
        {"test": "bounce", "condition": "release_height_mm=350;surface=steel",
         "observable": "H1_mm", "parameter": "stalk_steel_cr", "per_unit": 200.0,
         "noise_sd": 5.0, "n_runs": 7, "source": "test"},
        {"test": "slope", "condition": "orientation=transverse", "observable": "angle_deg",
         "parameter": "stalk_steel_csf", "per_unit": 50.0, "noise_sd": 0.0, "n_runs": 7,
         "source": "test"}])
    lab = LabSummary.coerce(pd.DataFrame([
        {"test": "bounce", "observable": "H1_mm", "condition": "surface=steel;release_height_mm=700",
         "mean": 150.0, "std": 6.0, "n": 4}]))
    bounds = {"stalk_steel_cr": (0.3, 0.95), "stalk_steel_csf": (0.2, 0.7)}
    plan = plan_for_lab(lab, bounds, table=table)
    lab_obs = [o for o in plan.observables if o.in_lab]
    assert len(lab_obs) == 1
    o = lab_obs[0]
    assert o.gradient["stalk_steel_cr"] == pytest.approx(400.0)        # 700 / 350 x 200
    # the lab mean's u (6 / sqrt 4 = 3) and the model's at 4 trials (10 / sqrt 4 = 5)
    assert o.sd == pytest.approx(math.hypot(3.0, 5.0))
    assert plan.pinned_lab == ["stalk_steel_cr"]
    # the slope is not in the lab: planned at 3 trials with the vision's scatter
    assert plan.minimal_set == ["bounce[release_height_mm=700;surface=steel] H1_mm",
                                "slope[orientation=transverse] angle_deg"]


def test_plan_says_how_many_more_trials_would_pin_all():
    # b and c separated by observable 4 but each only to sd 0.1 / 10 * ... : too wide at
    # these trials; 4x the trials halve every sd
    obs = [_o("1", {"a": 10.0}, 0.1), _o("2", {"b": 1.0, "c": 1.0}, 0.02),
           _o("4", {"b": 1.0, "c": -1.0}, 0.02)]
    plan = plan_identifiability(obs, B, halfwidth=0.03)
    # sd of b from 2 and 4: 0.02 / sqrt(2) = 0.0141 -> 1.96 sd = 0.028: pinned at x1
    assert plan.unpinnable == [] and plan.trials_factor is None
    obs[1] = _o("2", {"b": 1.0, "c": 1.0}, 0.05)
    obs[2] = _o("4", {"b": 1.0, "c": -1.0}, 0.05)
    plan = plan_identifiability(obs, B, halfwidth=0.03)
    # sd 0.05 / sqrt(2 k) <= 0.03 / 1.96 -> k >= 5.3 (the box prior helps a little): 8
    assert plan.unpinnable == ["b", "c"] and plan.trials_factor == 8.0
    assert any("8 times as many trials" in line for line in plan.lines())


def test_rebound_spin_from_a_height_and_angle_series():
    from pipelines.campaign.observables import spin_from_series
    t = np.arange(0, 0.6, 0.001)
    tc = 0.25
    h = np.where(t < tc, 350 - 0.5 * 9810 * t ** 2 * (350 / (0.5 * 9810 * tc ** 2)), 0.0)
    up = t >= tc
    v0 = 1.0                                    # m/s up after the contact
    h[up] = 1000 * (v0 * (t[up] - tc) - 0.5 * 9.81 * (t[up] - tc) ** 2)
    h = np.maximum(h, 0.0)
    # the axis turns at 400 deg/s in flight, reported modulo 180 (an axis)
    ang = np.where(t < tc, 20.0, 20.0 + 400.0 * (t - tc))
    ang = (ang + 90.0) % 180.0 - 90.0
    assert spin_from_series(t, h, ang) == pytest.approx(400.0, rel=1e-6)
    assert math.isnan(spin_from_series(t, np.full_like(t, 5.0), ang))   # no rebound


QUICK_LAB = {("slope", "orientation=transverse"): 3,
             ("bounce", "surface=steel;release_height_mm=350"): 6,
             ("bounce", "surface=stalk;release_height_mm=350"): 20,
             ("pile", ""): 1, ("throw", "rpm=500"): 1}


def test_replayed_tilts_leave_a_steel_drop_its_measurement_error_only():
    # six steel drops whose rebounds scatter 24 mm with their tilts (a quick DEM lab's)
    lab = LabSummary.from_frame(pd.DataFrame([
        {"test": "bounce", "observable": "H1_mm",
         "condition": "release_height_mm=350;surface=steel", "mean": 80.3, "std": 23.9,
         "n": 6, "u_instr": 0.02}]))
    bounds = {"stalk_steel_cr": (0.30, 0.95)}
    blind = plan_for_lab(lab, bounds)
    replay = plan_for_lab(lab, bounds, replayed_tilts=True)
    sd_b = {o.name: o.sd for o in blind.observables if o.in_lab}
    sd_r = {o.name: o.sd for o in replay.observables if o.in_lab}
    name = "bounce[release_height_mm=350;surface=steel] H1_mm"
    assert sd_b[name] == pytest.approx(23.9 / math.sqrt(6), rel=1e-3)
    # instrument + the tilt's 0.5 deg error (3.4 mm per drop) over six drops; the DEM is
    # deterministic on steel at a given tilt (the table's noise 0)
    assert sd_r[name] == pytest.approx(math.sqrt(0.02 ** 2 + 3.4 ** 2 / 6), rel=1e-6)
    assert "stalk_steel_cr" in replay.pinned_lab and "stalk_steel_cr" not in blind.pinned_lab


def test_the_quick_lab_cannot_pin_all_six_however_many_simulations():
    from pipelines.campaign.config import default_campaign_path, load_campaign
    from pipelines.campaign.plan import trials_to_pin
    bounds = load_campaign(default_campaign_path(), quick=True).bounds()
    # a 95 % interval no wider than 0.15 (sd 0.038): the one pile's pile-to-pile scatter
    # (2.6 deg against 39 deg per unit of stalk-stalk rolling friction, 37 of its static
    # friction) leaves those two parameters' sd above it at any number of virtual trials
    r = trials_to_pin(bounds, QUICK_LAB, target_sd=0.15 / 3.92, max_sims=300)
    assert not r["reached"]
    assert max(r["sd"], key=r["sd"].get) in ("stalk_stalk_crf", "stalk_stalk_csf")
    assert r["sd"]["stalk_stalk_crf"] > 0.15 / 3.92
    assert r["sd"]["stalk_stalk_csf"] > 0.15 / 3.92
    # four piles in the lab: reachable, and most of the virtual trials go to the stalk row
    # and the pile (a lower bound: a surrogate needs more)
    r4 = trials_to_pin(bounds, {**QUICK_LAB, ("pile", ""): 4}, target_sd=0.15 / 3.92,
                       max_sims=300)
    assert r4["reached"] and r4["total"] <= 100
    assert r4["sims"][("pile", "")] + r4["sims"][
        ("bounce", "surface=stalk;release_height_mm=350")] >= 0.8 * r4["total"]
    # within 0.03 at 95 % (sd 0.0153): not even twenty times the quick lab's trials suffice
    # within 400 virtual trials
    r20 = trials_to_pin(bounds, {k: 20 * v for k, v in QUICK_LAB.items()}, max_sims=400)
    assert not r20["reached"] and r20["total"] == 400


def test_trial_scatter_is_the_tables_run_to_run_scatter():
    from pipelines.campaign.plan import trial_scatter
    assert trial_scatter("pile", "angle_deg", {}) == pytest.approx(2.6)
    stalk = {"surface": "stalk", "release_height_mm": 350}
    # 16 drops at one tilt (bench/sensitivity_prior.py: where the stalk lands on the crest)
    assert trial_scatter("bounce", "H1_mm", stalk) == pytest.approx(23.756, abs=1e-3)
    # scaled with the release height like the sensitivities; none where the table has none
    assert trial_scatter("bounce", "H1_mm", dict(stalk, release_height_mm=700)) == \
        pytest.approx(2 * 23.756, abs=1e-3)
    assert trial_scatter("bounce", "H2_mm", stalk) == 0.0


def test_the_quick_dem_lab_carries_enough_to_pin_all_six_to_an_interval_of_015():
    # kg synth --from-dem --quick's trial counts (pipelines.render_lab.from_dem): with six
    # piles the linearised posterior reaches a 95 % interval of 0.15 for every parameter in
    # tens of virtual trials (a lower bound); the one-pile lab could not at any number
    from pipelines.campaign.config import default_campaign_path, load_campaign
    from pipelines.campaign.plan import trials_to_pin
    from pipelines.render_lab import from_dem as FD
    bounds = load_campaign(default_campaign_path(), quick=True).bounds()
    lab = {("slope", "orientation=transverse"): FD.QUICK_SLOPE_TRIALS,
           ("bounce", "surface=steel;release_height_mm=350"): FD.QUICK_BOUNCE_TRIALS["steel"],
           ("bounce", "surface=stalk;release_height_mm=350"): FD.QUICK_BOUNCE_TRIALS["stalk"],
           ("pile", ""): FD.QUICK_PILE_TRIALS, ("throw", "rpm=500"): 8}
    r = trials_to_pin(bounds, lab, target_sd=0.15 / 3.92, max_sims=300)
    assert r["reached"] and r["total"] <= 40
    # within 0.03 at 95 % (sd 0.0153) stays out of reach: the six piles' own scatter leaves
    # stalk-stalk rolling friction at sd ~0.031 however many virtual trials
    r2 = trials_to_pin(bounds, lab, max_sims=300)
    assert not r2["reached"]
    assert 0.025 < r2["sd"]["stalk_stalk_crf"] < 0.035


def _quick_lab_trials():
    from pipelines.render_lab import from_dem as FD
    return {("slope", "orientation=transverse"): FD.QUICK_SLOPE_TRIALS,
            ("bounce", "surface=steel;release_height_mm=350"): FD.QUICK_BOUNCE_TRIALS["steel"],
            ("bounce", "surface=stalk;release_height_mm=350"): FD.QUICK_BOUNCE_TRIALS["stalk"],
            ("pile", ""): FD.QUICK_PILE_TRIALS, ("throw", "rpm=500"): 8}


def test_pinning_report_says_which_observable_pins_which_parameter_and_what_stays_open():
    from pipelines.campaign.config import load_campaign
    from pipelines.campaign.plan import pinning_report
    bounds = load_campaign("joint", quick=True).bounds()
    rep = pinning_report(bounds, _quick_lab_trials(), budgets=(100, 400))
    r100 = rep[rep.budget == 100].set_index("parameter")
    r400 = rep[rep.budget == 400].set_index("parameter")
    # the slope's angle pins stalk-steel static friction, the steel drops' H1 the restitution
    assert r100.loc["stalk_steel_csf", "pinned_most_by"].startswith("slope")
    assert "surface=steel" in r100.loc["stalk_steel_cr", "pinned_most_by"]
    assert r100.loc["stalk_steel_cr", "pinned_most_by"].endswith("H1_mm")
    # stalk-steel rolling friction: the steel drops' spin (5010 deg/s per unit) above all
    assert r100.loc["stalk_steel_crf", "pinned_most_by"].endswith("surface=steel;"
                                                                  "release_height_mm=350] "
                                                                  "rebound_spin_deg_s")
    # stalk-stalk rolling friction: the pile's angle, and the six piles' scatter leaves it
    # above a 95 % half-width of 0.03 at 100 and at 400 virtual trials (sd ~0.03)
    assert r100.loc["stalk_stalk_crf", "pinned_most_by"] == "pile angle_deg"
    for r in (r100, r400):
        assert not r.loc["stalk_stalk_crf", "pinned_halfwidth"]
        assert 0.028 < r.loc["stalk_stalk_crf", "sd"] < 0.036
        assert r["interval_ok"].all()          # every 95 % interval could be <= 0.15 wide
    # more trials help, but less and less: the lab's own trials bound the sd
    assert (r400["sd"] <= r100["sd"] + 1e-12).all()
    assert r400.loc["stalk_stalk_crf", "sd"] > 0.9 * r100.loc["stalk_stalk_crf", "sd"]
    # and the probability of landing within 0.03 follows the sd
    assert r100.loc["stalk_steel_csf", "p_within"] > 0.999
    assert 0.55 < r100.loc["stalk_stalk_crf", "p_within"] < 0.75


def test_the_rolling_onset_bench_pins_both_rolling_frictions():
    # the DEM's measured rows (bench/sensitivity_prior.py --tests roll): the onset moves
    # 25.97 deg per unit of stalk-steel rolling friction on steel, 13.23 per unit of
    # stalk-stalk on the rails, not the smooth cylinder's k cos^2(theta) (roll_onset_rows)
    from pipelines.campaign.config import load_campaign
    from pipelines.campaign.plan import pinning_report, roll_onset_rows, sensitivity_table
    from pipelines.render_lab import from_dem as FD
    bounds = load_campaign("joint", quick=True).bounds()
    tab = sensitivity_table()
    roll = tab[tab.test == "roll"].set_index(["condition", "parameter"])["per_unit"]
    assert roll["surface=steel", "stalk_steel_crf"] == pytest.approx(25.97, abs=0.01)
    assert roll["surface=stalk", "stalk_stalk_crf"] == pytest.approx(13.23, abs=0.01)
    assert abs(roll["surface=steel", "stalk_steel_csf"]) < 0.01
    # the analytic cylinder's rows stay available, labelled so
    rows = roll_onset_rows(bounds, at={"stalk_steel_crf": 0.15, "stalk_stalk_crf": 0.07})
    g = rows[rows.per_unit != 0].set_index("parameter")["per_unit"]
    assert g["stalk_steel_crf"] == pytest.approx(math.degrees(1 / (1 + 0.15 ** 2)))
    assert rows["source"].str.startswith("analytic").all()
    lab = {**_quick_lab_trials(), ("roll", "surface=steel"): FD.QUICK_ROLL_TRIALS["steel"],
           ("roll", "surface=stalk"): FD.QUICK_ROLL_TRIALS["stalk"]}
    r = pinning_report(bounds, lab, budgets=(100,)).set_index("parameter")
    for p, bench in (("stalk_steel_crf", "roll[surface=steel]"),
                     ("stalk_stalk_crf", "roll[surface=stalk]")):
        assert r.loc[p, "pinned_halfwidth"] and r.loc[p, "pinned_most_by"].startswith(bench)
    assert r.loc["stalk_steel_crf", "sd"] < 0.002
    assert 0.010 < r.loc["stalk_stalk_crf", "sd"] < 0.0153
    # the stalk row's restitution is pinned by its drops (their H1 with their horizontal
    # speed, correlated from drop to drop); the stalk-stalk static friction stays open
    assert r.loc["stalk_stalk_cr", "pinned_halfwidth"]
    assert r.loc["stalk_stalk_cr", "pinned_most_by"].startswith("bounce[surface=stalk")
    assert not r.loc["stalk_stalk_csf", "pinned_halfwidth"]


def _quick_lab_with_roll():
    from pipelines.render_lab import from_dem as FD
    return {**_quick_lab_trials(), ("roll", "surface=steel"): FD.QUICK_ROLL_TRIALS["steel"],
            ("roll", "surface=stalk"): FD.QUICK_ROLL_TRIALS["stalk"]}


def test_the_stalk_rows_correlated_observables_pin_its_restitution(monkeypatch):
    # bench/sensitivity_prior.py, 16 stalk-row drops at one tilt and the start values: where
    # the stalk lands on the crest moves H1 and the rebound's horizontal speed together
    # (rho 0.68) and H1 against the spin (-0.47); the speed then says how much of a mean
    # H1 is its drops' aim, and the restitution is pinned at 100 virtual trials. Compared as
    # independent values the same observables leave it at sd 0.025
    import pipelines.campaign.plan as P
    from pipelines.campaign.config import load_campaign
    corr = P.noise_correlation()[("bounce", "surface=stalk;release_height_mm=350")]
    assert corr[("H1_mm", "rebound_vx_mps")] == pytest.approx(0.684, abs=1e-3)
    assert corr[("rebound_vx_mps", "H1_mm")] == corr[("H1_mm", "rebound_vx_mps")]
    assert P.trial_correlation("bounce", "H1_mm", "rebound_spin_deg_s",
                               {"surface": "stalk", "release_height_mm": 350}) == \
        pytest.approx(-0.474, abs=1e-3)
    assert P.trial_correlation("bounce", "H1_mm", "rebound_vx_mps", {"surface": "steel"}) == 0
    bounds = load_campaign("joint", quick=True).bounds()
    r = P.pinning_report(bounds, _quick_lab_with_roll(), budgets=(100, 400)).set_index(
        ["budget", "parameter"])
    assert r.loc[(100, "stalk_stalk_cr"), "sd"] < 0.03 / 1.96
    # the stalk-stalk static friction: the six piles' funnel time above all, their own
    # scatter the limit (sd 0.017 at 400 virtual trials)
    assert r.loc[(100, "stalk_stalk_csf"), "pinned_most_by"] == "pile funnel_empty_s"
    assert 0.0153 < r.loc[(400, "stalk_stalk_csf"), "sd"] < 0.018
    monkeypatch.setattr(P, "noise_correlation", lambda: {})
    ri = P.pinning_report(bounds, _quick_lab_with_roll(), budgets=(100,)).set_index(
        "parameter")
    assert ri.loc["stalk_stalk_cr", "sd"] > 0.022
    # twelve piles in the lab would pin every parameter at 100 virtual trials (ten: 0.0154)
    monkeypatch.undo()
    r10 = P.pinning_report(bounds, {**_quick_lab_with_roll(), ("pile", ""): 12},
                           budgets=(100,)).set_index("parameter")
    assert r10["pinned_halfwidth"].all()


def test_kg_calibrate_prints_which_observable_pins_which_parameter_before_any_run():
    from pipelines.campaign.config import load_campaign
    from pipelines.campaign.plan import lab_trial_counts, pinning_lines, pinning_report
    rows = [("slope", "angle_deg", "", 29.3, 0.15, 3),
            ("bounce", "H1_mm", "release_height_mm=350;surface=steel", 48.7, 24.0, 12),
            ("bounce", "rebound_spin_deg_s", "release_height_mm=350;surface=steel", 3689, 1409, 12),
            ("bounce", "H1_mm", "release_height_mm=350;surface=stalk", 84.0, 49.4, 40),
            ("pile", "angle_deg", "", 30.0, 2.8, 6), ("pile", "funnel_empty_s", "", 0.82, 0.1, 6)]
    lab = LabSummary.coerce(pd.DataFrame(rows, columns=["test", "observable", "condition",
                                                        "mean", "std", "n"]))
    trials = lab_trial_counts(lab)
    assert trials[("pile", "")] == 6
    assert trials[("bounce", "surface=stalk;release_height_mm=350")] == 40
    rep = pinning_report(load_campaign("joint", quick=True).bounds(), trials, budgets=(100,))
    lines = pinning_lines(rep)
    assert lines[0].startswith("at 100 virtual trials: stalk_steel_csf sd 0.00")
    assert "stalk_stalk_crf sd 0.03" in lines[0] and "(pile angle_deg)" in lines[0]
    assert "out of reach at 100" in lines[1] and "stalk_stalk_crf" in lines[1]
