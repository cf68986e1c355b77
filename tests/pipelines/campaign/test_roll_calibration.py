"""The joint (GP) calibrator with the rolling-onset families (campaign_joint.toml
roll_steel, roll_stalk) on the analytic stand-in (pipelines.campaign.analytic: the quick DEM's
fitted onset law, its trial scatter): the rolling frictions come back from the onsets, and
the observable that pinned each is kept in calibration.json."""
import copy
import json
import tomllib

import pytest

from pipelines.campaign import run_campaign
from pipelines.campaign.analytic import AnalyticBench, synthetic_lab
from pipelines.paper import CALIBRATED


def test_the_rolling_frictions_are_pinned_by_the_rolling_onsets(tmp_path):
    from pipelines.campaign.config import load_campaign
    from pathlib import Path
    raw = copy.deepcopy(tomllib.loads(Path(load_campaign("joint").source).read_text()))
    raw["gp"].update({"rounds": 2, "walkers": 16, "steps": 80, "burn": 40})
    # static frictions at which both stalks roll (above tan(onset))
    truth = dict(CALIBRATED, stalk_steel_csf=0.62, stalk_stalk_csf=0.55,
                 stalk_steel_crf=0.21, stalk_stalk_crf=0.09)
    targets = [("roll", "roll_onset_deg", {"surface": "steel"}),
               ("roll", "roll_onset_deg", {"surface": "stalk"})]
    lab = synthetic_lab(truth=truth, targets=targets, n=12)
    res = run_campaign(lab, AnalyticBench(), raw, tmp_path, workers=0, progress=False,
                       quick=True)
    steel, stalk = res.parameters["stalk_steel_crf"], res.parameters["stalk_stalk_crf"]
    assert steel.value == pytest.approx(truth["stalk_steel_crf"], abs=0.01)
    assert stalk.value == pytest.approx(truth["stalk_stalk_crf"], abs=0.03)
    for p in (steel, stalk):
        assert p.pinned_by_data and p.interval[0] <= truth["stalk_steel_crf" if p is steel
                                                           else "stalk_stalk_crf"] <= p.interval[1]
    assert steel.pinned_by.startswith("roll_steel roll_onset_deg")
    assert stalk.pinned_by.startswith("roll_stalk roll_onset_deg")
    written = json.loads((tmp_path / "calibration.json").read_text())["parameters"]
    assert written["stalk_stalk_crf"]["pinned_by"] == stalk.pinned_by
    assert res.simulations <= 100


def test_a_fixed_parameter_that_the_family_fits_is_a_clear_error(tmp_path):
    from pathlib import Path

    from kgvision.errors import UserError
    from pipelines.campaign.config import load_campaign
    raw = copy.deepcopy(tomllib.loads(Path(load_campaign("joint").source).read_text()))
    raw["tests"]["roll_steel"]["fixed"] = {"stalk_steel_crf": 0.2}
    lab = synthetic_lab(truth=dict(CALIBRATED, stalk_steel_csf=0.62),
                        targets=[("roll", "roll_onset_deg", {"surface": "steel"})], n=3)
    with pytest.raises(UserError, match=r"\[tests.roll_steel\] fixed: stalk_steel_crf"):
        run_campaign(lab, AnalyticBench(), raw, tmp_path, workers=0, progress=False,
                     quick=True)
