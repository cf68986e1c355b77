"""Cohesion between wet stalks: simplified JKR (LIGGGHTS ``cohesion sjkr``).

An attractive normal force F = k_c A proportional to the contact area, with k_c the cohesion
energy density [J/m^3] (LIGGGHTS 3.x documentation, gran cohesion sjkr). For two spheres at
overlap delta the intersection circle has a^2 = 2 R* delta to first order, so A = 2 pi R* delta.
Wet plant material sticks through liquid films; k_c of order 1e3 to 1e5 J/m^3 covers moist
biomass reported in DEM calibrations.
"""
import math

from numba import njit

from kgsim.effects import Effect, Param


@njit(cache=True)
def normal_cohesion_sjkr(k_coh, walls, delta, vn, Rstar, Estar, wall):
    if wall != 0 and walls < 0.5:
        return 0.0
    return -k_coh * 2.0 * math.pi * Rstar * delta


EFFECT = Effect(
    name="cohesion", kind="normal", kernel=normal_cohesion_sjkr,
    params=(Param("k_coh", 1e4, (0.0, 1e7), "J/m^3", "cohesion energy density"),
            Param("walls", 1.0, (0.0, 1.0), "", "1: also particle-wall contacts")),
    description="cohesion of wet stalks, simplified JKR: F = k_c * contact area",
    tests=("pile", "bounce", "slope"))
