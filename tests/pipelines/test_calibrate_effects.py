"""kg calibrate --effect: the effect diagnose found missing is switched on in every run."""
import pytest

from kgvision.errors import UserError
from pipelines.campaign.spec import RunSpec, as_simulator
from pipelines.calibration import make_simulator, parse_effects


def test_effect_options_enter_the_runs_and_their_keys():
    eff = parse_effects(["quadratic_drag:cd=1.2"])
    assert eff == (("quadratic_drag", {"cd": 1.2}),)
    spec = RunSpec("throw", {"rpm": 500}, {"stalk_steel_cr": 0.656}, 1, {})
    k_base = as_simulator(make_simulator("dem", (), "inplane")).key(spec)
    k_drag = as_simulator(make_simulator("dem", (), "inplane", eff)).key(spec)
    k_drag2 = as_simulator(make_simulator("dem", (), "inplane",
                                          parse_effects(["quadratic_drag:cd=0.9"]))).key(spec)
    assert len({k_base, k_drag, k_drag2}) == 3     # a stored run never stands in for another model


def test_bad_effect_options_are_clear():
    with pytest.raises(UserError, match="unknown effect 'dragg'"):
        parse_effects(["dragg:cd=1"])
    with pytest.raises(UserError, match="cd"):
        parse_effects(["quadratic_drag:cd=fast"])
