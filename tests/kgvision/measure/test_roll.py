"""The rolling onset measured from a video of a marked stalk (kgvision.measure.roll) against
the synthetic video's truth (kgvision.synth: the plate angle where the turn passes 3 deg)."""
import numpy as np
import pytest

from kgvision.measure.roll import measure_roll_video
from kgvision.synth import RollCamera, render_roll_video, roll_motion


def _video(onset, surface, slides=False, seed=3):
    m = roll_motion(onset, rate_dps=2.0, start_deg=onset - 3.0, pre_s=0.3, post_s=0.6,
                    slides=slides)
    frames = list(render_roll_video(m, surface, 18.3, RollCamera(), np.random.default_rng(seed)))
    return m, frames


@pytest.mark.parametrize("surface,onset", [("steel", 26.3), ("stalk", 24.7)])
def test_the_onset_of_rolling_is_measured_to_a_tenth_of_a_degree(surface, onset):
    m, frames = _video(onset, surface)
    rec = measure_roll_video(frames, 30.0, "r1", {"surface": surface})
    assert rec, rec
    truth = float(np.interp(m.t_onset_s, m.t_s, m.plate_angle_deg))
    assert truth == pytest.approx(onset, abs=1e-6)
    assert rec.roll_onset_deg == pytest.approx(truth, abs=0.1)
    assert 0.005 < rec.roll_onset_deg_u < 0.1
    assert rec.to_row()["test"] == "roll" and rec.conditions == {"surface": surface}


def test_a_stalk_that_slides_or_never_moves_is_a_failure_with_its_reason():
    _, frames = _video(22.0, "steel", slides=True)
    res = measure_roll_video(frames, 30.0, "s1")
    assert not res and "slides instead of rolling" in res.message
    # the plate tilts, the stalk stays put: never rolls
    still = roll_motion(40.0, rate_dps=2.0, start_deg=20.0, pre_s=0.3, post_s=0.0)
    short = [f for f, _ in zip(render_roll_video(still, "steel", 18.3, RollCamera(),
                                                 np.random.default_rng(1)), range(40))]
    res = measure_roll_video(short, 30.0, "s2")
    assert not res and "never rolls" in res.message
