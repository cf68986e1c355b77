"""The quick stacking step's confirmation by replicates and its correction step
(pipelines.campaign.stacking): replicate seeds at the calibrated set, mean with a t interval
against the lab, and a Gauss-Newton step when the design seed's surface sits off the level of
other fillings (the DEM's case: one filling's piles are steeper than the average)."""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
import pytest

from pipelines.campaign import run_campaign
from pipelines.campaign.stacking import difference_ci, newton_step, replicate_ci

from .test_stacking_dem import TRUTH, _campaign


def test_replicate_interval_is_students_t():
    # 1, 2, 3, 4: mean 2.5, sd 1.2910; t(0.975, 3) = 3.1824 -> half-width 2.0543
    m, sd, n, lo, hi = replicate_ci([1.0, 2.0, 3.0, 4.0, math.nan])
    assert (m, n) == (2.5, 4) and sd == pytest.approx(1.29099, abs=1e-5)
    assert (lo, hi) == pytest.approx((2.5 - 2.05426, 2.5 + 2.05426), abs=1e-4)
    # no lab uncertainty: the difference's interval is the replicates' own, shifted
    d, dlo, dhi = difference_ci(m, sd, n, 2.0, 0.0)
    assert d == 0.5 and (dlo, dhi) == pytest.approx((lo - 2.0, hi - 2.0), abs=1e-9)
    # a lab u much larger than the replicates' standard error: about +-1.96 u
    d, dlo, dhi = difference_ci(2.5, 0.01, 4, 2.0, 1.0)
    assert dhi - d == pytest.approx(1.96, abs=0.01)


def test_newton_step_cancels_a_linear_misfit_with_the_smallest_move():
    J = np.array([[2.0, 1.0, 0.0]])          # f = 2 z1 + z2 (+ nothing from z3)
    z = newton_step(J, np.array([1.0]), np.zeros(3))      # f is 1 too high
    assert z == pytest.approx([-0.4, -0.2, 0.0])            # min-norm: along the gradient
    assert 2 * z[0] + z[1] == pytest.approx(-1.0)
    assert newton_step(J, np.array([10.0]), np.zeros(3)).min() >= -1.0   # the box


def _angle(p, seed):
    # the design seed (1) is a steep filling: 2 deg above the others' level
    off = 2.0 if seed == 1 else 0.15 * math.sin(3.7 * seed + 1.0)
    return (20.0 + 30.0 * (p["stalk_stalk_csf"] - 0.393) + 42.0 * (p["stalk_stalk_crf"] - 0.072)
            + 0.5 * (p["stalk_steel_crf"] - 0.144) + off)


class SteepSeedPile:
    version = "steep-seed-pile-1"
    effects = ()

    def __call__(self, spec):
        a = _angle(spec.params, spec.seed)
        return {"angle_deg": a, "angle_left_deg": a, "angle_right_deg": a,
                "angle_views_mean_deg": a,
                "funnel_empty_s": 0.4 + 0.3 * spec.params["stalk_stalk_csf"],
                "height_ratio": 0.3 + 0.5 * spec.params["stalk_stalk_crf"]}


