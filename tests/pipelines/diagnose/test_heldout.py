"""kg diagnose on held-out labs from a renderer independent of the effect library.

``pipelines.heldout`` has its own physics (Ganser's Reynolds-dependent drag, an exponential
Gaussian jet, Thornton's restitution, a Sawicki-Hubbard-Stronge Magnus lift), its own
integrator and a filmed lab's errors (tumbling centroids, lines placed by hand, repeat
scatter); the diagnosis sees only the measurement tables and the calibrated parameters.
"""

import numpy as np
import pytest

from kgsim.experiments import Params
from pipelines.diagnosis import run_diagnosis
from pipelines.heldout import SETUPS, SetUp, heldout_lab, thornton_e, ganser_cd

# a small set-up for the many-seed check (six throws: seconds per folder)
SMALL = SetUp(rpms=(400, 550, 700), throws_per_rpm=2)


@pytest.fixture(scope="module")
def diagnosed():
    cache = {}

    def get(effect, setup="a", seed=0, tests=("throw",)):
        key = (effect, setup, seed, tests)
        if key not in cache:
            table, traj, _ = heldout_lab(effect, setup, seed, tests)
            cache[key] = run_diagnosis(table, traj, Params())[0]
        return cache[key]
    return get


def test_renderer_formulas():
    # Ganser (1993): C_d of a sphere (phi = 1) near the Newton regime's 0.43 at Re = 1e4
    assert ganser_cd(1e4, 1.0) == pytest.approx(0.43, abs=0.05)
    # Thornton (1997): e = 1 at the yield speed, falling as v^(-1/4) far above it
    assert thornton_e(0.05, 0.05) == 1.0
    r = thornton_e(40.0, 0.05) / thornton_e(2.5, 0.05)
    assert r == pytest.approx((40.0 / 2.5) ** -0.25, rel=0.05)


def test_quick_distance_is_the_vision_distance():
    from kgsim.experiments.throw import distance_from_points
    from pipelines.models import quick_distance
    rng = np.random.default_rng(2)
    for k in range(5):
        t = np.linspace(0, 0.45, 55)
        x = (2200 + 200 * k) * t
        y = 550 * t - 4905 * t * t + rng.normal(0, 0.5, t.size)
        assert quick_distance(x, y, 300.0) == distance_from_points(x, y, None, 300.0).distance_mm


@pytest.mark.parametrize("effect, physics", [("drag", "drag"), ("jet", "jet")])
def test_hidden_effect_in_the_library_is_found(diagnosed, effect, physics):
    d = diagnosed(effect)
    assert d.status == "found" and d.summary.startswith("Missing effect:")
    best = d.ranked[0]
    assert best["physics"] == physics
    assert best["explains"] or best["explains_with_mismatch"]
    assert best["delta_bic"] < -10
    # the misfit beyond the noise (the fitted discrepancy) falls by at least 70 %
    assert best["misfit_removed_frac"] >= 0.7
    # every candidate of another physics explains less
    assert all(r["delta_bic"] > best["delta_bic"] or not r["explains"]
               for r in d.ranked[1:] if r["physics"] != physics)


def test_jet_family_says_the_shape_differs(diagnosed):
    d = diagnosed("jet")
    fam = next(r for r in d.ranked if r["effect"] == "outlet_jet")
    # made with a jet whose speed halves 0.21 m from the outlet (exp(-s / 0.3)); the library's
    # plane jet halves at 0.73 m
    assert "decaying faster than the library's jet" in fam["shape"]
    assert fam["parameters"]["L"] < 0.5


def test_noise_free_observables_and_true_launch_states():
    """The renderer's noise-free observables (nf_*) and true launch states are in the lab's
    frame: the measured values scatter about them within their u, and a drag-free replay from
    the true launch states reproduces them on a lab with nothing missing (what the model
    error against the truth is measured from)."""
    from pipelines.heldout import N_LAUNCH_FRAMES, own_launch_error, true_launch_error
    from pipelines.models import N_LAUNCH_POINTS, lab_model

    # the launch frames the model's own launch state is read from are the lab's
    assert N_LAUNCH_FRAMES == N_LAUNCH_POINTS

    for su in "abc":
        table, traj, truth = heldout_lab(None, su, 5)
        obs, model = lab_model((table, traj), Params())
        tr = truth.set_index("run_id")
        rid = obs["condition"].str.split("run=").str[1]
        nf = np.array([tr.at[r, "nf_" + q] for r, q in zip(rid, obs["quantity"])])
        z = (obs["mean"].to_numpy(float) - nf) / obs["u"].to_numpy(float)
        assert 0.2 < np.sqrt(np.mean(z ** 2)) < 1.2
        keys = obs[["test", "condition", "quantity"]]
        # 0.06-0.1 % left on the heights: the folder's scale error scales the lab's g
        assert true_launch_error(model, keys, truth) < 1.5e-3
        t_keys = keys[keys["quantity"].str.startswith("t_at")]
        assert true_launch_error(model, t_keys, truth) < 1e-5
        # the launch state the drag-free model reads from the noise-free launch frames is
        # the true one: the same error
        assert own_launch_error(model, keys, truth) < 1.5e-3
        assert own_launch_error(model, t_keys, truth) < 1e-5
    # and it can fail: drag the model does not have leaves percents
    table, traj, truth = heldout_lab("drag", "a", 5)
    obs, model = lab_model((table, traj), Params())
    assert true_launch_error(model, obs[["test", "condition", "quantity"]], truth) > 0.01
    assert own_launch_error(model, obs[["test", "condition", "quantity"]], truth) > 0.01


