"""The throw replay linearized about the most probable launch state (``pipelines.models
._recentred``), and DEM-made labs with nothing missing.

A throw's launch state comes from its first frames (read with the replay's own acceleration,
``pipelines.models.launch_state``); the error model's first-order launch term is taken about
it with the sensitivities of the first model call (the baseline's). Taken about the launch
state's posterior mode, the true effect leaves the distance within its noise.
"""
import numpy as np

from kgsim.experiments import Params
from pipelines.compare import compare
from pipelines.effects_library import fixed_params
from pipelines.heldout import Hidden, heldout_lab
from pipelines.models import lab_model
from pipelines.uncertainty import blocks_for, launch_adjusted


def _distance_misfit(recentre: bool) -> np.ndarray:
    # an independent renderer's drag (Ganser's C_d, k_shape 1.5), camera set-up b; the
    # replay's quadratic drag at the C_d the diagnosis fits to this lab (2.75)
    table, traj, truth = heldout_lab(Hidden("drag", {"k_shape": 1.5}), "b", 920)
    observed, model = lab_model((table, traj), Params(), fixed_effect_params=fixed_params())
    model.recentre = recentre
    model({}, None, {})          # the diagnosis' first call: the baseline, without the drag
    t = compare(observed, model({}, "quadratic_drag", {"cd": 2.75}), with_trends=False).table
    adj = launch_adjusted(t, blocks_for(t, model), np.zeros(3))
    d = adj[adj["quantity"] == "distance_mm"]
    return np.abs(d["error"].to_numpy(float)), d["measured_u"].to_numpy(float)


def test_recentred_launch_leaves_the_true_effects_distance_within_its_noise():
    err, u = _distance_misfit(True)
    # every throw's distance within 4 of its u (0.9-2.9 mm) once the launch state is fitted
    assert np.all(err < 4 * u), err
    old, _ = _distance_misfit(False)
    # the launch frames read with the replay's own acceleration (pipelines.models
    # .launch_state) fix the state well enough that the first frames' state alone leaves
    # the distances within 4 u too (largest 1.4 mm; from a free quadratic the farthest
    # throws missed by 7-9 mm), and the most probable state still halves the rms miss
    assert np.all(old < 4 * u), old
    assert np.sqrt(np.mean(err ** 2)) < 0.75 * np.sqrt(np.mean(old ** 2))


def test_dem_made_labs_with_nothing_missing_say_so():
    from pipelines.diagnosis import run_diagnosis
    from pipelines.render_lab.hidden import dem_measurement_lab

    for seed in (1, 2):
        table, traj, truth = dem_measurement_lab(None, seed, throws_per_rpm=2,
                                                 rpms=(400, 550, 700))
        assert len(table) == 6 and table["distance_mm"].notna().all()
        # the vision's distance is the DEM flight's within a few mm
        m = table.set_index("run_id")["distance_mm"]
        tr = truth.set_index("run_id")["distance_mm"]
        assert np.all(np.abs(m - tr[m.index]) < 5.0)
        d = run_diagnosis(table, traj, Params())[0]
        assert d.status == "nothing_missing", d.verdict
