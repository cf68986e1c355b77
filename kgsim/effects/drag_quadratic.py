"""Quadratic (Newton) air drag on a tumbling stalk, relative to a uniform wind.

F = -1/2 rho_a C_d A |v_r| v_r with v_r = v - u_air (Crowe, Schwarzkopf, Sommerfeld & Tsuji,
Multiphase Flows with Droplets and Particles, 2nd ed. 2011, eq. 4.20). A tumbling body presents
on average its mean projected area, which for a convex body is S/4 (Cauchy's surface-area
formula); written A = kappa V^(2/3) with V = m / rho_p, so the kernel needs only the body's mass.
For the paper's medium stalk (cylinder D = 18.3 mm, L = 24 mm): S = 1905.8 mm^2,
V = 6312.6 mm^3, kappa = S / (4 V^(2/3)) = 1.395 (the default).

C_d is either a fitted constant (``cd_law = 0``) or the correlation of Haider & Levenspiel
(1989, Powder Technol. 58, 63-70, eq. 10 and Table 4) for non-spherical particles of
sphericity phi (``cd_law = 1``); phi = 0.868 for the medium stalk.
"""
import math

from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def cd_haider_levenspiel(re, phi):
    # Haider & Levenspiel (1989) eq. 10 with the coefficients of their eq. 11 (A, B, C, D of phi)
    if re <= 0.0:
        return 0.0
    a = math.exp(2.3288 - 6.4581 * phi + 2.4486 * phi * phi)
    b = 0.0964 + 0.5565 * phi
    c = math.exp(4.905 - 13.8944 * phi + 18.4222 * phi * phi - 10.2599 * phi ** 3)
    d = math.exp(1.4681 + 12.2584 * phi - 20.7322 * phi * phi + 15.8855 * phi ** 3)
    return 24.0 / re * (1.0 + a * re ** b) + c / (1.0 + d / re)


@njit(cache=True)
def body_quadratic_drag(cd, cd_law, phi, rho_air, mu_air, rho_p, kappa, ux, uy, uz,
                        t, m, px, py, pz, vx, vy, vz, wx, wy, wz, q0, q1, q2, q3):
    vol = m / rho_p
    area = kappa * vol ** (2.0 / 3.0)
    rx, ry, rz = vx - ux, vy - uy, vz - uz
    s = math.sqrt(rx * rx + ry * ry + rz * rz)
    c = cd
    if cd_law > 0.5:
        d_eq = (6.0 * vol / math.pi) ** (1.0 / 3.0)
        c = cd_haider_levenspiel(rho_air * s * d_eq / mu_air, phi)
    k = -0.5 * rho_air * c * area * s
    return k * rx, k * ry, k * rz, 0.0, 0.0, 0.0


EFFECT = Effect(
    name="quadratic_drag", kind="body", kernel=body_quadratic_drag,
    params=(Param("cd", 1.0, (0.0, 5.0), "", "drag coefficient (cd_law = 0)"),
            Param("cd_law", 0.0, (0.0, 1.0), "", "0: constant cd; 1: Haider-Levenspiel (1989)"),
            Param("phi", 0.868, (0.1, 1.0), "", "sphericity for the Haider-Levenspiel law"),
            Param("rho_air", 1.205, (0.0, 10.0), "kg/m^3", "air density, 20 C"),
            Param("mu_air", 1.81e-5, (1e-6, 1e-3), "Pa s", "air viscosity, 20 C"),
            Param("rho_p", 1090.0, (10.0, 1e4), "kg/m^3", "particle density (paper Table 1)"),
            Param("kappa", 1.395, (0.1, 5.0), "", "mean projected area / V^(2/3)"),
            Param("ux", 0.0, (-50.0, 50.0), "m/s", "uniform wind x"),
            Param("uy", 0.0, (-50.0, 50.0), "m/s", "uniform wind y"),
            Param("uz", 0.0, (-50.0, 50.0), "m/s", "uniform wind z")),
    description="quadratic air drag on a tumbling stalk (mean projected area S/4), "
                "constant C_d or Haider-Levenspiel law, relative to a uniform wind",
    tests=("throw", "bounce"))
