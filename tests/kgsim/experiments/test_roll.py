"""The rolling-onset trial (kgsim.experiments.roll) against its ground truth.

The four-lobed medium stalk (core sphere and four lobes of r = 4.5 mm at d = 4.5 mm from the
axis) rests on two lobes; tipping over the downhill one against the CDT rolling torque
mu_r r* F_n of its contact (kgsim.contact.rolling.cdt_torque) needs
tan(theta) = (d sin 45 + mu_r r*) / (r + d cos 45), r* = r on steel: 0.414 + 0.586 mu_r.
"""
import math

import pytest

from kgsim.experiments import Params, simulate
from kgsim.experiments.roll import RollConfig, run_roll

D, R = 4.5, 4.5          # the medium template's lobe offset and radius (mm)


def tipping_deg(mu_r, r_star):
    a, h = D * math.sin(math.pi / 4), R + D * math.cos(math.pi / 4)
    return math.degrees(math.atan((a + mu_r * r_star) / h))


def test_the_onset_on_steel_follows_the_tipping_law_and_its_rolling_friction():
    on = {}
    for mu_r in (0.05, 0.35):
        rec = simulate("roll", {"surface": "steel"},
                       Params(stalk_steel_crf=mu_r, stalk_steel_csf=0.7), seed=3, quick=True)
        assert rec, rec
        on[mu_r] = rec.roll_onset_deg
        # the rigid tipping law within 0.6 deg (the DEM: 24.42 and 31.68 deg against 23.90
        # and 31.76; the contacts' overlap and the CDT's creep before the tip shift it)
        assert rec.roll_onset_deg == pytest.approx(tipping_deg(mu_r, R), abs=0.6)
        # the stalk rolled: it turned about its axis as far as it travelled (turn = travel/R)
        pv = rec.provenance
        turn, travel = pv["turn_deg"][-1], pv["travel_mm"][-1]
        assert turn > 20 and math.radians(turn) * 9.0 == pytest.approx(travel, rel=0.35)
    # the slope in mu_r: d tan / d mu_r = 0.543 in the DEM against the rigid 0.586
    slope = (math.tan(math.radians(on[0.35])) - math.tan(math.radians(on[0.05]))) / 0.30
    assert slope == pytest.approx(0.586, rel=0.12)


def test_a_stalk_whose_static_friction_is_below_the_onset_slides_and_fails():
    # rolling needs mu_s > tan(theta_roll) = 0.50 here; at 0.40 it slides at atan(0.40)
    rec = run_roll(RollConfig(surface="steel", start_deg=18.0, tilt_rate_deg_s=3.0),
                   Params(stalk_steel_crf=0.15, stalk_steel_csf=0.40), seed=1)
    assert not rec
    assert "slides instead of rolling" in rec.message
    ang = float(rec.message.split(" at ")[1].split(" deg")[0])
    # past the friction angle atan(0.40) = 21.80 deg by what the slide takes to cover the
    # arc of the 3 deg threshold from rest (0.57 deg at 3 deg/s)
    assert math.degrees(math.atan(0.40)) < ang < math.degrees(math.atan(0.40)) + 1.0


def test_on_stalk_rails_the_onset_rises_with_stalk_stalk_rolling_friction():
    # sphere on sphere of one radius: r* = r / 2, half the steel's slope (DEM: 0.274)
    lo = simulate("roll", {"surface": "stalk"}, Params(stalk_stalk_crf=0.01, stalk_stalk_csf=0.65),
                  seed=2, quick=True)
    hi = simulate("roll", {"surface": "stalk"}, Params(stalk_stalk_crf=0.20, stalk_stalk_csf=0.65),
                  seed=2, quick=True)
    assert lo and hi
    slope = (math.tan(math.radians(hi.roll_onset_deg))
             - math.tan(math.radians(lo.roll_onset_deg))) / 0.19
    assert slope == pytest.approx(0.293, rel=0.25)
    # above the flat-support tipping law: the free stalk's lobes rest on the rails' rounded
    # tops, not on a plane (the DEM: 23.9-24.2 deg against 22.6 at 0.01)
    assert 0.5 < lo.roll_onset_deg - tipping_deg(0.01, R / 2) < 2.5
