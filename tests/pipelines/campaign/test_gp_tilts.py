"""The GP calibrator on a bounce whose runs replay the lab's measured release tilts: the tilt
is a surrogate input and a lab mean is predicted over the lab's own tilts, so the lab's
tilt-to-tilt scatter (the largest part of its std on steel) stops being noise.

The bench is a stand-in with the DEM's shape: a rebound that depends on the tilt far more than
on the restitution, deterministic at a given tilt (a steel drop), the tilt taken from the seed
as ``pipelines.lab_bench.LabDEMBench`` takes it."""
from __future__ import annotations

import copy
import math
import tomllib
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipelines.campaign import run_campaign
from pipelines.campaign.config import default_campaign_path

TILTS = (14.4, -3.9, 2.0, 16.2, 19.0, 1.2)       # a quick DEM lab's six steel drops (deg)
TRUE_CR = 0.72


def h1(cr, tilt):
    return 350.0 * cr ** 2 * (0.35 + 0.65 * abs(math.cos(math.radians(4.0 * tilt))))


@dataclass(frozen=True)
class TiltBench:
    orientation: str = "lab"
    bounce_tilts: tuple = (("steel", 350.0, TILTS),)
    version: str = "tilt-stand-in-1"

    def lab_tilts(self, conditions):
        return list(TILTS)

    def tilt_for(self, conditions, seed):
        return TILTS[int(seed) % len(TILTS)]

    def __call__(self, spec):
        t = self.tilt_for(spec.conditions, spec.seed)
        return {"H1_mm": h1(spec.params["stalk_steel_cr"], t), "H0_mm": 350.0}


@dataclass(frozen=True)
class BlindBench(TiltBench):
    """The same drops, the tilts not made known to the calibrator."""
    orientation: str = "inplane"


def _lab():
    vals = [h1(TRUE_CR, t) for t in TILTS]
    return pd.DataFrame([{"test": "bounce", "observable": "H1_mm",
                          "condition": "release_height_mm=350;surface=steel",
                          "mean": float(np.mean(vals)), "std": float(np.std(vals, ddof=1)),
                          "n": len(vals), "u_instr": 0.05}])


def _campaign():
    raw = copy.deepcopy(tomllib.loads(default_campaign_path().read_text()))
    raw["campaign"]["calibrators"] = ["gp"]
    raw["identifiability"] = {"enabled": False}
    raw["tests"] = {"bounce_steel": {"test": "bounce", "conditions": {"surface": "steel"},
                                     "parameters": ["stalk_steel_cr"]}}
    raw["steps"] = [s for s in raw["steps"] if s["name"] == "bounce_steel"]
    raw["gp"] = {"max_simulations": 30, "rounds": 3, "walkers": 16, "steps": 200, "burn": 100,
                 "initial_points": 12}
    return raw


def test_replayed_tilts_pin_the_restitution_that_the_tilt_scatter_hides(tmp_path):
    res = run_campaign(_lab(), TiltBench(), _campaign(), tmp_path / "a", workers=0,
                       progress=False)
    p = res.parameters["stalk_steel_cr"]
    assert res.n_simulations <= 30
    assert abs(p.value - TRUE_CR) < 0.02, p
    assert p.interval[0] <= TRUE_CR <= p.interval[1], p
    assert p.pinned_by_data and p.uncertainty < 0.01, p
    runs = res.tables["gp_runs"]
    assert set(np.round(runs["release_tilt_deg"], 3)) <= set(TILTS)
    blind = run_campaign(_lab(), BlindBench(), _campaign(), tmp_path / "b", workers=0,
                         progress=False)
    pb = blind.parameters["stalk_steel_cr"]
    # without the tilt the same runs are scatter: the restitution is several times looser
    assert "release_tilt_deg" not in blind.tables["gp_runs"].columns
    assert pb.uncertainty > 3 * p.uncertainty, (pb, p)


@dataclass(frozen=True)
class FailingBench(TiltBench):
    """Drops at a low restitution do not rebound measurably (a failed run)."""

    def __call__(self, spec):
        if spec.params["stalk_steel_cr"] < 0.55:
            raise RuntimeError("bounce run not measurable (no_free_rebound)")
        return super().__call__(spec)


