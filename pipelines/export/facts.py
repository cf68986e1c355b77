"""What the exporters take from kgsim: materials, the four stalk templates, time steps.

Everything is read from kgsim at export time, so an exported file can never disagree with the
model that was calibrated:

* materials: ``kgsim.materials.STALK`` / ``STEEL`` (paper Table 1; Young's modulus
  E = 2 G (1 + nu), ``Material.youngs_modulus``);
* templates: ``kgsim.shapes.paper_templates()`` (sphere centres in the principal frame, origin at
  the real solid's centre of mass; mass = rho V and principal inertia = rho x
  ``inertia_per_density`` of the real solid, ``kgsim.shapes.analytic_mass_properties``);
* the pinned pair of the slope test: ``kgsim.experiments.slope.pinned_pair``;
* time steps: the fraction of the Rayleigh time (``kgsim.scene.rayleigh_time``) of the
  smallest sphere that each virtual test uses (``BounceConfig.dt_fraction`` = 0.02, the engine
  default 0.15 elsewhere).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TEMPLATE_NAMES = ("small", "medium", "large", "semi")


@dataclass(frozen=True)
class Body:
    """A rigid multi-sphere body as the exporters write it (SI units, principal frame)."""

    name: str
    centers: np.ndarray     # (n, 3) m
    radii: np.ndarray       # (n,) m
    mass: float             # kg
    inertia: tuple          # principal moments (Ixx, Iyy, Izz), kg m^2
    volume: float           # m^3 of the real solid
    ratio: float            # generation ratio in the paper's mix
    solid: dict

    @property
    def bounding_radius(self) -> float:
        return float(np.max(np.linalg.norm(self.centers, axis=1) + self.radii))


def materials():
    """(stalk, steel) ``kgsim.materials.Material``."""
    from kgsim.materials import STALK, STEEL
    return STALK, STEEL


def _body(t, density: float) -> Body:
    I = t.inertia(density)
    return Body(t.name, np.asarray(t.centers, float), np.asarray(t.radii, float),
                float(t.mass(density)), tuple(float(x) for x in I), float(t.volume),
                float(t.ratio), dict(t.solid))


def bodies() -> dict[str, Body]:
    """The paper's four stalk templates, as kgsim uses them."""
    from kgsim.shapes import paper_templates
    stalk, _ = materials()
    t = paper_templates()
    return {n: _body(t[n], stalk.density) for n in TEMPLATE_NAMES}


def pinned_pair(template: str = "medium") -> Body:
    """The slope test's pinned pair of two stalks as one rigid body (kgsim's)."""
    from kgsim.experiments.slope import pinned_pair as pp
    from kgsim.shapes import paper_templates
    stalk, _ = materials()
    b = _body(pp(paper_templates()[template]), stalk.density)
    return b


def rayleigh_dt(radius: float, fraction: float) -> float:
    """``fraction`` of the stalk's Rayleigh time for a sphere of ``radius`` (kgsim.scene)."""
    from kgsim.scene import rayleigh_time
    stalk, _ = materials()
    return fraction * rayleigh_time(radius, stalk.density, stalk.shear_modulus, stalk.poisson)


def bench_dt(test: str) -> float:
    """kgsim's time step of a virtual test (the same code path as its ``Bench``)."""
    from kgsim.experiments.bounce import BounceConfig
    b = bodies()
    if test == "bounce":        # one medium stalk, BounceConfig.dt_fraction
        return rayleigh_dt(float(b["medium"].radii.min()), BounceConfig().dt_fraction)
    if test == "slope":         # the medium pinned pair, the engine default 0.15
        return rayleigh_dt(float(b["medium"].radii.min()), 0.15)
    # pile and throw: the whole mix, whose smallest sphere is the half-cylinder's 2.25 mm
    return rayleigh_dt(min(float(x.radii.min()) for x in b.values()), 0.15)
