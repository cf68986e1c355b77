"""pipelines.sweep against the paper's sweeps (Tables 2-4, Eq. 2, 4, 5) and synthetic truth."""
import numpy as np
import pytest

from pipelines.paper import tables
from pipelines.sweep import InversionError, SweepFit, fit_sweep, invert_sweep

T = tables()


@pytest.mark.parametrize("key, eq, measured, paper_value", [
    ("bounce_stalk_steel", "eq4", 99.8, 0.656),
    ("bounce_stalk_stalk", "eq5", 76.7, 0.523),
])
def test_bounce_sweeps_reproduce_eq4_eq5_and_invert(key, eq, measured, paper_value):
    s = T[key]
    fit = fit_sweep(s["sim_cr_levels"], s["sim_bounce_mm"], x_name="cr", y_name="h_mm")
    e = s[eq]
    # the printed coefficients are the OLS ones rounded (largest relative gap 5e-4, Eq. 5's b)
    np.testing.assert_allclose(fit.coefficients, [e["a"], e["b"], e["c"]], rtol=1e-3)
    assert round(fit.r2, 4) == e["r2"]
    inv = invert_sweep(fit, measured, u_y=1.0)
    # 99.8 mm gives 0.6569 (the printed Eq. 4 too); the paper's 0.656 is it cut to 3 decimals
    assert inv.value == pytest.approx(paper_value, abs=1.5e-3)
    assert s["sim_cr_levels"][0] <= inv.value <= s["sim_cr_levels"][-1]
    assert inv.u > inv.u_measurement > 0 and inv.u_fit > 0
    assert inv.u == pytest.approx(np.hypot(inv.u_measurement, inv.u_fit))
    assert inv.slope == pytest.approx(np.polyval(np.polyder(fit.coefficients), inv.value))


def test_eq2_inverts_the_bench_angle_and_table2_does_not_follow_it():
    s = T["slope_test"]
    e = s["eq2"]
    eq2 = SweepFit.from_coefficients([e["a"], e["b"], e["c"]], (0.25, 0.55),
                                     x_name="csf", y_name="angle_deg")
    inv = invert_sweep(eq2, s["bench_angle_deg"]["mean"])
    assert inv.value == pytest.approx(s["calibrated_stalk_steel_csf"], abs=1e-3)   # 0.3724
    assert eq2(0.372) == pytest.approx(s["sim_angle_at_calibrated_deg"], abs=0.01)
    # paper_tables notes: Table 2's printed angles (1.17 ... 0.37 deg) are not Eq. 2's values
    # (about 16 to 32 deg over the same range), so Eq. 2 itself is the oracle here
    printed = np.asarray(s["sim_angle_deg_as_printed"])
    assert np.all(np.abs(eq2(np.asarray(s["sim_csf_levels"])) - printed) > 14)
    table2_fit = fit_sweep(s["sim_csf_levels"], printed)
    assert table2_fit.r2 < e["r2"] - 0.01                 # 0.976, not Eq. 2's 0.9999
    with pytest.raises(InversionError):
        invert_sweep(table2_fit, 22.4)                     # 22.4 deg is far off that curve


def test_delta_method_matches_monte_carlo_and_the_true_scatter():
    # synthetic truth: y = 300 x^2 - 120 x + 45 + noise(sd 1.5) on 7 levels x 3 repeats;
    # invert y* measured with u_y = 1.0. The spread of the inverted value over many synthetic
    # campaigns must match the propagated uncertainty.
    rng = np.random.default_rng(42)
    truth = np.array([300.0, -120.0, 45.0])
    x = np.repeat(np.linspace(0.4, 0.7, 7), 3)
    x_true = 0.6
    y_star = np.polyval(truth, x_true)
    vals, us = [], []
    for _ in range(400):
        fit = fit_sweep(x, np.polyval(truth, x) + rng.normal(0, 1.5, x.size))
        inv = invert_sweep(fit, y_star + rng.normal(0, 1.0), u_y=1.0)
        vals.append(inv.value)
        us.append(inv.u)
    vals = np.asarray(vals)
    assert abs(vals.mean() - x_true) < 3 * vals.std() / np.sqrt(vals.size)
    assert np.mean(us) == pytest.approx(vals.std(ddof=1), rel=0.12)
    mc = invert_sweep(fit, y_star, u_y=1.0, method="mc", n_mc=3000, seed=1)
    dl = invert_sweep(fit, y_star, u_y=1.0)
    assert mc.value == dl.value and mc.u == pytest.approx(dl.u, rel=0.1)


def test_inversion_failures_name_the_range():
    fit = SweepFit.from_coefficients([1.0, 0.0, 0.0], (-1.0, 2.0))      # y = x^2
    with pytest.raises(InversionError, match=r"\[-1, 2\]"):
        invert_sweep(fit, 9.0)
    with pytest.raises(InversionError, match="several"):
        invert_sweep(fit, 0.25, branch="raise")                         # x = -0.5 and 0.5
    # the sweep rises overall (fit(2) > fit(-1)): the rising branch
    assert invert_sweep(fit, 0.25).value == pytest.approx(0.5)
    assert invert_sweep(fit, 0.25, branch="decreasing").value == pytest.approx(-0.5)
    assert invert_sweep(fit, 0.25, branch=-0.4).value == pytest.approx(-0.5)
    # branch choice: only the root inside the range is taken
    right = SweepFit.from_coefficients([1.0, 0.0, 0.0], (0.1, 2.0))
    assert invert_sweep(right, 0.25).value == pytest.approx(0.5)
    with pytest.raises(ValueError, match="distinct"):
        fit_sweep([1, 1, 2, 2], [1, 2, 3, 4])
