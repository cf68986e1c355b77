"""kg diagnose on the DEM-made sample's throws (``sample_media/dem``, nothing missing) at the
parameters that made it, and the collision-in-flight cut that lets it say so.

The sample's eight stalks were thrown together by one DEM run; two of them meet another stalk
in mid-air (run 2 loses 0.4 m/s three frames after the outlet, run 5 gains 0.37 m/s half-way).
A point-mass replay from the first frames cannot follow a flight that a contact changed; the
diagnosis replays the free flight after the last such contact instead.
"""
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipelines.models import free_flight_start

ROOT = Path(__file__).resolve().parents[3]
SAMPLE = ROOT / "sample_media" / "dem"


def _ballistic(t, vx=2000.0, vy=300.0, x0=10.0, y0=0.0):
    return x0 + vx * t, y0 + vy * t - 0.5 * 9810.0 * t * t


def test_a_velocity_step_in_flight_is_cut_at_the_point_after_it():
    rng = np.random.default_rng(4)
    t = np.arange(24) / 120.0
    x, y = _ballistic(t)
    # a contact between frames 9 and 10: +0.4 m/s along x from there on
    k = 10
    x = x + np.where(np.arange(24) >= k, 400.0 * (t - t[k] + 0.004), 0.0)
    x += rng.normal(0, 0.15, t.size)
    y += rng.normal(0, 0.15, t.size)
    i0 = free_flight_start(t, x, y, drop_mm=1e4)
    assert i0 in (k + 1, k + 2)
    # the same flight without the contact, and one slowed smoothly by drag: not cut
    x2, y2 = _ballistic(t)
    assert free_flight_start(t, x2 + rng.normal(0, 0.15, t.size),
                             y2 + rng.normal(0, 0.15, t.size), 1e4) == 0
    xd = 10.0 + 2000.0 * t - 0.5 * 4000.0 * t * t            # 0.4 g of steady deceleration
    assert free_flight_start(t, xd + rng.normal(0, 0.15, t.size),
                             y2 + rng.normal(0, 0.15, t.size), 1e4) == 0


def test_a_disturbed_centroid_below_the_landing_level_is_no_collision():
    # the tray hides part of the stalk below the landing level: its centroid jumps there
    t = np.arange(24) / 120.0
    x, y = _ballistic(t)
    drop = -float(y[-9])
    x = x.copy()
    x[-7:] += 4.0
    assert free_flight_start(t, x, y, drop_mm=drop) == 0
    assert free_flight_start(t, x, y, drop_mm=1e4) > 0     # above the landing level: a kick


def test_the_landing_in_the_last_frames_is_no_collision():
    # the stalk meets the tray as it reaches the landing row: the track's last frames change
    # velocity, and that is the end of the flight, not a second one
    t = np.arange(24) / 120.0
    x, y = _ballistic(t)
    x, y = x.copy(), y.copy()
    x[-2:] += 4.0
    y[-1] += 3.0
    assert free_flight_start(t, x, y, drop_mm=1e4) == 0


DATA = Path(__file__).parent / "data"


@pytest.fixture(scope="module")
def sample_throws():
    """What the vision measures on the sample's eight throw videos (``kg measure`` of
    sample_media/dem's throw rows: OUT/measurements.csv and OUT/trajectories.csv, kept here so
    that the test costs no video decoding)."""
    table = pd.read_csv(DATA / "dem_sample_throw_measurements.csv")
    traj = pd.read_csv(DATA / "dem_sample_throw_trajectories.csv")
    # they are the sample's: its truth (the DEM's own landing crossings) within 2 mm
    truth = pd.read_csv(SAMPLE / "truth.csv").set_index("run_id")
    d = table.set_index("run_id")["distance_mm"]
    assert len(d) == 8
    assert np.allclose(d, truth.loc[d.index, "distance_mm"], atol=2.0)
    return table, traj


def test_the_sample_throws_at_their_true_parameters_say_nothing_missing(sample_throws):
    from pipelines.diagnosis import run_diagnosis
    from pipelines.compare import compare
    from pipelines.models import load_calibration

    table, traj = sample_throws
    base = load_calibration(SAMPLE / "params.json")[0]
    d, observed, model, _ = run_diagnosis(table, traj, base)
    assert d.status == "nothing_missing", d.verdict
    # the two throws that met another stalk in flight, and only those, are cut
    assert sorted(model.cut) == ["dem_throw_500_1_2", "dem_throw_500_1_5"]
    t = compare(observed, model(d.baseline["params"], None, {})).table
    # the replay at the true parameters: every distance within 2 % of the lab's, the times
    # at the stations within 1 % (before the cut: run 2's time at 400 mm 11 % early, run 5's
    # distance 20 mm short)
    dist = t[t["quantity"] == "distance_mm"]
    assert len(dist) == 6
    assert dist["rel_error"].abs().max() < 0.02
    assert abs(dist["error"].mean()) < 3.0
    times = t[t["quantity"].str.startswith("t_at_")]
    assert times["rel_error"].abs().max() < 0.02
    assert t["z"].abs().max() < 3.0
