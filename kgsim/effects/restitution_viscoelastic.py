"""Velocity-dependent restitution of viscoelastic spheres.

For viscoelastic (Kuwabara-Kono / Brilliantov et al. 1996) Hertz contacts the restitution
falls with impact speed: e(v) = 1 - C1 x^(1/5) + C2 x^(2/5) + ..., x = (beta v) with
C1 = 1.15344, C2 = 0.79826 (Schwager & Poeschel, Phys. Rev. E 57, 650 (1998), eq. 30; Ramirez
et al., Phys. Rev. E 60, 4465 (1999)). The two-term series is valid while x^(1/5) < C1/(2 C2),
so x is capped there. To keep the input coefficient meaningful, the law scales it: the contact
uses e_in g(x_ref v / v_ref) / g(x_ref), i.e. e_in is the restitution at the reference impact
speed v_ref (2.62 m/s, a 350 mm drop, the paper's calibration height) and x_ref sets how fast
e changes with speed (x_ref = 0: constant e).
"""
from numba import njit

from kgsim.effects import Effect, Param

_C1 = 1.15344
_C2 = 0.79826
_XMAX = (_C1 / (2.0 * _C2)) ** 5


@njit(cache=True)
def _g(x):
    x = min(max(x, 0.0), _XMAX)
    r = x ** 0.2
    return 1.0 - _C1 * r + _C2 * r * r


@njit(cache=True)
def restitution_viscoelastic(x_ref, v_ref, walls_only, e, vn0, delta, Rstar, mstar, wall):
    if x_ref <= 0.0 or (walls_only > 0.5 and wall == 0):
        return e
    return min(e * _g(x_ref * abs(vn0) / v_ref) / _g(x_ref), 1.0)


EFFECT = Effect(
    name="viscoelastic_restitution", kind="restitution", kernel=restitution_viscoelastic,
    params=(Param("x_ref", 0.02, (0.0, _XMAX), "", "beta v_ref of the viscoelastic series"),
            Param("v_ref", 2.62, (0.01, 50.0), "m/s", "impact speed at which e = e_in"),
            Param("walls_only", 0.0, (0.0, 1.0), "", "1: only particle-wall contacts")),
    description="restitution falling with impact speed, viscoelastic law "
                "(Schwager & Poeschel 1998) scaled to the input e at v_ref",
    tests=("bounce", "pile", "throw"))
