"""Restitution as a fitted function of impact speed: e(v) = e_in (v / v_ref)^(-a).

The data set the form's one exponent: a > 0 falls with impact speed (viscoelastic or plastic
losses; the elastic-plastic models of Thornton 1997 and Johnson 1985, sec. 11.5, fall as
v^(-1/4) well above yield), a < 0 rises (adhesion at slow impacts), a = 0 is the constant e.
e_in is the calibrated restitution, which it keeps at v_ref (2.62 m/s, a 350 mm drop, the
paper's calibration height); e is capped at 1.
"""
from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def restitution_power(a, v_ref, walls_only, e, vn0, delta, Rstar, mstar, wall):
    if a == 0.0 or (walls_only > 0.5 and wall == 0):
        return e
    v = max(abs(vn0), 1e-3)
    return min(e * (v / v_ref) ** (-a), 1.0)


EFFECT = Effect(
    name="power_restitution", kind="restitution", kernel=restitution_power,
    params=(Param("a", 0.0, (-1.0, 1.0), "", "exponent: e ~ v^(-a)"),
            Param("v_ref", 2.62, (0.01, 50.0), "m/s", "impact speed at which e = e_in"),
            Param("walls_only", 0.0, (0.0, 1.0), "", "1: only particle-wall contacts")),
    description="restitution as a power of the impact speed, exponent fitted",
    tests=("bounce", "pile", "throw"))
