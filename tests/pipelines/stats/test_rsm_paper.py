"""The paper's CCD (Table 7) through pipelines.rsm against its ANOVA (Table 8), Eq. 7-9."""
import numpy as np
import pytest
from scipy.optimize import minimize

from pipelines.paper import tables
from pipelines.rsm import eliminate_terms, fit_quadratic, optimize_response, paper_table7

ST = tables()["stacking_test"]
T8 = ST["anova_table8"]
FACTORS = ["X1", "X2", "X3"]
PAPER_OPT = np.array([ST["optimum"][k] for k in ("stalk_stalk_csf", "stalk_stalk_crf",
                                                  "stalk_steel_crf")])
# Table 8's labels -> ours
TERM = {"X1": "X1", "X2": "X2", "X3": "X3", "X1X2": "X1:X2", "X1X3": "X1:X3",
        "X2X3": "X2:X3", "X1^2": "X1^2", "X2^2": "X2^2", "X3^2": "X3^2"}


@pytest.fixture(scope="module")
def fit():
    df, codings = paper_table7()
    return fit_quadratic(df, FACTORS, "d", codings=codings)


@pytest.fixture(scope="module")
def anova(fit):
    return fit.anova(typ=3).set_index("source")


def _p(v):
    return 1e-4 if v == "<0.0001" else float(v)


def test_table8_sums_of_squares_within_0_05(anova):
    rows = {"Model": "model", "Residual": "residual", "Lack of fit": "lack_of_fit",
            "Pure error": "pure_error", "Total": "total", **{v: k for k, v in TERM.items()}}
    for ours, paper in rows.items():
        assert abs(anova.loc[ours, "sum_sq"] - T8[paper]["ss"]) < 0.05, ours
        assert anova.loc[ours, "df"] == T8[paper]["df"], ours


def test_table8_f_within_2pct_and_p_consistent(anova):
    for paper in ["model", "lack_of_fit", *TERM]:
        ours = {"model": "Model", "lack_of_fit": "Lack of fit"}.get(paper, TERM.get(paper))
        F, p = anova.loc[ours, "F"], anova.loc[ours, "p"]
        assert F == pytest.approx(T8[paper]["F"], rel=0.02), ours
        if T8[paper]["p"] == "<0.0001":
            assert p < 1e-4, ours
        else:
            # printed to 4 decimals; the SS rounding moves the last digit
            assert p == pytest.approx(_p(T8[paper]["p"]), rel=0.02, abs=3e-4), ours
    # significance stars of Table 8's text: ** for X1, X2 and the squares, * for X3, X1X2
    sig = {t: anova.loc[t, "p"] for t in TERM.values()}
    assert {t for t, p in sig.items() if p <= 0.01} == {"X1", "X2", "X1^2", "X2^2", "X3^2"}
    assert {t for t, p in sig.items() if 0.01 < p <= 0.05} == {"X3", "X1:X2"}


def test_type_iii_not_sequential_is_what_table8_prints(fit):
    # the squares are not orthogonal to each other in a CCD: Type I differs for X1^2, X2^2
    t1 = fit.anova(typ=1).set_index("source")
    assert abs(t1.loc["X1^2", "sum_sq"] - T8["X1^2"]["ss"]) > 1.0   # 49.28 vs 50.83
    t3 = fit.anova(typ=3).set_index("source")
    assert abs(t3.loc["X1^2", "sum_sq"] - T8["X1^2"]["ss"]) < 0.05


def test_r2_and_pure_error_from_centre_points(fit, anova):
    # paper: "R^2 higher than 0.9518"
    assert round(fit.r2, 4) == 0.9518
    assert fit.adj_r2 == pytest.approx(1 - (1 - fit.r2) * 22 / 13, rel=1e-12)
    d = np.asarray(ST["ccd_rel_error_pct"])[14:]       # the nine centre runs
    assert anova.loc["Pure error", "sum_sq"] == pytest.approx(((d - d.mean()) ** 2).sum(),
                                                              rel=1e-12)


def test_predicted_r2_equals_leave_one_out(fit):
    df, codings = paper_table7()
    press = 0.0
    for i in range(len(df)):
        sub = fit_quadratic(df.drop(index=i), FACTORS, "d")
        press += (df["d"][i] - sub.predict(df.loc[[i], FACTORS])[0]) ** 2
    sst = ((df["d"] - df["d"].mean()) ** 2).sum()
    assert fit.pred_r2 == pytest.approx(1 - press / sst, rel=1e-9)


