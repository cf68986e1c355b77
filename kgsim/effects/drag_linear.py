"""Linear (Stokes-like) air drag: F = -m b (v - u_air).

Stokes' law F = 3 pi mu d v (Stokes 1851) is linear in the relative velocity; for a 20 mm stalk
in air it is far too weak (b = 3 pi mu d / m ~ 5e-4 1/s), so here the linear law is a
phenomenological candidate with a fitted rate b [1/s]: the form a residual would take if the
loss grew with speed but not with its square.
"""
from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def body_linear_drag(b, ux, uy, uz, t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    k = -m * b
    return k * (vx - ux), k * (vy - uy), k * (vz - uz), 0.0, 0.0, 0.0


EFFECT = Effect(
    name="linear_drag", kind="body", kernel=body_linear_drag,
    params=(Param("b", 0.1, (0.0, 10.0), "1/s", "linear drag rate"),
            Param("ux", 0.0, (-50.0, 50.0), "m/s", "uniform wind x"),
            Param("uy", 0.0, (-50.0, 50.0), "m/s", "uniform wind y"),
            Param("uz", 0.0, (-50.0, 50.0), "m/s", "uniform wind z")),
    description="linear (Stokes-like) drag with a fitted rate b, relative to a uniform wind",
    tests=("throw",))
