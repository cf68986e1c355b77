"""Air carried out of the throwing chamber: a prescribed plane turbulent jet (one-way coupling).

The spinning plate pumps air through the outlet slot; the stalks fly through that jet. The jet
is the self-similar plane jet of Rajaratnam (Turbulent Jets, 1976, ch. 2): centreline velocity
u_m = U0 min(1, 2.47 sqrt(b0 / s)) at distance s along the jet axis from the slot of width b0
(the potential core ends where 2.47 sqrt(b0/s) = 1), half-velocity width b_h = 0.10 s + b0/2,
Gaussian lateral profile u = u_m exp(-0.693 (n / b_h)^2). The jet lies in the x-z plane
(uniform across y, the slot's long direction) from the outlet (x0, z0) at ``angle_deg`` above
+x. Drag relative to the air is the quadratic law of ``quadratic_drag`` with a constant C_d.
"""
import math

from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def jet_velocity(U0, b0, x0, z0, angle_deg, px, pz):
    a = math.radians(angle_deg)
    dx, dz = math.cos(a), math.sin(a)
    rx, rz = px - x0, pz - z0
    s = rx * dx + rz * dz
    if s <= 0.0 or U0 == 0.0:
        return 0.0, 0.0
    n = -rx * dz + rz * dx
    um = U0 * min(1.0, 2.47 * math.sqrt(b0 / s))
    bh = 0.10 * s + 0.5 * b0
    u = um * math.exp(-0.693 * (n / bh) ** 2)
    return u * dx, u * dz


@njit(cache=True)
def body_air_jet(U0, b0, x0, z0, angle_deg, cd, rho_air, rho_p, kappa,
                 t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    ux, uz = jet_velocity(U0, b0, x0, z0, angle_deg, px, pz)
    vol = m / rho_p
    area = kappa * vol ** (2.0 / 3.0)
    rx, ry, rz = vx - ux, vy, vz - uz
    s = math.sqrt(rx * rx + ry * ry + rz * rz)
    k = -0.5 * rho_air * cd * area * s
    return k * rx, k * ry, k * rz, 0.0, 0.0, 0.0


EFFECT = Effect(
    name="air_jet", kind="body", kernel=body_air_jet,
    params=(Param("U0", 5.0, (0.0, 60.0), "m/s", "air speed at the outlet slot"),
            Param("b0", 0.03, (0.001, 0.5), "m", "slot width"),
            Param("x0", 0.0, (-10.0, 10.0), "m", "outlet x"),
            Param("z0", 0.0, (-10.0, 10.0), "m", "outlet z"),
            Param("angle_deg", 0.0, (-90.0, 90.0), "deg", "jet axis above +x"),
            Param("cd", 1.0, (0.0, 5.0), "", "drag coefficient"),
            Param("rho_air", 1.205, (0.0, 10.0), "kg/m^3", "air density"),
            Param("rho_p", 1090.0, (10.0, 1e4), "kg/m^3", "particle density"),
            Param("kappa", 1.395, (0.1, 5.0), "", "mean projected area / V^(2/3)")),
    description="air jet out of the throwing chamber (plane turbulent jet, Rajaratnam 1976) "
                "with quadratic drag relative to the air: one-way coupling",
    tests=("throw",))
