"""A posterior cut by its box's bound is not reported as pinned: the analytic bench's slope at
the paper's calibrated set, with stalk_steel_csf's box ending below its truth (0.372)."""
from __future__ import annotations

import copy
import tomllib

from pipelines.campaign import run_campaign
from pipelines.campaign.analytic import PAPER_TARGETS, AnalyticBench, synthetic_lab
from pipelines.campaign.config import default_campaign_path


def test_a_posterior_against_its_bound_is_not_pinned(tmp_path):
    raw = copy.deepcopy(tomllib.loads(default_campaign_path().read_text()))
    raw["campaign"]["calibrators"] = ["gp"]
    raw["identifiability"] = {"enabled": False}
    raw["tests"] = {"slope": dict(raw["tests"]["slope"], parameters=["stalk_steel_csf"])}
    raw["parameters"]["stalk_steel_csf"] = {"start": 0.3, "bounds": [0.2, 0.34]}
    raw["gp"] = {"max_simulations": 30, "rounds": 1, "walkers": 16, "steps": 150, "burn": 75}
    lab = synthetic_lab(targets=[t for t in PAPER_TARGETS if t[0] == "slope"])
    res = run_campaign(lab, AnalyticBench(), raw, tmp_path, workers=0, progress=False)
    p = res.parameters["stalk_steel_csf"]
    # the lab's slope angle calls for 0.372: the posterior piles up against 0.34
    assert p.value > 0.33 and p.uncertainty < 0.03, p
    assert not p.pinned_by_data and not p.pinned_by, p
    assert any("stalk_steel_csf" in w and "upper bound 0.34" in w for w in res.warnings)