def test_jet_model_error_against_the_truth_falls(diagnosed):
    # the Done-when measure (docs/diagnosis.md): each throw replayed from its true launch
    # state, before (the re-fitted baseline) and after the best candidate, against the
    # noise-free observables, over the baseline's failing observables
    from pipelines.effects_library import fixed_params
    from pipelines.heldout import true_launch_error, truth_error
    from pipelines.models import lab_model

    d = diagnosed("jet")
    table, traj, truth = heldout_lab("jet", "a", 0)
    model = lab_model((table, traj), Params(), fixed_effect_params=fixed_params())[1]
    best = d.ranked[0]
    before = true_launch_error(model, d.error_keys, truth, None, None, d.baseline["params"])
    after = true_launch_error(model, d.error_keys, truth, best["effect"], best["parameters"],
                              best["refitted_baseline"])
    assert before > 0.05 and after < 0.1 * before
    # the launch-adjusted prediction against the same truth: the launch states fitted to the
    # noisy data carry part of the noise into it (about half the error left here)
    tb = truth_error(d.adjusted[None], d.error_keys, truth)
    ta = truth_error(d.adjusted[best["effect"]], d.error_keys, truth)
    assert tb > 0.003 and ta < 0.7 * tb


def test_effect_outside_the_library_is_not_forced(diagnosed):
    d = diagnosed("lift")
    assert d.status == "none_explains" and d.missing_effect is None
    assert d.verdict.startswith("No candidate in the library explains the residual")
    assert not any(r["explains"] for r in d.ranked)
    # the residual is described: the group, the variable and a size
    c = d.baseline["error_model"]["check"]
    assert c["statement"] and "t = " in c["statement"]


def test_nothing_missing_on_many_seeds():
    """Drag-free ballistic throws over 20 seeds and three camera set-ups."""
    statuses = []
    for seed in range(20):
        su = SetUp(**{**SMALL.__dict__, **{k: getattr(SETUPS["abc"[seed % 3]], k) for k in
                                           ("fps", "mm_per_px", "drop_mm", "eta",
                                            "angle_deg", "px_sigma", "wobble_px")}})
        table, traj, _ = heldout_lab(None, su, 100 + seed)
        d = run_diagnosis(table, traj, Params())[0]
        statuses.append(d.status)
    assert statuses.count("nothing_missing") >= 19, statuses


# three heights, two drops each: each candidate's fit runs the DEM impact at every height
BOUNCES = SetUp(heights=(150, 350, 550), bounces_per_height=2)


def test_velocity_dependent_restitution_is_found():
    table, traj, _ = heldout_lab("restitution", BOUNCES, 7, ("bounce",))
    d = run_diagnosis(table, traj, Params())[0]
    assert d.status == "found"
    best = d.ranked[0]
    assert best["physics"] == "restitution" and best["explains"]
    assert best["misfit_removed_frac"] >= 0.7 and best["error_removed_frac"] >= 0.7
    # made with Thornton's e, which falls as v^-0.25 over these 1.7-3.3 m/s impacts; the
    # family's exponent, fitted with the restitution re-tuned from three noisy means (about
    # 0.16 here), is of that sign and order
    assert 0.05 < best["parameters"]["a"] < 0.4
    assert "falling with impact speed" in best["shape"]


def test_constant_restitution_is_nothing_missing():
    table, traj, _ = heldout_lab(None, BOUNCES, 7, ("bounce",))
    d = run_diagnosis(table, traj, Params())[0]
    assert d.status == "nothing_missing" and d.ranked == []
    # the bounce e's u is the pooled repeat scatter (1.2 % of e), not the vision's 0.0015
    g = d.baseline["error_model"]["groups"][0]
    assert g["group"] == "bounce:e" and g["measured_u"] > 0.004


def test_a_candidate_with_strong_evidence_on_a_lift_is_not_found(diagnosed):
    # a Magnus lift of gain 8 (set-up a, seed 900), outside the library: the jet family
    # earns very strong evidence (delta BIC -23) by taking a sliver of it (3 % of the misfit
    # beyond the noise, its shape on the edges of its ranges) and leaves a discrepancy the data
    # support (likelihood ratio ~2000 against the chi2 quantile 16.3): the rest is not noise.
    # The fixed air jet, which took 79 % of a lift's misfit while the launch state was a free
    # quadratic (the launch state absorbed the rest), earns no strong evidence now
    from pipelines.heldout import DEFAULTS, Hidden

    table, traj, _ = heldout_lab(Hidden("lift", {**DEFAULTS["lift"], "gain": 8.0}), "a", 900)
    d = run_diagnosis(table, traj, Params())[0]
    assert d.status == "none_explains", d.verdict
    fam = next(r for r in d.ranked if r["effect"] == "outlet_jet")
    assert fam["delta_bic"] < -10 and fam["misfit_removed_frac"] < 0.5
    assert not fam["rest_is_noise"] and not fam["explains"] and not fam["explains_with_mismatch"]
    assert fam["discrepancy_lr"] > 10 * d.baseline["discrepancy_critical"]
    jet = next(r for r in d.ranked if r["effect"] == "air_jet")
    assert jet["delta_bic"] > -10 and not jet["explains"]
