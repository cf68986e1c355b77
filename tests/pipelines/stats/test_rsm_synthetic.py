"""pipelines.rsm on responses with known coefficients (recovery, units, elimination, optimum)."""
import numpy as np
import pandas as pd
import pytest

from pipelines.doe import Factor, central_composite
from pipelines.rsm import (anova_table, eliminate_terms, fit_quadratic, optimize_response,
                           quadratic_terms)

FS = (Factor.from_bounds("a", 0.2, 0.6, at=1.682), Factor.from_bounds("b", 10.0, 30.0, at=1.682))


def _design(n_centre=5):
    return central_composite(FS, n_centre=n_centre, alpha=1.682)


def test_recovers_actual_unit_polynomial_exactly():
    # y = 3 - 5a + 0.2b + 0.4ab + 8a^2 - 0.01b^2 in actual units
    d = _design()
    a, b = d["a"], d["b"]
    d["y"] = 3 - 5 * a + 0.2 * b + 0.4 * a * b + 8 * a ** 2 - 0.01 * b ** 2
    coded = d.rename(columns={"a": "a_act", "b": "b_act", "a_coded": "a", "b_coded": "b"})
    fit = fit_quadratic(coded, ["a", "b"], "y", codings=FS)
    act = fit.coefficients_actual()
    truth = {"Intercept": 3, "a": -5, "b": 0.2, "a:b": 0.4, "a^2": 8, "b^2": -0.01}
    for k, v in truth.items():
        assert act[k] == pytest.approx(v, abs=1e-9), k
    # fitting the actual columns directly gives the same ANOVA (the coding is internal)
    fit2 = fit_quadratic(d, ["a", "b"], "y", codings=FS, coded=False)
    np.testing.assert_allclose(fit2.coefficients, fit.coefficients, atol=1e-9)


def test_noisy_fit_covers_truth_and_lack_of_fit_is_null():
    rng = np.random.default_rng(11)
    d = _design(n_centre=8)
    z = d[["a_coded", "b_coded"]].to_numpy()
    beta = np.array([10, 1.5, -2.0, 0.7, 1.2, -0.8])
    X = np.column_stack([np.ones(len(z)), z[:, 0], z[:, 1], z[:, 0] * z[:, 1], z[:, 0] ** 2,
                         z[:, 1] ** 2])
    d["y"] = X @ beta + rng.normal(0, 0.1, len(z))
    fit = fit_quadratic(d.rename(columns={"a_coded": "A", "b_coded": "B"}), ["A", "B"], "y")
    ci = fit.results.conf_int(alpha=0.001)
    names = ["Intercept", "A", "B", "A:B", "A^2", "B^2"]
    for name, true in zip(names, beta):
        lo, hi = ci.loc[fit._names[name]]
        assert lo <= true <= hi, name
    tab = anova_table(fit).set_index("source")
    # correct model: lack of fit not significant; pure error df = centres - 1
    assert tab.loc["Pure error", "df"] == 7
    assert tab.loc["Lack of fit", "p"] > 0.01
    np.testing.assert_allclose(tab.loc["Residual", "sum_sq"],
                               tab.loc["Lack of fit", "sum_sq"] + tab.loc["Pure error", "sum_sq"])


def test_lack_of_fit_detects_a_missing_cubic():
    d = _design(n_centre=6)
    rng = np.random.default_rng(2)
    za = d["a_coded"].to_numpy()
    d["y"] = 2 * za ** 3 + d["b_coded"] + rng.normal(0, 0.05, len(d))
    fit = fit_quadratic(d.rename(columns={"a_coded": "A", "b_coded": "B"}), ["A", "B"], "y")
    assert anova_table(fit).set_index("source").loc["Lack of fit", "p"] < 1e-3


def test_no_replicates_gives_zero_pure_error_df():
    rng = np.random.default_rng(4)
    z = rng.uniform(-1, 1, (15, 2))
    d = pd.DataFrame(z, columns=["A", "B"])
    d["y"] = 1 + z[:, 0] ** 2 + rng.normal(0, 0.1, 15)
    tab = fit_quadratic(d, ["A", "B"], "y").anova().set_index("source")
    assert tab.loc["Pure error", "df"] == 0 and np.isnan(tab.loc["Lack of fit", "F"])
    assert tab.loc["Lack of fit", "sum_sq"] == pytest.approx(tab.loc["Residual", "sum_sq"])


def test_elimination_respects_hierarchy_or_not():
    rng = np.random.default_rng(5)
    d = _design(n_centre=6).rename(columns={"a_coded": "A", "b_coded": "B"})
    d["y"] = 5 + 3 * d["A"] ** 2 + 2 * d["B"] + rng.normal(0, 0.05, len(d))
    full = fit_quadratic(d, ["A", "B"], "y", codings=[Factor("A", 0.4, 0.1), Factor("B", 20, 5)])
    keep = eliminate_terms(full, 0.05, hierarchy=True)
    assert set(keep.terms) == {"A", "B", "A^2"}          # A stays: A^2 is in the model
    free = eliminate_terms(full, 0.05, hierarchy=False)
    assert set(free.terms) == {"B", "A^2"}
    # a non-hierarchical coded model gets a linear term in actual units: (x - c)^2 / h^2
    act = free.coefficients_actual()
    c2 = free.coefficients["A^2"]
    assert act["A"] == pytest.approx(-2 * 0.4 / 0.1 ** 2 * c2, rel=1e-9)


@pytest.mark.parametrize("centre, expect_bound", [((0.3, -0.4), False), ((2.5, 0.0), True)])
def test_optimum_of_a_known_bowl(centre, expect_bound):
    d = _design(n_centre=3).rename(columns={"a_coded": "A", "b_coded": "B"})
    d["y"] = 1 + (d["A"] - centre[0]) ** 2 + 2 * (d["B"] - centre[1]) ** 2
    fit = fit_quadratic(d, ["A", "B"], "y")
    opt = optimize_response(fit)
    want = np.clip(centre, -1.682, 1.682)
    np.testing.assert_allclose([opt.coded["A"], opt.coded["B"]], want, atol=1e-5)
    assert (abs(opt.coded["A"]) == pytest.approx(1.682)) is expect_bound
    tgt = optimize_response(fit, goal="target", target=2.0)
    assert tgt.predicted == pytest.approx(2.0, abs=1e-6)
    mx = optimize_response(fit, goal="maximize")
    assert {abs(mx.coded["A"]), abs(mx.coded["B"])} == {1.682}   # a corner
    assert mx.predicted > d["y"].max() - 1e-9       # a corner of the box beats every run


def test_bad_tables_raise_clear_errors():
    d = pd.DataFrame({"A": [0, 1, -1, 0, 1, -1, 0], "B": [0, 1, 1, -1, -1, 0, "x"],
                      "y": range(7)})
    with pytest.raises(ValueError, match=r"row 7, column 'B'"):
        fit_quadratic(d, ["A", "B"], "y")
    with pytest.raises(ValueError, match=r"\['C'\] not in the table"):
        fit_quadratic(d, ["A", "C"], "y")
    assert quadratic_terms(["p", "q", "r"])[3:6] == ["p:q", "p:r", "q:r"]
