"""``kg synth --from-dem`` roll trials: the DEM's rolling onset rendered as a video of a
marked stalk and measured back by kgvision (the truth: the DEM's own onset)."""
import pandas as pd
import pytest

from kgsim.experiments import Params
from kgvision.lab import measure_lab
from pipelines.render_lab import from_dem as FD


def test_the_dem_rolling_onset_is_measured_back_from_its_video(tmp_path, monkeypatch):
    monkeypatch.setattr(FD, "QUICK_ROLL_TRIALS", {"steel": 1, "stalk": 1})
    params = Params(stalk_steel_csf=0.65, stalk_stalk_csf=0.60)
    truth = FD.write_dem_lab(tmp_path, tests=("roll",), quick=True, params=params, seed=6)
    assert list(truth["run_id"]) == ["dem_roll_steel_1", "dem_roll_stalk_1"]
    runs = pd.read_csv(tmp_path / "runs.csv")
    assert set(runs["test"]) == {"roll"} and list(runs["surface"]) == ["steel", "stalk"]
    res = measure_lab(tmp_path)
    assert not res.failures
    t = truth.set_index("run_id")["roll_onset_deg"]
    for r in res.records:
        # a quick DEM-made lab's 14 trials: errors -0.034..+0.029 deg (rms 0.019)
        assert r.roll_onset_deg == pytest.approx(t[r.run_id], abs=0.1)
