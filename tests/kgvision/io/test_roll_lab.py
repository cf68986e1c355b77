"""The rolling-onset test in the lab-folder contract (docs/lab_format.md, test ``roll``):
runs.csv rows with ``surface``, a video of the tilting plate; ``kg check``'s errors name the
row and column; ``measure_lab`` measures the onset against truth.csv."""
import shutil

import cv2
import numpy as np
import pandas as pd
import pytest

from kgvision.io import check_lab
from kgvision.lab import measure_lab
from kgvision.synth import RollRun, write_lab


@pytest.fixture(scope="module")
def roll_lab(tmp_path_factory):
    lab = tmp_path_factory.mktemp("roll_lab")
    write_lab(lab, [RollRun("roll_steel_1", surface="steel", onset_deg=24.0),
                    RollRun("roll_stalk_1", surface="stalk", onset_deg=23.0)], seed=4)
    return lab


def test_a_roll_lab_is_measured_against_its_truth(roll_lab):
    runs = pd.read_csv(roll_lab / "runs.csv")
    assert list(runs["test"]) == ["roll", "roll"] and list(runs["surface"]) == ["steel", "stalk"]
    assert check_lab(roll_lab) == []
    res = measure_lab(roll_lab)
    assert not res.failures
    truth = pd.read_csv(roll_lab / "truth.csv").set_index("run_id")["roll_onset_deg"]
    for r in res.records:
        assert r.roll_onset_deg == pytest.approx(truth[r.run_id], abs=0.1)
    summ = res.summary().set_index("condition")
    assert set(summ.index) == {"surface=steel", "surface=stalk"}
    assert (summ["quantity"] == "roll_onset_deg").all()


def _edited(roll_lab, tmp_path, **cells):
    lab = tmp_path / "lab"
    shutil.copytree(roll_lab, lab)
    runs = pd.read_csv(lab / "runs.csv", dtype=str, keep_default_na=False)
    for col, val in cells.items():
        runs.loc[0, col] = val
    runs.to_csv(lab / "runs.csv", index=False)
    return lab


def test_a_roll_row_without_a_surface_or_with_a_photo_is_named_in_the_errors(roll_lab, tmp_path):
    probs = [str(p) for p in check_lab(_edited(roll_lab, tmp_path, surface=""))]
    assert any("row 1" in p and "surface" in p and "roll run needs it" in p for p in probs)
    shutil.rmtree(tmp_path / "lab")
    probs = [str(p) for p in check_lab(_edited(roll_lab, tmp_path, surface="wood"))]
    assert any("unknown surface 'wood'" in p for p in probs)
    shutil.rmtree(tmp_path / "lab")
    lab = _edited(roll_lab, tmp_path, media="still.png")
    cv2.imwrite(str(lab / "still.png"), np.zeros((40, 60, 3), np.uint8))
    probs = [str(p) for p in check_lab(lab)]
    assert any("a roll run needs a video" in p and "still.png" in p for p in probs)
