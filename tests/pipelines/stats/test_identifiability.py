"""pipelines.identifiability on synthetic simulators with known (non-)identifiability."""
import numpy as np
import pytest

from pipelines.identifiability import (analyze_identifiability, assess_identifiability,
                                       screening_design)

BOUNDS = {"csf": (0.3, 0.5), "crf": (0.02, 0.12), "steel_crf": (0.1, 0.2)}


def _only_the_sum(p):
    # two frictions enter only through their sum (after scaling): a pile that cannot tell them
    s = p["csf"] + 2.0 * p["crf"]
    return {"angle": 10 + 40 * s + 5 * s ** 2 + 3 * p["steel_crf"],
            "flank": 2 * np.sin(s) - 6 * p["steel_crf"],
            "t_empty": 1.0 + 0.5 * s}


def _well_conditioned(p):
    return {"angle": 10 + 30 * p["csf"] + 20 * p["crf"],
            "flank": 5 - 8 * p["csf"] + 60 * p["crf"] + 10 * p["steel_crf"],
            "t_empty": 2 + 20 * p["steel_crf"] ** 2 + p["csf"]}


def test_sum_only_simulator_warns_and_names_the_pair():
    r = assess_identifiability(_only_the_sum, BOUNDS, n=16, seed=3, model="quadratic")
    assert len(r.warnings) == 1
    assert "cannot separate csf and crf" in r.warnings[0]
    assert "steel_crf" not in r.warnings[0]
    assert r.collinearity.loc["csf", "crf"] > 0.9999
    # half-ranges 0.1 (csf) and 0.05 (crf), crf enters twice: equal columns
    assert r.jacobian["csf"].to_numpy() == pytest.approx(r.jacobian["crf"].to_numpy(), rel=1e-3)
    assert abs(r.correlation.loc["csf", "crf"]) > 0.999
    assert r.condition_number > 1e5
    # the weakest eigen-direction is csf against crf
    v = r.eigenvectors.iloc[:, -1]
    assert abs(v["csf"]) == pytest.approx(abs(v["crf"]), rel=1e-4) and abs(v["steel_crf"]) < 1e-3


def test_well_conditioned_simulator_gives_no_warning():
    r = assess_identifiability(_well_conditioned, BOUNDS, n=12, seed=1)
    assert r.ok, r.warnings
    assert r.condition_number < 10
    assert (r.r2 > 0.95).all()
    assert "separate every parameter" in r.report()


def test_pile_angle_alone_cannot_separate_static_and_rolling_friction():
    def pile(p):
        return {"angle": 12 + 35 * p["csf"] + 60 * p["crf"] + 4 * p["steel_crf"]}
    r = assess_identifiability(pile, BOUNDS, n=10, seed=2)
    assert len(r.warnings) == 1
    assert "'angle' alone (one number) cannot separate csf, crf, steel_crf" in r.warnings[0]


def test_near_collinear_and_dead_parameters():
    def sim(p):
        return {"o1": p["csf"] + p["crf"], "o2": p["csf"] + 1.01 * p["crf"],
                "o3": 1e-6 * p["steel_crf"] + p["csf"] ** 2}
    b = {"csf": (0, 1), "crf": (0, 1), "steel_crf": (0, 1)}
    r = assess_identifiability(sim, b, n=12, seed=0, noise={"o1": 0.01, "o2": 0.01, "o3": 0.01})
    # o3 sees csf alone, so csf and crf separate; steel_crf's effect is 1e-6
    assert len(r.warnings) == 1 and r.warnings[0].startswith("steel_crf hardly changes")
    # without o3 the pair is near-collinear (|cos| = 0.99999)
    r2 = assess_identifiability(lambda p: {"o1": p["csf"] + p["crf"],
                                           "o2": p["csf"] + 1.001 * p["crf"]},
                                {"csf": (0, 1), "crf": (0, 1)}, n=10, seed=0)
    assert any("near-collinear" in w for w in r2.warnings)


def test_three_way_dependence_is_ill_conditioned():
    # no pair is collinear (|cos| <= 0.87) but b's column is a's plus c's
    r = assess_identifiability(lambda p: {"o1": p["a"] + p["b"], "o2": p["b"] + p["c"],
                                          "o3": p["a"] + 2 * p["b"] + p["c"]},
                               {"a": (0, 1), "b": (0, 1), "c": (0, 1)}, n=12, seed=4,
                               noise={"o1": 0.1, "o2": 0.1, "o3": 0.1})
    assert r.collinearity.where(~np.eye(3, dtype=bool), 0).to_numpy().max() < 0.9
    assert len(r.warnings) == 1 and "ill-conditioned" in r.warnings[0]
    assert r.condition_number > 1e6


def test_table_input_equals_simulator_input_and_src():
    design = screening_design(BOUNDS, 16, method="sobol", seed=5)
    out = design.apply(lambda row: _well_conditioned(row.to_dict()), axis=1, result_type="expand")
    table = design.join(out)
    a = analyze_identifiability(table, list(BOUNDS), ["angle", "flank", "t_empty"], bounds=BOUNDS)
    # exactly linear observables: the coded sensitivity is slope * half-range
    assert a.sensitivity.loc["angle", "csf"] == pytest.approx(30 * 0.1, rel=1e-9)
    assert a.sensitivity.loc["flank", "crf"] == pytest.approx(60 * 0.05, rel=1e-9)
    # SRC of an exact linear response: b_j sd(x_j) / sd(y), squares summing to R^2 = 1 only for
    # uncorrelated inputs; check the definition directly
    y = table["angle"]
    assert a.src.loc["angle", "csf"] == pytest.approx(30 * table["csf"].std() / y.std(), rel=1e-9)
    with pytest.raises(ValueError, match="not in the table"):
        analyze_identifiability(table, ["csf", "nope"], ["angle"])


def test_screening_designs():
    for m in ("lhs", "sobol", "factorial"):
        d = screening_design(BOUNDS, 8, method=m, seed=0)
        for k, (lo, hi) in BOUNDS.items():
            assert d[k].between(lo, hi).all()
        assert d.iloc[-1][list(BOUNDS)].tolist() == pytest.approx(
            [0.5 * (lo + hi) for lo, hi in BOUNDS.values()])
    assert len(screening_design(BOUNDS, method="factorial")) == 9
    assert len(screening_design(BOUNDS, 10, method="sobol", centre=False)) == 16
    with pytest.raises(ValueError):
        screening_design({"a": (1, 1)})
