"""An outlet air flow as a family: core speed, decay length, decay law and width fitted.

The library's ``air_jet`` is one fixed shape (Rajaratnam's plane jet from a 30 mm slot: the
speed halves 0.73 m from the outlet). A real outlet flow may decay faster or slower, or be
wider, so this family lets the data set the shape. Centreline speed

    u_m = U0 (1 + (2^q - 1) s / L)^(-1/q),

the self-similar power-law decay from a virtual origin, u_m ~ (s - s_0)^(-1/q) (Pope 2000,
Turbulent Flows, sec. 5.1-5.2 and Table 5.1: 1/q = 1 for a round jet's far field, eq. 5.6;
1/q = 1/2 for a plane jet, sec. 5.4 and Rajaratnam 1976 ch. 2), with the virtual origin and the
decay constant folded into L, the distance at which the speed halves, for any q. The inverse
decay exponent q is fitted: a flow that loses its momentum faster than a free jet (a short
duct's outlet flow mixing out, a jet against a counter-flow) has q < 1, and as q goes to 0 the
law tends to the exponential U0 exp(-ln 2 s / L) ((1 + q x)^(-1/q) -> exp(-x)), which q = 0
is; q = 1 is the form this family had before q was fitted. Gaussian across the axis with half-velocity half-width
b_h = w + 0.1 s (linear spreading, Pope eq. 5.8, S ~ 0.1), u = u_m exp(-0.693 (n / b_h)^2).
The flow blows along +x from the outlet at the origin; drag relative to the air is quadratic
with a constant C_d (as in ``air_jet``: one-way coupling).
"""
import math

from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def body_outlet_jet(U0, L, w, cd, q, rho_air, rho_p, kappa,
                    t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    ux = 0.0
    if px > 0.0 and U0 > 0.0:
        Lh = max(L, 1e-6)
        if q < 1e-6:
            um = U0 * math.exp(-0.6931471805599453 * px / Lh)   # the limit q -> 0
        else:
            # u_m(L) = U0 / 2 for every q
            um = U0 * (1.0 + (2.0 ** q - 1.0) * px / Lh) ** (-1.0 / q)
        bh = w + 0.10 * px
        ux = um * math.exp(-0.693 * (pz / bh) ** 2)
    vol = m / rho_p
    area = kappa * vol ** (2.0 / 3.0)
    rx, ry, rz = vx - ux, vy, vz
    s = math.sqrt(rx * rx + ry * ry + rz * rz)
    k = -0.5 * rho_air * cd * area * s
    return k * rx, k * ry, k * rz, 0.0, 0.0, 0.0


EFFECT = Effect(
    name="outlet_jet", kind="body", kernel=body_outlet_jet,
    params=(Param("U0", 5.0, (0.0, 60.0), "m/s", "air speed at the outlet"),
            Param("L", 0.3, (0.01, 5.0), "m", "distance at which the speed halves"),
            Param("w", 0.03, (0.005, 0.5), "m", "half-velocity half-width at the outlet"),
            Param("cd", 1.0, (0.0, 5.0), "", "drag coefficient"),
            Param("q", 1.0, (0.0, 2.0), "", "inverse exponent of the centreline speed's "
                  "decay (1 round jet, 2 plane jet, 0 exponential)"),
            Param("rho_air", 1.205, (0.0, 10.0), "kg/m^3", "air density"),
            Param("rho_p", 1090.0, (10.0, 1e4), "kg/m^3", "particle density"),
            Param("kappa", 1.395, (0.1, 5.0), "", "mean projected area / V^(2/3)")),
    description="outlet air flow with fitted core speed, decay length, decay law and "
                "width (power-law decay, Gaussian profile), quadratic drag relative to it",
    tests=("throw",))
