"""Air drag with a fitted law: F = -1/2 rho_a C_d A (|v_r| / v_ref)^(n - 2) |v_r| v_r.

A family that holds Newton's quadratic drag (n = 2, Crowe et al. 2011 eq. 4.20) and the linear
law (n = 1), and any exponent between, with C_d the coefficient at the reference speed v_ref:
the drag of a body whose C_d changes with the Reynolds number over the speeds of a throw
(C_d ~ Re^(n - 2) locally; e.g. the standard drag curve's intermediate regime, Clift, Grace &
Weber 1978 ch. 5, has n between 1 and 2). The area is the mean projected area of a tumbling
convex body, S / 4 = kappa V^(2/3) (as in ``quadratic_drag``).
"""
import math

from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def body_power_drag(cd, n, v_ref, rho_air, rho_p, kappa,
                    t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    vol = m / rho_p
    area = kappa * vol ** (2.0 / 3.0)
    s = math.sqrt(vx * vx + vy * vy + vz * vz)
    if s <= 0.0:
        return 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
    k = -0.5 * rho_air * cd * area * s * (s / v_ref) ** (n - 2.0)
    return k * vx, k * vy, k * vz, 0.0, 0.0, 0.0


EFFECT = Effect(
    name="power_drag", kind="body", kernel=body_power_drag,
    params=(Param("cd", 1.0, (0.0, 10.0), "", "drag coefficient at v_ref"),
            Param("n", 2.0, (0.5, 3.0), "", "exponent of the drag law (2: Newton, 1: linear)"),
            Param("v_ref", 3.0, (0.1, 50.0), "m/s", "reference speed"),
            Param("rho_air", 1.205, (0.0, 10.0), "kg/m^3", "air density, 20 C"),
            Param("rho_p", 1090.0, (10.0, 1e4), "kg/m^3", "particle density"),
            Param("kappa", 1.395, (0.1, 5.0), "", "mean projected area / V^(2/3)")),
    description="air drag with a fitted power law in speed (exponent n, C_d at v_ref)",
    tests=("throw",))
