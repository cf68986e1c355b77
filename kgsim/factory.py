"""Particle factory: bodies inserted into a region, by count or at a rate, with a shape mix by
ratio (the paper's 6:15:3:7 small:medium:large:semi), random orientation, no initial overlap,
seeded.

Overlap is excluded conservatively with the bounding spheres of the templates (each body's
spheres lie within its bounding sphere), so inserted bodies never touch each other; with
``check_existing`` they also keep clear of the bodies already in the scene.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kgvision.errors import UserError
from kgsim.shapes import Template


def random_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    # uniform random rotations (Shoemake 1992, Graphics Gems III, "Uniform random rotations")
    u1, u2, u3 = rng.random(n), rng.random(n), rng.random(n)
    a, b = np.sqrt(1 - u1), np.sqrt(u1)
    return np.column_stack([a * np.sin(2 * np.pi * u2), a * np.cos(2 * np.pi * u2),
                            b * np.sin(2 * np.pi * u3), b * np.cos(2 * np.pi * u3)])


@dataclass
class Factory:
    """Insert bodies of ``templates`` (mixed by ``ratios``) uniformly in the box [lo, hi].

    velocity: initial velocity of every inserted body (m/s). max_attempts: random tries per body
    before giving up with a UserError (the region is too small for the count).
    """

    templates: list[Template]
    lo: tuple
    hi: tuple
    ratios: list[float] | None = None
    seed: int = 0
    velocity: tuple = (0.0, 0.0, 0.0)
    max_attempts: int = 2000
    check_existing: bool = True
    rng: np.random.Generator = field(init=False)

    def __post_init__(self):
        if not self.templates:
            raise UserError("factory: no templates")
        r = np.asarray(self.ratios if self.ratios is not None else [t.ratio for t in self.templates], float)
        if len(r) != len(self.templates) or np.any(r < 0) or r.sum() <= 0:
            raise UserError(f"factory: ratios {list(r)} must be >= 0, one per template, not all 0")
        self.p = r / r.sum()
        self.lo_, self.hi_ = np.asarray(self.lo, float), np.asarray(self.hi, float)
        if np.any(self.hi_ <= self.lo_):
            raise UserError(f"factory: region lo {self.lo} must be below hi {self.hi} on every axis")
        self.rng = np.random.default_rng(self.seed)
        self._count = np.zeros(len(self.templates))

    def _choose(self, n: int) -> list[int]:
        # deterministic largest-deficit choice keeps the mix close to the ratios at every count
        out = []
        for _ in range(n):
            total = self._count.sum() + 1
            k = int(np.argmax(self.p * total - self._count))
            self._count[k] += 1
            out.append(k)
        self.rng.shuffle(out)
        return out

    def insert(self, scene, n: int) -> np.ndarray:
        """Insert ``n`` bodies into ``scene``; returns their indices."""
        kinds = self._choose(n)
        rb = np.array([self.templates[k].bounding_radius for k in kinds])
        have_p = np.zeros((0, 3))
        have_r = np.zeros(0)
        if self.check_existing and scene.n_spheres:
            have_p, have_r = scene.sphere_positions.copy(), scene.sphere_radii.copy()
        P = np.zeros((n, 3))
        for i in range(n):
            lo, hi = self.lo_ + rb[i], self.hi_ - rb[i]
            if np.any(hi < lo):
                raise UserError(f"factory: region {self.lo}..{self.hi} too small for template "
                                f"'{self.templates[kinds[i]].name}' (bounding radius {rb[i]:.4g} m)")
            for _ in range(self.max_attempts):
                x = lo + self.rng.random(3) * (hi - lo)
                ok = np.all(np.linalg.norm(P[:i] - x, axis=1) >= rb[:i] + rb[i]) if i else True
                if ok and len(have_p):
                    ok = np.all(np.linalg.norm(have_p - x, axis=1) >= have_r + rb[i])
                if ok:
                    P[i] = x
                    break
            else:
                raise UserError(f"factory: could not place body {i + 1} of {n} without overlap in region "
                                f"{self.lo}..{self.hi} after {self.max_attempts} tries; enlarge it or insert fewer")
        Q = random_quaternions(self.rng, n)
        return scene.add_bodies([self.templates[k] for k in kinds], P, Q, np.tile(self.velocity, (n, 1)))

    def run_with_rate(self, scene, rate: float, total: int, t_end: float, batch_every: float = 0.05,
                      callback=None, every=None) -> None:
        """Run ``scene`` to ``t_end``, inserting ``rate`` bodies/s (in batches every
        ``batch_every`` s) until ``total`` bodies have been inserted."""
        inserted = 0
        carry = 0.0
        t = scene.time
        while scene.time < t_end - 1e-12:
            if inserted < total:
                carry += rate * batch_every
                k = min(int(math.floor(carry)), total - inserted)
                if k > 0:
                    self.insert(scene, k)
                    inserted += k
                    carry -= k
            t = min(t_end, scene.time + batch_every)
            scene.run(t, callback, every)
