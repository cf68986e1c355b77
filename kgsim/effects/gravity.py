"""Uniform gravity: F = m g on every free body."""
from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def body_gravity(gx, gy, gz, t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    return m * gx, m * gy, m * gz, 0.0, 0.0, 0.0


EFFECT = Effect(
    name="gravity", kind="body", kernel=body_gravity,
    params=(Param("gx", 0.0, (-100.0, 100.0), "m/s^2"), Param("gy", 0.0, (-100.0, 100.0), "m/s^2"),
            Param("gz", -9.81, (-100.0, 100.0), "m/s^2", "standard gravity 9.81 m/s^2 downwards")),
    description="uniform gravitational acceleration g",
    tests=("bounce", "slope", "pile", "throw"), default_on=True)