def test_a_design_seed_off_the_level_is_corrected_and_reconfirmed(tmp_path):
    lab_angle = _angle(TRUTH, 0)
    lab = pd.DataFrame([{"test": "pile", "observable": "angle_deg", "condition": "",
                         "mean": lab_angle, "std": 0.3, "n": 16}])
    res = run_campaign(lab, SteepSeedPile(), _campaign(), out_dir=tmp_path, quick=True,
                       workers=0, progress=False)
    rounds = res.tables["1_stacking_confirm_rounds"]
    # first round: the surface of the steep filling put the set 2 deg too low on the others
    assert rounds.iloc[0]["difference"] == pytest.approx(-2.0, abs=0.3)
    assert not rounds.iloc[0]["within_tolerance"]
    # one Gauss-Newton step, then fresh seeds there, lands on the lab's angle
    cal = rounds[rounds["calibrated_set"]].iloc[0]
    runs = res.tables["1_stacking_confirm_runs"]
    assert not set(runs[runs["round"] == 0]["seed"]) & set(runs[runs["round"] == 1]["seed"])
    assert int(cal["round"]) == 1 and abs(cal["difference"]) <= 0.5 and cal["n_failed"] == 0
    assert cal["difference_ci95_low"] < cal["difference"] < cal["difference_ci95_high"]
    p = {f: res.parameters[f].value for f in TRUTH}
    assert abs(_angle(p, 3) - lab_angle) < 0.5        # the reported set is the corrected one
    conf = res.tables["1_stacking_confirm"].iloc[0]
    # the reported value pools both rounds (8 replicates), the first moved by the surface
    assert conf["sim_mean"] == pytest.approx(cal["pooled_mean"]) and conf["n_sim"] == 8
    assert conf["last_round_mean"] == pytest.approx(cal["sim_mean"])
    # the stand-in is linear with +-0.15 deg seed offsets: the pooled level is its angle at the
    # reported set to those offsets
    true_at = _angle(p, 3) - 0.15 * math.sin(3.7 * 3 + 1.0)
    assert cal["pooled_mean"] == pytest.approx(true_at, abs=0.15)
    assert cal["pooled_ci95_low"] <= true_at <= cal["pooled_ci95_high"]
    w = [x for x in res.warnings if "(confirmation)" in x]
    assert len(w) == 1 and "after 1 correction step" in w[0] and "within 0.5 deg" in w[0]


class JammingSeedPile(SteepSeedPile):
    version = "jamming-seed-pile-1"

    def __call__(self, spec):
        if spec.seed == 8:
            raise RuntimeError("pile run: the funnel jammed (134 of 200 stalks left in it)")
        return super().__call__(spec)


def test_a_failed_replicate_is_counted_and_said(tmp_path):
    lab = pd.DataFrame([{"test": "pile", "observable": "angle_deg", "condition": "",
                         "mean": _angle(TRUTH, 0), "std": 0.3, "n": 16}])
    res = run_campaign(lab, JammingSeedPile(), _campaign(), out_dir=tmp_path, quick=True,
                       workers=0, progress=False)
    cal = res.tables["1_stacking_confirm_rounds"].iloc[-1]
    # seed 8 is in the second round (round 0 runs seeds 3-6 and misses by 2 deg)
    assert int(cal["round"]) == 1 and cal["n_sim"] == 3 and cal["n_failed"] == 1
    w = [x for x in res.warnings if "(confirmation)" in x]
    assert "3 runs on fresh seeds (1 more failed: jammed funnel" in w[0]