def test_eq7_as_printed_is_unusable_and_ols_actual_coefficients_differ(fit):
    e7 = ST["eq7_actual_units"]
    act = fit.coefficients_actual()
    # the actual-unit polynomial reproduces the coded fit exactly at every design point
    df, codings = paper_table7()
    x = np.column_stack([c.to_actual(df[f]) for c, f in zip(codings, FACTORS)])
    np.testing.assert_allclose(fit.predict_actual(x), fit.results.fittedvalues, atol=1e-9)
    rng = np.random.default_rng(3)
    xr = np.column_stack([rng.uniform(*ST["bounds"][f], 50) for f in FACTORS])
    # direct evaluation of the printed-style polynomial from our actual coefficients
    X1, X2, X3 = xr.T
    direct = (act["Intercept"] + act["X1"] * X1 + act["X2"] * X2 + act["X3"] * X3
              + act["X1:X2"] * X1 * X2 + act["X1:X3"] * X1 * X3 + act["X2:X3"] * X2 * X3
              + act["X1^2"] * X1 ** 2 + act["X2^2"] * X2 ** 2 + act["X3^2"] * X3 ** 2)
    np.testing.assert_allclose(direct, fit.predict_actual(xr), atol=1e-8)
    # the slopes and curvatures agree with Eq. 7 (the coding puts 0.35-0.45 at +/-1.682) ...
    for k in ("X1", "X2", "X3", "X1X2", "X1X3", "X2X3", "X1^2", "X2^2", "X3^2"):
        assert act[TERM[k]] == pytest.approx(e7[k], rel=1e-3), k
    # ... but the printed intercept 345.77 is not the fit's 373.25 (it is Eq. 8's, below)
    assert act["Intercept"] == pytest.approx(373.25, abs=0.05)
    assert abs(act["Intercept"] - e7["intercept"]) > 25

    def eq7(v):
        X1, X2, X3 = v
        return (e7["X1"] * X1 + e7["X2"] * X2 + e7["X3"] * X3 + e7["X1X2"] * X1 * X2
                + e7["X1X3"] * X1 * X3 + e7["X2X3"] * X2 * X3 + e7["X1^2"] * X1 ** 2
                + e7["X2^2"] * X2 ** 2 + e7["X3^2"] * X3 ** 2 + e7["intercept"])
    r = minimize(eq7, [0.4, 0.07, 0.15], bounds=[ST["bounds"][f] for f in FACTORS])
    # a relative error cannot be negative: Eq. 7 as printed cannot be used
    assert r.fun == pytest.approx(-23.8, abs=0.1)


def test_bounded_optimum_near_the_paper(fit):
    bounds = {f: tuple(ST["bounds"][f]) for f in FACTORS}
    opt = optimize_response(fit, actual_bounds=bounds)
    x = np.array([opt.actual[f] for f in FACTORS])
    dist = np.linalg.norm(x - PAPER_OPT)
    # full model: (0.3930, 0.0722, 0.1459); the paper's X3 = 0.144 is 0.002 away
    assert dist < 0.003, (x, dist)
    # the surface is flat there: the paper's point is within 0.02 %-points of our minimum
    at_paper = fit.predict_actual(PAPER_OPT[None])[0]
    assert 0 <= at_paper - opt.predicted < 0.02
    assert opt.predicted == pytest.approx(3.600, abs=0.005)
    for f in FACTORS:
        assert bounds[f][0] <= opt.actual[f] <= bounds[f][1]


def test_elimination_gives_eq8_and_the_papers_optimum(fit):
    red = eliminate_terms(fit, alpha=0.05)
    assert red.eliminated == ("X2:X3", "X1:X3")           # the paper's Eq. 8 drops these two
    act = red.coefficients_actual()
    e8 = ST["eq8_reduced_actual_units"]
    for k, v in e8.items():
        key = "Intercept" if k == "intercept" else TERM[k]
        assert act[key] == pytest.approx(v, rel=1e-3), k
    assert set(act.index) == {"Intercept", "X1", "X2", "X3", "X1:X2", "X1^2", "X2^2", "X3^2"}
    # the paper optimised Eq. 8: its optimum is the reduced model's, to the printed digits
    opt = optimize_response(red)
    x = np.array([opt.actual[f] for f in FACTORS])
    assert np.linalg.norm(x - PAPER_OPT) < 0.0015, x
    np.testing.assert_allclose(np.round(x, 3), [0.392, 0.072, 0.144], atol=1.01e-3)
