"""Magnus lift on a spinning stalk: F = c_m (3/4) rho_a V (omega x v_r).

Rubinow & Keller (1961, J. Fluid Mech. 11, 447) give F = pi a^3 rho (omega x v) for a sphere of
radius a at low Reynolds number, i.e. (3/4) rho V (omega x v); ``c_m`` scales it for other
shapes and Reynolds numbers. Not a diagnosis candidate: it is there so a lab can be made with
an effect the candidate library does not hold.
"""
from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def body_magnus(c_m, rho_air, rho_p, t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    k = c_m * 0.75 * rho_air * m / rho_p
    return k * (wy * vz - wz * vy), k * (wz * vx - wx * vz), k * (wx * vy - wy * vx), 0.0, 0.0, 0.0


EFFECT = Effect(
    name="magnus_lift", kind="body", kernel=body_magnus,
    params=(Param("c_m", 1.0, (0.0, 50.0), "", "multiplier of the Rubinow-Keller lift"),
            Param("rho_air", 1.205, (0.0, 10.0), "kg/m^3", "air density"),
            Param("rho_p", 1090.0, (10.0, 1e4), "kg/m^3", "particle density")),
    description="Magnus lift on a spinning stalk (Rubinow & Keller 1961)",
    tests=("throw",))