def test_pooled_level_moves_each_round_by_the_surface():
    from pipelines.campaign.stacking import _surface, pooled_level
    # an exact linear surface y = 20 + 3 z1 - 1 z2 (+ a tiny wobble so that it has a covariance)
    Z = np.array([[-1, -1, 0], [1, -1, 0], [-1, 1, 0], [1, 1, 0], [0, 0, -1], [0, 0, 1],
                  [0.5, -0.5, 0.5], [-0.5, 0.5, -0.5]], float)
    wob = 1e-3 * np.array([1, -1, -1, 1, 1, -1, 0.5, -0.5])
    fit = _surface(Z, 20 + 3 * Z[:, 0] - Z[:, 1] + wob)
    # round 0 at z=0: 21, 22, 23; round 1 at z1 = 0.5: 22.5 + (1, 2, 3) - 2 = 21.5 .. 23.5
    Zr = np.array([[0, 0, 0]] * 3 + [[0.5, 0, 0]] * 3, float)
    y = np.array([21, 22, 23, 21.5, 22.5, 23.5])
    pl = pooled_level(fit, Zr, y, np.array([0, 0, 0, 1, 1, 1]), np.array([0.5, 0, 0]))
    # round 0 moved by +1.5: 22.5, 23.5, 24.5; with round 1: mean 23.0; within-round sd 1
    assert pl["mean"] == pytest.approx(23.0, abs=1e-3) and pl["n"] == 6 and pl["n_rounds"] == 2
    assert pl["u"] == pytest.approx(1 / math.sqrt(6), rel=1e-3)      # surface part ~1e-7
    from scipy import stats
    assert pl["hi"] - pl["mean"] == pytest.approx(stats.t.ppf(0.975, 4) / math.sqrt(6), rel=2e-3)
    # the rounds' moved means (23.5, 22.5) sit 0.5 off the fit each, against a within-round
    # sd of 1: chi-square 3 (0.5^2 + 0.5^2) / 1 on 1 degree of freedom
    assert pl["p_rounds"] == pytest.approx(stats.chi2.sf(1.5, 1), rel=1e-3)
    # a loose prior (a design 100 x noisier: slope 3 +- ~50): the rounds' own slope wins
    # (means 22 and 22.5 half a coded unit apart: +1), and the level at z1 is round 1's mean
    noisy = _surface(Z, 20 + 3 * Z[:, 0] - Z[:, 1] + 1e5 * wob)
    pl2 = pooled_level(noisy, Zr, y, np.array([0, 0, 0, 1, 1, 1]), np.array([0.5, 0, 0]))
    assert pl2["mean"] == pytest.approx(22.5, abs=0.02)
    assert pl2["grad"][0] == pytest.approx(1.0, abs=0.05)


def test_pooled_interval_covers_the_true_mean_95_percent_of_the_time():
    """The pooled interval is valid although the second round's set is chosen from the first
    round's data (Monte Carlo over 2000 campaigns: coverage 0.95 within 3 binomial sd)."""
    from pipelines.campaign.stacking import _linear_surface, pooled_level
    rng = np.random.default_rng(8)
    truth = lambda z: 25.0 + 6.0 * z[..., 0] + 2.0 * z[..., 1]        # noqa: E731
    Zd = np.vstack([2 * rng.random((8, 3)) - 1, np.zeros((2, 3))])
    lab, sd, n = 26.0, 2.0, 8
    hits, inside = 0, 0
    for _ in range(2000):
        # the design on one filling: its level is off by a shared offset (one seed)
        fit = _linear_surface(Zd, truth(Zd) + rng.normal(0, 1.5) + rng.normal(0, 0.5, len(Zd)))
        b = np.asarray(fit[0].params)
        z0 = np.clip(np.array([(lab - b[0]) / b[1], 0, 0]), -1, 1)
        y0 = truth(z0) + rng.normal(0, sd, n)
        z1 = np.clip(z0 - np.array([(y0.mean() - lab) / b[1], 0, 0]), -1, 1)
        y1 = truth(z1) + rng.normal(0, sd, n)
        pl = pooled_level(fit, np.vstack([[z0] * n, [z1] * n]), np.r_[y0, y1],
                          np.r_[[0] * n, [1] * n], z1)
        hits += pl["lo"] <= truth(z1) <= pl["hi"]
        inside += abs(pl["mean"] - truth(z1)) < 0.5
    assert abs(hits / 2000 - 0.95) < 3 * math.sqrt(0.95 * 0.05 / 2000)
    assert inside / 2000 > 0.6        # 16 replicates of sd 2: se 0.5


class NoisyPile(SteepSeedPile):
    """The linear stand-in with a pile-to-pile scatter of 1.5 deg (normal, by seed)."""
    version = "noisy-pile-1"

    def __call__(self, spec):
        out = super().__call__(spec)
        e = float(np.random.default_rng(1000 + spec.seed).normal(0.0, 1.5))
        return {k: (v + e if "angle" in k else v) for k, v in out.items()}


def _noise_free(p):
    return _angle(p, 3) - 0.15 * math.sin(3.7 * 3 + 1.0)


