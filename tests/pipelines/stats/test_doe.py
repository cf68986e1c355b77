"""pipelines.doe against the paper's designs (Tables 2, 5, 6, 7) and design theory."""
import numpy as np
import pytest

from pipelines.doe import (Factor, ccd_alpha, central_composite, one_factor_sweep,
                           steepest_ascent_path, to_actual, to_coded)
from pipelines.paper import tables

ST = tables()["stacking_test"]


def _paper_factors():
    return [Factor.from_bounds(f"X{i}", *ST["bounds"][f"X{i}"], at=1.682) for i in (1, 2, 3)]


def test_rotatable_alpha():
    assert ccd_alpha(3) == pytest.approx(1.68179, abs=1e-5)
    assert ccd_alpha(2) == pytest.approx(np.sqrt(2))
    assert ccd_alpha(4, "face") == 1.0
    with pytest.raises(ValueError):
        ccd_alpha(3, "spherical-ish")


def test_ccd_reproduces_table7_order_and_table6_levels():
    d = central_composite(_paper_factors(), n_centre=9, alpha=1.682)
    coded = d[["X1_coded", "X2_coded", "X3_coded"]].to_numpy()
    np.testing.assert_array_equal(coded, np.asarray(ST["ccd_runs_coded"], dtype=float))
    assert list(d["point"].value_counts().sort_index()) == [6, 9, 8]   # axial, centre, fact.
    # Table 6 prints the +/-1 and +/-alpha levels rounded to two decimals
    for i in (1, 2, 3):
        levels = sorted(set(np.round(d[f"X{i}"], 2)))
        assert levels == pytest.approx(ST["ccd_levels"][f"X{i}"], abs=1e-9), i


def test_ccd_is_rotatable():
    # rotatable: the prediction variance x'(X'X)^-1 x depends only on the distance from the
    # centre (Box and Hunter 1957)
    fs = [Factor(f"f{i}", 0.0, 1.0) for i in range(3)]
    d = central_composite(fs, n_centre=6)
    z = d[[f"f{i}_coded" for i in range(3)]].to_numpy()

    def row(v):
        v = np.atleast_2d(v)
        return np.column_stack([np.ones(len(v)), v, v[:, 0] * v[:, 1], v[:, 0] * v[:, 2],
                                v[:, 1] * v[:, 2], v ** 2])
    inv = np.linalg.inv(row(z).T @ row(z))
    rng = np.random.default_rng(0)
    u = rng.normal(size=(20, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    var = np.einsum("ij,jk,ik->i", row(1.3 * u), inv, row(1.3 * u))
    assert var.std() / var.mean() < 1e-10
    # with a non-rotatable alpha it is not
    d1 = central_composite(fs, n_centre=6, alpha=1.0)
    z1 = d1[[f"f{i}_coded" for i in range(3)]].to_numpy()
    inv1 = np.linalg.inv(row(z1).T @ row(z1))
    var1 = np.einsum("ij,jk,ik->i", row(1.3 * u), inv1, row(1.3 * u))
    assert var1.std() / var1.mean() > 1e-3


def test_coding_round_trip_and_randomised_order():
    fs = _paper_factors()
    d = central_composite(fs, n_centre=3, randomize=True, seed=7)
    assert sorted(d["run_order"]) == list(range(1, len(d) + 1))
    assert list(d["run_order"]) != list(range(1, len(d) + 1))
    back = to_coded(d[["X1", "X2", "X3"]], fs)
    np.testing.assert_allclose(back.to_numpy(), d[["X1_coded", "X2_coded", "X3_coded"]])
    np.testing.assert_allclose(to_actual(back, fs).to_numpy(), d[["X1", "X2", "X3"]])
    with pytest.raises(ValueError):
        Factor("x", 0.0, 0.0)


def test_one_factor_sweep_like_table2():
    s = tables()["slope_test"]
    d = one_factor_sweep("stalk_steel_csf", s["sim_csf_levels"], repeats=3,
                         fixed={"stalk_steel_cr": 0.0})
    assert len(d) == 21 and set(d["repeat"]) == {0, 1, 2}
    assert (d.groupby("stalk_steel_csf").size() == 3).all()
    assert (d["stalk_steel_cr"] == 0).all()
    with pytest.raises(ValueError):
        one_factor_sweep("a", [0.1], repeats=0)


def test_steepest_ascent_with_steps_is_table5():
    sa = ST["steepest_ascent"]
    d = steepest_ascent_path({"X1": 0.30, "X2": 0.01, "X3": 0.05}, 7,
                             step={"X1": 0.05, "X2": 0.03, "X3": 0.05})
    for k in ("X1", "X2", "X3"):
        np.testing.assert_allclose(d[k], sa[k], atol=1e-12)


def test_steepest_ascent_from_a_first_order_model():
    # Montgomery, Design and Analysis of Experiments, Example 11.1: y = 40.44 + 0.775 x1
    # + 0.325 x2 with x1 = (time - 35)/5, x2 = (temp - 155)/5; base step 5 min (1 coded unit)
    # gives 2 degF (0.42 coded) per step
    fs = [Factor("time", 35.0, 5.0), Factor("temp", 155.0, 5.0)]
    d = steepest_ascent_path({"time": 35.0, "temp": 155.0}, 4,
                             coefficients={"time": 0.775, "temp": 0.325}, factors=fs)
    np.testing.assert_allclose(np.diff(d["time"]), 5.0)
    np.testing.assert_allclose(np.diff(d["temp"]), 5 * 0.325 / 0.775)
    down = steepest_ascent_path({"time": 35.0, "temp": 155.0}, 2, direction="descent",
                                coefficients={"time": 0.775, "temp": 0.325}, factors=fs)
    assert down["time"].iloc[1] == pytest.approx(30.0)
    with pytest.raises(ValueError, match="exactly one"):
        steepest_ascent_path({"a": 0.0}, 3)
