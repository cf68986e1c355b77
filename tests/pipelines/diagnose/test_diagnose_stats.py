"""The diagnosis statistics on an analytic throw world with known hidden effects.

Launch speed v = eta * omega * R_plate; range of a point mass launched at 15 deg, with a drag
factor that the candidates supply. Truth is made with a hidden effect; the diagnosis is never
told which one.
"""
import math

import numpy as np
import pandas as pd
import pytest

from pipelines.compare import compare, observables_from_measurements
from pipelines.diagnose import Candidate, diagnose

RPMS = [400, 450, 500, 550, 600, 650, 700]
R_PLATE = 0.2
THETA = math.radians(15)


def _distance(rpm, eta, effect=None, ep=None):
    v = eta * rpm * 2 * math.pi / 60 * R_PLATE
    d = v * v * math.sin(2 * THETA) / 9.81 * 1000
    ep = ep or {}
    if effect == "quadratic_drag":
        d /= 1 + ep["c2"] * v * v
    elif effect == "linear_drag":
        d /= 1 + ep["c1"] * v
    elif effect == "wobble":   # not in the library: non-monotonic in rpm
        d *= 1 + 0.08 * math.sin(rpm / 40.0)
    return d


def _lab(effect, ep, seed=3, reps=5, noise=5.0):
    rng = np.random.default_rng(seed)
    rows = []
    for rpm in RPMS:
        for i in range(reps):
            rows.append({"run_id": f"t{rpm}_{i}", "test": "throw", "rpm": rpm,
                         "distance_mm": _distance(rpm, 0.8, effect, ep) + rng.normal(0, noise),
                         "distance_mm_u": 2.0})
    return observables_from_measurements(pd.DataFrame(rows))


def _model(bp, effect, ep):
    return pd.DataFrame([{"test": "throw", "condition": f"rpm={rpm}", "quantity": "distance_mm",
                          "predicted": _distance(rpm, bp["eta"], effect, ep),
                          "predicted_u": 0.0} for rpm in RPMS])


CANDIDATES = [
    Candidate("linear_drag", {"c1": (0.01, 0.0, 0.5)}, "Stokes-like drag", ("throw",)),
    Candidate("quadratic_drag", {"c2": (0.001, 0.0, 0.05)}, "Newton drag", ("throw",)),
]
FREE = {"eta": (0.7, 0.3, 1.2)}


def test_compare_flags_and_trend():
    obs = _lab("quadratic_drag", {"c2": 0.01})
    res = compare(obs, _model({"eta": 0.8}, None, {}))
    assert res.table["flag"].sum() >= 5
    tr = res.trends.iloc[0]
    assert tr["condition"] == "rpm" and tr["significant"] and tr["slope"] > 0
    assert "grows with rpm" in tr["statement"]


def test_hidden_quadratic_drag_is_ranked_first_and_removes_error():
    d = diagnose(_lab("quadratic_drag", {"c2": 0.01}), _model, {"eta": 0.8}, FREE, CANDIDATES)
    assert d.missing_effect == "quadratic_drag"
    best = d.ranked[0]
    assert best["effect"] == "quadratic_drag"
    assert best["error_removed_frac"] > 0.7
    assert best["parameters"]["c2"] == pytest.approx(0.01, rel=0.15)
    assert best["delta_bic"] < -6 and best["p_value"] < 0.01


def test_no_hidden_effect_reports_nothing():
    d = diagnose(_lab(None, {}), _model, {"eta": 0.7}, FREE, CANDIDATES)
    assert d.missing_effect is None and d.ranked == []
    assert d.baseline["params"]["eta"] == pytest.approx(0.8, abs=0.005)
    assert "no missing effect" in d.verdict


def test_effect_outside_library_is_not_forced():
    d = diagnose(_lab("wobble", {}), _model, {"eta": 0.8}, FREE, CANDIDATES)
    assert d.missing_effect is None
    assert d.verdict.startswith("No candidate in the library explains the residual")


def _exact_lab(offsets_sigma, u=5.0):
    """The model's own distances at eta = 0.8, some shifted by a number of uncertainties."""
    p = _model({"eta": 0.8}, None, {})
    return pd.DataFrame({"test": "throw", "condition": p["condition"], "quantity": p["quantity"],
                         "mean": p["predicted"] + u * np.asarray(offsets_sigma, float),
                         "std": 0.0, "n": 1, "u": u})


