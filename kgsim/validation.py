"""Small reference problems with known answers, shared by the tests and docs/kgsim.md.

impact(...) runs a head-on normal impact (sphere on a steel plane, or sphere on an equal free
sphere) in the engine, without gravity, and returns the rebound ratio, the contact duration and
the same two numbers from an independent solve_ivp integration of the 1-D contact ODE.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp

from kgsim.geometry import Plane
from kgsim.materials import Interaction, MaterialSet, STALK, STEEL
from kgsim.scene import Scene
from kgsim.shapes import sphere_template


def one_pair_materials(e: float, mu: float = 0.0, mur: float = 0.0, rolling: str = "cdt") -> MaterialSet:
    ms = MaterialSet(rolling=rolling)
    ms.add(STALK).add(STEEL)
    for a, b in (("stalk", "stalk"), ("stalk", "steel"), ("steel", "steel")):
        ms.set_pair(a, b, Interaction(e, mu, mur))
    return ms


def hertz_duration(mstar: float, Rstar: float, Estar: float, v: float) -> float:
    # t_c = 2.87 (m*^2 / (R* E*^2 v))^(1/5) (Johnson 1985, Contact Mechanics, eq. 11.24)
    return 2.87 * (mstar ** 2 / (Rstar * Estar ** 2 * v)) ** 0.2


def ode_reference(e: float, Estar: float, Rstar: float, mstar: float, v0: float) -> tuple[float, float]:
    """Rebound ratio and contact duration of m* x'' = -4/3 E* sqrt(R*) x^1.5 - gamma(x) x'
    (the EDEM damping), integrated directly in SI units (Radau, rtol 1e-10)."""
    le = math.log(e) if e < 1 else 0.0
    beta = le / math.sqrt(le * le + math.pi ** 2)

    def rhs(t, y):
        d = max(y[0], 0.0)
        Sn = 2 * Estar * math.sqrt(Rstar * d)
        g = -2 * math.sqrt(5 / 6) * beta * math.sqrt(Sn * mstar)
        return [y[1], (-(4 / 3) * Estar * math.sqrt(Rstar) * d ** 1.5 - g * y[1]) / mstar]

    def leave(t, y):
        return y[0]
    leave.terminal, leave.direction = True, -1
    x0 = 1e-12 * v0
    sol = solve_ivp(rhs, (0.0, 1.0), [x0, v0], method="Radau", rtol=1e-10, atol=1e-16, events=leave)
    return -sol.y_events[0][0][1] / v0, float(sol.t_events[0][0])


def impact(e: float, target: str = "plate", v0: float = 1.0, R: float = 0.0045, steps_per_contact: float = 200.0):
    """Engine impact. Returns dict(ratio, duration, ode_ratio, ode_duration, hertz_duration, dt)."""
    ms = one_pair_materials(e)
    st, sl = ms.materials["stalk"], ms.materials["steel"]
    from kgsim.contact.normal import effective_moduli
    tpl = sphere_template(R)
    m = tpl.mass(st.density)
    if target == "plate":
        Es, _ = effective_moduli(st.youngs_modulus, st.poisson, st.shear_modulus,
                                 sl.youngs_modulus, sl.poisson, sl.shear_modulus)
        Rs, mstar = R, m
    else:
        Es, _ = effective_moduli(st.youngs_modulus, st.poisson, st.shear_modulus,
                                 st.youngs_modulus, st.poisson, st.shear_modulus)
        Rs, mstar = R / 2, m / 2
    tc = hertz_duration(mstar, Rs, Es, v0)
    dt = tc / steps_per_contact
    sc = Scene(ms, dt=dt, gravity=(0.0, 0.0, 0.0))
    gap = 0.5 * v0 * dt
    if target == "plate":
        sc.add_wall(Plane((0, 0, 0), (0, 0, 1), "steel"))
        sc.add_body(tpl, (0, 0, R + gap), velocity=(0, 0, -v0))
    else:
        # equal spheres approaching each other at v0/2 each: relative speed v0
        sc.add_body(tpl, (0, 0, -R - gap / 2), velocity=(0, 0, v0 / 2))
        sc.add_body(tpl, (0, 0, R + gap / 2), velocity=(0, 0, -v0 / 2))
    touching = []

    def gap_of(s):
        z = s.positions[:, 2]
        return (z[0] - R) if target == "plate" else (z[1] - z[0] - 2 * R)

    def rec(s):
        touching.append(gap_of(s) < 0)
    nsteps = int(3 * steps_per_contact)
    sc.run_steps(nsteps, rec, 1)
    t = np.array(touching)
    if t[-1]:
        raise RuntimeError("impact: contact did not end")
    k = np.nonzero(t)[0]
    # contact duration: number of steps in contact, refined by linear interpolation of the gap
    duration = (k[-1] - k[0] + 1) * dt
    if target == "plate":
        ratio = sc.velocities[0, 2] / v0
    else:
        ratio = (sc.velocities[1, 2] - sc.velocities[0, 2]) / v0
    ode_ratio, ode_t = ode_reference(e, Es, Rs, mstar, v0)
    return {"ratio": float(ratio), "duration": float(duration), "ode_ratio": float(ode_ratio),
            "ode_duration": ode_t, "hertz_duration": tc, "dt": dt, "scene": sc}
