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
is; q = 1 is the form this family had before q was fitted. Gaussian across the axis with
half-velocity half-width b_h = w + S s, u = u_m exp(-0.693 (n / b_h)^2): linear spreading at
the rate S, fitted. A free jet's far field spreads at S ~ 0.1 (Pope eq. 5.8: 0.094 round,
0.10 plane); within its first outlet widths, around the potential core and in a flow a duct
or a wall still guides, the shear layers have not yet reached the axis and the width stays
near the outlet's (Rajaratnam 1976 ch. 2; Pope sec. 5.2): S -> 0. With S held at 0.1 a narrow
flow that does not spread can only be followed by a faster, narrower jet (core speed traded
against width), which predicts the flight past the outlet wrongly.
The flow blows along +x from the outlet at the origin; drag relative to the air is quadratic
with a constant C_d (as in ``air_jet``: one-way coupling).

The strength is fitted as K = U0^2 w, the jet's kinematic momentum flux per unit length of
the slot up to a constant (for the Gaussian profile the integral of u^2 across the jet is
U0^2 w sqrt(pi / (2 ln 2)); a free jet conserves it, Pope 2000 sec. 5.4), not as U0: a stalk
that crosses a narrow jet takes from it an impulse that grows with U0^2 times the width it
crosses, so in (U0, w) the data leave a curved valley U0^2 w ~ const along which a fit
stalls at the narrow, fast end; in (K, w) the valley runs along w, and the coarse scan of
each parameter with the others held (``pipelines.diagnose.fit_model``) moves along it at a
fixed momentum. The core speed is U0 = sqrt(K / w).
"""
import math

from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def body_outlet_jet(K, L, w, cd, q, S, rho_air, rho_p, kappa,
                    t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    ux = 0.0
    if px > 0.0 and K > 0.0:
        U0 = math.sqrt(K / max(w, 1e-9))
        Lh = max(L, 1e-6)
        if q < 1e-6:
            um = U0 * math.exp(-0.6931471805599453 * px / Lh)   # the limit q -> 0
        else:
            # u_m(L) = U0 / 2 for every q
            um = U0 * (1.0 + (2.0 ** q - 1.0) * px / Lh) ** (-1.0 / q)
        bh = w + S * px
        ux = um * math.exp(-0.693 * (pz / bh) ** 2)
    vol = m / rho_p
    area = kappa * vol ** (2.0 / 3.0)
    rx, ry, rz = vx - ux, vy, vz
    s = math.sqrt(rx * rx + ry * ry + rz * rz)
    k = -0.5 * rho_air * cd * area * s
    return k * rx, k * ry, k * rz, 0.0, 0.0, 0.0


EFFECT = Effect(
    name="outlet_jet", kind="body", kernel=body_outlet_jet,
    params=(Param("K", 1.0, (0.0, 50.0), "m^3/s^2", "U0^2 w: the jet's momentum flux per "
                  "unit slot length (U0 the air speed at the outlet)"),
            Param("L", 0.3, (0.01, 5.0), "m", "distance at which the speed halves"),
            Param("w", 0.03, (0.005, 0.5), "m", "half-velocity half-width at the outlet"),
            Param("cd", 1.0, (0.0, 5.0), "", "drag coefficient"),
            Param("q", 1.0, (0.0, 2.0), "", "inverse exponent of the centreline speed's "
                  "decay (1 round jet, 2 plane jet, 0 exponential)"),
            Param("S", 0.1, (0.0, 0.25), "", "spreading rate of the half-width (0.1 a free "
                  "jet's far field, 0 a flow that keeps the outlet's width)"),
            Param("rho_air", 1.205, (0.0, 10.0), "kg/m^3", "air density"),
            Param("rho_p", 1090.0, (10.0, 1e4), "kg/m^3", "particle density"),
            Param("kappa", 1.395, (0.1, 5.0), "", "mean projected area / V^(2/3)")),
    description="outlet air flow with fitted core speed, decay length, decay law, "
                "width and spreading rate (power-law decay, Gaussian profile), quadratic drag "
                "relative to it",
    tests=("throw",))