def test_chance_flags_are_not_a_missing_effect():
    # one observable of seven off by 3 sigma: a binomial(7, 0.05) count of 1 is chance
    d = diagnose(_exact_lab([0, 0, 0, 3, 0, 0, 0]), _model, {"eta": 0.8}, FREE, CANDIDATES)
    assert d.baseline["n_failing"] == 1
    assert d.baseline["p_flags_by_chance"] == pytest.approx(1 - 0.95 ** 7, rel=1e-9)
    assert d.missing_effect is None and d.ranked == []
    assert "as many as chance flags" in d.verdict
    # four of seven: not chance (p = 2e-4), the candidates are tried
    d = diagnose(_exact_lab([0, 4, 0, -4, 0, 4, -4]), _model, {"eta": 0.8}, FREE, CANDIDATES)
    assert d.baseline["p_flags_by_chance"] < 1e-3 and len(d.ranked) == 2


def test_one_observable_far_off_is_not_swamped_by_the_count():
    # one of seven off by 5 sigma: one flag, as a count of flags by chance (binomial p 0.30),
    # but beyond the Bonferroni critical |z| over seven (3.19 at alpha 0.01): not nothing
    d = diagnose(_exact_lab([0, 0, 0, 5, 0, 0, 0]), _model, {"eta": 0.8}, FREE, CANDIDATES)
    assert d.baseline["n_failing"] == 1 and d.baseline["p_flags_by_chance"] > 0.2
    assert d.baseline["max_abs_z_critical"] == pytest.approx(3.19, abs=0.01)
    assert d.baseline["max_abs_z"] > d.baseline["max_abs_z_critical"]
    assert d.status != "nothing_missing" and len(d.ranked) == 2
    assert "rpm=550" in d.baseline["outlier"] and "rpm=550" in d.verdict


def test_indistinguishable_candidates_name_the_simpler_and_say_so():
    def model(bp, effect, ep):
        if effect == "drag_twin":        # the same physics as quadratic drag, one more parameter
            effect, ep = "quadratic_drag", {"c2": ep["c2"]}
        return _model(bp, effect, ep)

    twin = Candidate("drag_twin", {"c2": (0.001, 0.0, 0.05), "unused": (0.5, 0.0, 1.0)},
                     "quadratic drag under another name", ("throw",))
    d = diagnose(_lab("quadratic_drag", {"c2": 0.01}), model, {"eta": 0.8}, FREE,
                 [twin] + CANDIDATES)
    assert d.missing_effect == "quadratic_drag"
    assert "cannot tell it apart from drag_twin" in d.verdict


def test_the_fits_fast_compare_is_compare():
    # fit_model reuses the first call's merge; the table must be compare's, value for value
    from pipelines.compare import compare
    from pipelines.diagnose import _fast_compare

    rng = np.random.default_rng(3)
    n = 12
    obs = pd.DataFrame({"test": "throw", "condition": [f"run={i // 3}" for i in range(n)],
                        "quantity": [f"q{i % 3}" for i in range(n)],
                        "mean": rng.normal(100, 30, n), "std": 0.0, "n": 1,
                        "u": rng.uniform(0.5, 2, n)})
    obs.loc[4, "mean"] = 0.0                       # a zero measured value: no rel_error
    pred0 = obs[["test", "condition", "quantity"]].iloc[::-1].reset_index(drop=True)
    pred0["predicted"] = rng.normal(100, 30, n)
    pred0["predicted_u"] = rng.uniform(0, 2, n)
    t0 = compare(obs, pred0, with_trends=False).table
    pos = {k: i for i, k in enumerate(zip(pred0["test"], pred0["condition"], pred0["quantity"]))}
    rows = np.array([pos[k] for k in zip(t0["test"], t0["condition"], t0["quantity"])])
    pred1 = pred0.copy()
    pred1["predicted"] = obs["mean"].to_numpy()[::-1] + rng.normal(0, 3, n)
    pred1.loc[2, "predicted"] = np.nan             # a station a flight does not reach
    pred1.loc[5, "predicted_u"] = 0.0
    want = compare(obs, pred1, with_trends=False).table
    got = _fast_compare(t0, rows, pred1, 0.05)
    pd.testing.assert_frame_equal(got, want, check_dtype=False)
    assert want["flag"].any() and not want["flag"].all()