def test_a_design_short_of_finished_runs_gets_more_points(tmp_path):
    raw = _campaign()
    raw["gp"].update(initial_points=4, rounds=1, steps=100, burn=50)
    res = run_campaign(_lab(), FailingBench(), raw, tmp_path, workers=0, progress=False)
    runs = res.tables["gp_runs"]
    ok = runs["H1_mm"].notna()
    # the GP in (restitution, tilt) needs 4 finished runs; 4 design points over the box
    # leave fewer (about a third of the box fails), so more were run before the first fit
    assert len(runs) > 4 + 1 + 1                 # design + one round + confirmation
    assert ok.sum() >= 5
    assert abs(res.parameters["stalk_steel_cr"].value - TRUE_CR) < 0.05


# A stalk-row drop: where the stalk lands on the crest (the "aim", drawn from the seed and
# not measured) moves its rebound height and its horizontal speed together, while the
# restitution moves the height alone. The lab's drops and the runs each have their own aims.
ROW_TILTS = tuple(float(t) for t in np.linspace(-12.0, 12.0, 12))
ROW_CR = 0.64
ROW_RHO = 0.8


def _aim(seed):
    z = np.random.default_rng(int(seed)).standard_normal(2)
    return float(z[0]), float(ROW_RHO * z[0] + math.sqrt(1 - ROW_RHO ** 2) * z[1])


def _row(cr, tilt, seed):
    a, b = _aim(seed)
    return {"H1_mm": h1(cr, tilt) + 20.0 * a, "rebound_vx_mps": 0.3 + 0.002 * tilt + 0.1 * b,
            "H0_mm": 350.0}


@dataclass(frozen=True)
class RowBench(TiltBench):
    bounce_tilts: tuple = (("stalk", 350.0, ROW_TILTS),)
    version: str = "row-stand-in-1"

    def lab_tilts(self, conditions):
        return list(ROW_TILTS)

    def tilt_for(self, conditions, seed):
        return ROW_TILTS[int(seed) % len(ROW_TILTS)]

    def __call__(self, spec):
        return _row(spec.params["stalk_stalk_cr"], self.tilt_for(spec.conditions, spec.seed),
                    spec.seed)


def _row_lab():
    rows = [_row(ROW_CR, t, 100 + i) for i, t in enumerate(ROW_TILTS)]
    out = []
    for o in ("H1_mm", "rebound_vx_mps"):
        v = [r[o] for r in rows]
        out.append({"test": "bounce", "observable": o,
                    "condition": "release_height_mm=350;surface=stalk",
                    "mean": float(np.mean(v)), "std": float(np.std(v, ddof=1)), "n": len(v),
                    "u_instr": 0.0})
    return pd.DataFrame(out)


def _row_campaign():
    raw = _campaign()
    raw["tests"] = {"bounce_stalk": {"test": "bounce", "conditions": {"surface": "stalk"},
                                     "parameters": ["stalk_stalk_cr"]}}
    steps = tomllib.loads(default_campaign_path().read_text())["steps"]
    raw["steps"] = [s for s in steps if s["name"] == "bounce_stalk"]
    raw["gp"].update(max_simulations=30, initial_points=24, rounds=1)
    return raw


def test_observables_whose_drop_scatter_goes_together_are_compared_jointly(tmp_path,
                                                                            monkeypatch):
    # the drops' scatter of H1 and of the horizontal speed correlates (ROW_RHO): the speed
    # then says how much of the lab's mean H1 is its drops' aim, and the restitution is
    # tighter than with the two compared as independent; both intervals cover the truth
    import pipelines.calibrate.surrogate as S
    monkeypatch.setattr(S, "trial_correlation", lambda t, a, b, c: ROW_RHO
                        if {a, b} == {"H1_mm", "rebound_vx_mps"} else 0.0)
    joint = run_campaign(_row_lab(), RowBench(), _row_campaign(), tmp_path / "j", workers=0,
                         progress=False).parameters["stalk_stalk_cr"]
    monkeypatch.setattr(S, "trial_correlation", lambda t, a, b, c: 0.0)
    indep = run_campaign(_row_lab(), RowBench(), _row_campaign(), tmp_path / "i", workers=0,
                         progress=False).parameters["stalk_stalk_cr"]
    print(joint, indep)
    for p in (joint, indep):
        assert p.interval[0] <= ROW_CR <= p.interval[1], p
    assert joint.uncertainty < 0.85 * indep.uncertainty, (joint, indep)
