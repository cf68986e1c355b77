"""The coverage interval of a normal plus a rectangular term (GUM Supplement 1's way) against
a Monte Carlo draw of the same sum, and the bounce e interval built from it."""
import math

import numpy as np
import pytest

from pipelines.models import CONTACT_HALF_MM, CONTACT_U_MM, bounce_e_interval
from pipelines.uncertainty import coverage_halfwidth


@pytest.mark.parametrize("sigma,a", [(1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.3, 2.0),
                                     (2.0, 0.5)])
def test_halfwidth_holds_95_percent_of_a_monte_carlo_sum(sigma, a):
    rng = np.random.default_rng(7)
    n = 400_000
    x = sigma * rng.standard_normal(n) + rng.uniform(-a, a, n)
    h = coverage_halfwidth(sigma, a)
    # the Monte Carlo's own 95 % quantile of |x| to within its sampling error (~0.3 %)
    assert h == pytest.approx(np.quantile(np.abs(x), 0.95), rel=0.01)
    u = math.hypot(sigma, a / math.sqrt(3))
    assert 0.95 * math.sqrt(3) * u - 1e-9 <= h <= 1.959964 * u + 1e-9


def test_bounce_e_interval_is_the_normal_one_without_a_contact_term_and_shorter_with():
    assert CONTACT_HALF_MM == pytest.approx(math.sqrt(3) * CONTACT_U_MM)
    u, h = bounce_e_interval(0.6, 0.002, 350.0, 126.0)
    c = 0.6 / 2 * (1 / 126.0 - 1 / 350.0)
    assert u == pytest.approx(math.hypot(0.002, c * CONTACT_U_MM))
    assert 1.9 * u < h < 1.96 * u
    u0, h0 = bounce_e_interval(0.6, 0.0, 350.0, 126.0)
    assert h0 == pytest.approx(0.95 * math.sqrt(3) * u0, rel=1e-6)
    assert all(math.isnan(v) for v in bounce_e_interval(0.6, 0.002, -1.0, 126.0))


def test_second_bounce_interval_is_the_first_bounces_construction():
    from pipelines.models import second_bounce_intervals

    (uh, hh), (ue, he) = second_bounce_intervals(60.0, 0.05, 0.55, 0.001, 198.0)
    # H2: the vision's u and the second contact's height (rectangular), one for one
    assert uh == pytest.approx(math.hypot(0.05, CONTACT_U_MM))
    assert hh == pytest.approx(coverage_halfwidth(0.05, CONTACT_HALF_MM))
    assert 0.95 * math.sqrt(3) * uh < hh < 1.96 * uh
    # e2: exactly the first bounce's e interval through the second fall and rebound
    assert (ue, he) == pytest.approx(bounce_e_interval(0.55, 0.001, 198.0, 60.0))
    # without the second fall: H2's interval alone
    (uh2, _), (ue2, he2) = second_bounce_intervals(60.0, 0.05, 0.55, 0.001, math.nan)
    assert uh2 == pytest.approx(uh) and math.isnan(ue2) and math.isnan(he2)
