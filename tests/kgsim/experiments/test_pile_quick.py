"""The quick stacking configuration: a real pile, measured by the lab's pile code.

One quick DEM pile (about 20-30 s on two cores, cached filling) at the paper's calibrated set.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from kgsim.experiments import Params, simulate
from kgsim.experiments.pile import QUICK, PileConfig, _fill_key, pile_photo
from kgvision.errors import UserError
from kgvision.measure.pile import measure_pile


@pytest.fixture(scope="module")
def quick_pile():
    return simulate("pile", {}, Params(), seed=0, quick=True)


def test_quick_pile_is_a_real_pile_at_rest(quick_pile):
    rec = quick_pile
    assert rec, str(rec)
    pv = rec.provenance
    assert pv["at_rest"] and pv["n_in_funnel"] == 0
    # a heap, not a layer: its top stands several stalk diameters (8-10 mm) high and its
    # flanks slope; the old quick bench (60 stalks) gave 6 deg and ~25 mm
    assert max(rec.profile_h) > 40.0
    assert 12.0 < pv["angle_views_mean_deg"] < 35.0
    assert 12.0 < rec.angle_deg < 35.0
    # the funnel empties in about half a second (0.42-0.88 s over the campaign's box)
    assert 0.2 < pv["funnel_empty_s"] < 1.5
    # the front-view numbers are the lab code's on the rendered silhouette
    img = pv["image"]
    m = measure_pile(img, polarity=-1)
    assert m.angle_left_deg == pytest.approx(pv["front_view"]["angle_left_deg"], abs=1e-9)
    assert m.angle_right_deg == pytest.approx(pv["front_view"]["angle_right_deg"], abs=1e-9)
    v = np.array([[w["angle_left_deg"], w["angle_right_deg"]] for w in pv["views"]])
    assert pv["angle_views_mean_disc_deg"] == pytest.approx(float(np.mean(v.mean(axis=1))))
    assert len(pv["views"]) >= QUICK.views // 4
    # the estimator the stacking step compares with a lab is the mean of the angles that a DEM
    # lab's photos of this pile have as truth (kg synth --from-dem writes one photo per view)
    from pipelines.render_lab.from_dem import DemPileProfile
    truth = [0.5 * (p.angle_left_deg + p.angle_right_deg) for p in DemPileProfile.views_of(rec)]
    assert pv["angle_views_mean_deg"] == pytest.approx(float(np.mean(truth)), abs=1e-9)


def test_quick_photo_keeps_only_what_lies_below_the_outlet(quick_pile):
    c, r = quick_pile.provenance["final_state"]["centres"], quick_pile.provenance["final_state"]["radii"]
    img, mask, _ = pile_photo(c, r, QUICK)
    # top of the silhouette (rows from the top) below the outlet row
    rows = np.flatnonzero(mask.any(axis=1))
    top_mm = (mask.shape[0] - rows.min()) * QUICK.mm_per_px - 10.0
    assert top_mm <= QUICK.outlet_above_plate_mm + 1e-6


def test_filling_key_holds_every_lever_that_changes_the_filling():
    """A cached filling is reused only for the same filling: the key is the same for equal
    configs and changes with each quick lever, the skin and the seed."""
    assert _fill_key(PileConfig(), 0, Params()) == _fill_key(PileConfig(), 0, Params())
    kq = _fill_key(QUICK, 0, Params())
    assert kq["dt_fraction"] == QUICK.dt_fraction and kq["settle"] == QUICK.fill_settle_s
    lifted = dataclasses.replace(QUICK, lift_speed_mm_s=100.0, lift_from_mm=10.0,
                                 stiffness_scale=0.25)
    kl = _fill_key(lifted, 0, Params())
    assert kl["fill_outlet_mm"] == 10.0 and kl["stiffness_scale"] == 0.25
    for change in ({"stiffness_scale": 0.25}, {"dt_fraction": QUICK.dt_fraction / 2},
                   {"skin_mm": QUICK.skin_mm * 2}):
        other = _fill_key(dataclasses.replace(QUICK, **change), 0, Params())
        assert other != kq, change
    assert _fill_key(QUICK, 1, Params()) != kq


@pytest.mark.parametrize("kw,what", [({"stiffness_scale": 0.0}, "stiffness_scale"),
                                     ({"stiffness_scale": 1.5}, "stiffness_scale"),
                                     ({"base_radius_mm": 20.0}, "base_radius_mm"),
                                     ({"lift_speed_mm_s": 50.0, "lift_from_mm": 80.0}, "lift_from_mm")])
def test_bad_quick_levers_are_user_errors(kw, what):
    with pytest.raises(UserError, match=what):
        dataclasses.replace(PileConfig(), **kw)


def test_soft_stalk_lengthens_the_step_as_one_over_sqrt_g():
    from kgsim.experiments.pile import _bench
    from kgsim.experiments._engine import template
    b1 = _bench(PileConfig(), Params(), gate=False)
    b2 = _bench(dataclasses.replace(PileConfig(), stiffness_scale=0.25), Params(), gate=False)
    for b in (b1, b2):
        b.add_clump(template("semi"), (0.0, 0.0, 0.5))
    # Rayleigh time ~ R sqrt(rho / G) (EDEM; Li et al. 2005): G / 4 doubles it
    assert b2.scene.rayleigh_time() / b1.scene.rayleigh_time() == pytest.approx(2.0, rel=1e-9)
    assert math.isclose(b1.scene.materials.materials["steel"].shear_modulus,
                        b2.scene.materials.materials["steel"].shear_modulus)
