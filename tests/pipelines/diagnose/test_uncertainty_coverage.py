"""The measured u of the throw observables against the truth of held-out labs (seconds).

``pipelines.heldout`` draws labs with a filmed lab's errors (centroid noise, a tumbling
wobble, misplaced lines, a scale error) at the measurement level; seeds 1900-2012 are used neither
where the error model was chosen (500-539) nor by bench/diagnosis_coverage.py (700-1099)."""
import math

import numpy as np
import pandas as pd

from kgsim.experiments import Params
from pipelines.heldout import heldout_lab
from pipelines.models import lab_model
from pipelines.uncertainty import quantity_group, station_type_b


def _z(effects, setups, seeds):
    rows = []
    for i, eff in enumerate(effects):
        for j, su in enumerate(setups):
            for k in seeds:
                # a seed draws the folder's lines and scale whatever the effect and set-up:
                # one seed per folder keeps the folders independent
                seed = 1900 + 100 * i + 10 * j + k
                table, traj, truth = heldout_lab(eff, su, seed)
                obs, _ = lab_model((table, traj), Params())
                tr = truth.set_index("run_id")
                for _, r in obs.iterrows():
                    rid = r["condition"].split("run=")[-1]
                    if r["quantity"] in tr.columns and np.isfinite(tr.loc[rid, r["quantity"]]):
                        rows.append({"group": quantity_group("throw", r["quantity"]), "eff": eff,
                                     "z": (r["mean"] - tr.loc[rid, r["quantity"]]) / r["u"]})
    return pd.DataFrame(rows)


def test_throw_intervals_cover_the_truth_of_held_out_labs():
    """12 independent labs (nothing and drag, set-ups a and c, three seeds each): per group
    of observables the 95 % intervals hold the true value 85-100 % of the time, with
    an rms z of 0.5-1.3 (neither far too small a u, as the pixel error alone gave: 59-87 %
    covered, nor a huge one). The drag labs' distances, whose quadratic fit overshoots the
    landing, are covered too (53 % before the lack-of-fit term)."""
    df = _z((None, "drag"), "ac", range(3))
    for g, d in df.groupby("group"):
        cov = np.mean(np.abs(d["z"]) <= 1.96)
        rms = math.sqrt(np.mean(d["z"] ** 2))
        assert len(d) >= 40, (g, len(d))
        assert 0.85 <= cov <= 1.0, (g, cov)
        assert 0.5 <= rms <= 1.3, (g, rms)
    drag = df[(df["group"] == "throw:distance_mm") & (df["eff"] == "drag")]
    assert np.mean(np.abs(drag["z"]) <= 1.96) >= 0.85


def test_station_type_b_is_the_error_a_scale_and_a_line_make():
    """A parabola read with the scale 0.5 % off and the outlet line 2 px off: the height at the
    station moves by eps (h - slope x) + slope * line, as station_type_b's terms say (with
    its stated u replaced by these errors)."""
    g, vx, vy, drop = 9.81e-3, 2500.0, 600.0, 300.0           # mm/ms^2 -> mm, mm/s

    def h_at(X, eps=0.0, shift_mm=0.0):
        # the lab reads x' = (1 + eps) x - shift, y' = (1 + eps) y; its station is at x' = X
        xt = (X + shift_mm) / (1 + eps)
        t = xt / vx
        y = vy * t - 0.5 * 9810.0 * t * t
        return (1 + eps) * (y + drop)

    X = 800.0
    t = X / vx
    h = vy * t - 0.5 * 9810.0 * t * t + drop
    slope = (vy - 9810.0 * t) / vx
    eps, shift = 5e-3, 2 * 1.6
    assert abs((h_at(X, eps) - h) - eps * (h - slope * X)) < 0.05 * abs(eps * (h - slope * X))
    assert abs((h_at(X, 0.0, shift) - h) - slope * shift) < 0.02 * abs(slope * shift)
    # the function's own variances: the same terms at its stated sizes
    vh, vt = station_type_b(h, slope, X, vx, 1.6)
    line = 0.5 / math.sqrt(3) * 1.6
    assert math.isclose(vh, line ** 2 * (1 + slope ** 2) + (1e-3 * (h - slope * X)) ** 2)
    assert math.isclose(vt, (line / vx) ** 2 + (1e-3 * X / vx) ** 2)
    del g