def test_confirmation_until_shown_reproduces_the_angle_within_half_a_degree(tmp_path):
    lab_angle = _noise_free(TRUTH)
    lab = pd.DataFrame([{"test": "pile", "observable": "angle_deg", "condition": "",
                         "mean": lab_angle, "std": 3.0, "n": 5}])
    camp = _campaign()
    st = camp["steps"][0]
    st["quick"] = {**st["quick"], "confirm_seeds": 24, "refine_rounds": 4,
                   "confirm_until": "shown"}
    res = run_campaign(lab, NoisyPile(), camp, out_dir=tmp_path, quick=True, workers=0,
                       progress=False)
    rounds = res.tables["1_stacking_confirm_rounds"]
    cal = rounds[rounds["calibrated_set"]].iloc[0]
    assert bool(cal["shown_within_tolerance"]) and int(cal["round"]) == len(rounds) - 1
    assert lab_angle - 0.5 <= cal["pooled_ci95_low"] and cal["pooled_ci95_high"] <= lab_angle + 0.5
    # ground truth: the stand-in's noise-free angle at the reported set is inside the pooled
    # interval, hence within 0.5 deg of the lab's
    p = {f: res.parameters[f].value for f in TRUTH}
    assert cal["pooled_ci95_low"] <= _noise_free(p) <= cal["pooled_ci95_high"]
    w = [x for x in res.warnings if "(confirmation)" in x][0]
    assert "is reproduced within 0.5 deg, the whole interval inside" in w
    # the lab's own u (3 / sqrt(5)) is far wider: consistent, and said separately
    assert bool(cal["consistent_with_lab"]) and "consistent with zero" in w


def test_four_replicates_say_how_many_would_show_it(tmp_path):
    lab_angle = _noise_free(TRUTH)
    lab = pd.DataFrame([{"test": "pile", "observable": "angle_deg", "condition": "",
                         "mean": lab_angle, "std": 3.0, "n": 5}])
    res = run_campaign(lab, NoisyPile(), _campaign(), out_dir=tmp_path, quick=True, workers=0,
                       progress=False)
    cal = res.tables["1_stacking_confirm_rounds"].iloc[-1]
    assert not bool(cal["shown_within_tolerance"])
    w = [x for x in res.warnings if "(confirmation)" in x][0]
    if cal["within_tolerance"]:
        # (1.96 sd / 0.5)^2 replicates at a mean on the lab's value: 1.96 sd / sqrt(N) = 0.5
        need = (1.96 * cal["pooled_u"] * math.sqrt(cal["pooled_n"]) / 0.5) ** 2
        assert f"about {math.ceil(need)} replicates in all would, more while it is off" in w
        assert "--confirm-until shown" in w
        assert cal["replicates_to_show_tol"] == math.ceil(need)
    else:
        assert "NOT reproduced within 0.5 deg" in w


def test_a_one_pile_lab_gets_the_pile_to_pile_scatter_in_its_comparison(tmp_path):
    # 16 photos of one pile (runs.csv pile_id): photo sd 4 -> u 1.0, no pile-to-pile part
    lab = pd.DataFrame([{"test": "pile", "observable": "angle_deg", "condition": "",
                         "mean": _noise_free(TRUTH), "std": 4.0, "n": 16, "n_piles": 1}])
    res = run_campaign(lab, NoisyPile(), _campaign(), out_dir=tmp_path, quick=True, workers=0,
                       progress=False)
    cal = res.tables["1_stacking_confirm_rounds"].iloc[-1]
    assert cal["lab_u"] == pytest.approx(1.0) and cal["lab_piles"] == 1
    assert cal["lab_u_compared"] == pytest.approx(math.hypot(1.0, cal["sim_std"]))
    w = [x for x in res.warnings if "(confirmation)" in x][0]
    assert "its 16 photos show one pile" in w
    # ... and the reproduction itself is judged against the lab's value, not its u
    assert cal["shown_within_tolerance"] == bool(
        _noise_free(TRUTH) - 0.5 <= cal["pooled_ci95_low"]
        and cal["pooled_ci95_high"] <= _noise_free(TRUTH) + 0.5)
