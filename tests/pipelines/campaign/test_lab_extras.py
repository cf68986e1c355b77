"""The lab summary of the observables beyond the paper's, the slope's placements and the
throw's calibration / verification split."""
import pytest


def test_lab_summary_carries_the_extras_and_splits_the_throw():
    import pandas as pd
    from pipelines.campaign.lab import (GROUP_BY_PLACEMENTS, split_for_verification,
                                        summarize_measurements)
    df = pd.DataFrame([
        {"run_id": "b1", "test": "bounce", "surface": "steel", "release_height_mm": 350,
         "H1_mm": 80.0, "e2": 0.40, "e2_u": 0.01, "rebound_vx_mps": 0.9},
        {"run_id": "b2", "test": "bounce", "surface": "steel", "release_height_mm": 350,
         "H1_mm": 82.0, "e2": float("nan"), "e2_u": float("nan"), "rebound_vx_mps": 0.7},
        {"run_id": "s1", "test": "slope", "orientation": "transverse", "angle_deg": 22.0},
        {"run_id": "s2", "test": "slope", "orientation": "oblique", "angle_deg": 24.0},
        {"run_id": "t1", "test": "throw", "rpm": 500, "distance_mm": 900.0,
         "launch_speed_mps": 4.1, "launch_angle_deg": 12.0},
    ])
    lab = summarize_measurements(df)
    e2 = lab.find("bounce", "e2", {"surface": "steel", "release_height_mm": 350})
    assert e2.mean == pytest.approx(0.40) and e2.n == 1 and e2.u == pytest.approx(0.01)
    vx = lab.find("bounce", "rebound_vx_mps", {"surface": "steel", "release_height_mm": 350})
    assert vx.mean == pytest.approx(0.8) and vx.n == 2
    assert lab.find("slope", "angle_deg", {}).mean == pytest.approx(23.0)
    per = summarize_measurements(df, group_by=GROUP_BY_PLACEMENTS)
    assert per.find("slope", "angle_deg", {"orientation": "oblique"}).mean == pytest.approx(24.0)
    cal, ver = split_for_verification(lab)
    assert [v.observable for v in ver.values] == ["distance_mm"]
    assert cal.find("throw", "launch_speed_mps", {"rpm": 500}).mean == pytest.approx(4.1)
    assert cal.find("throw", "distance_mm", {"rpm": 500}, required=False) is None
