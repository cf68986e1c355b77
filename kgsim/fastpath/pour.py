"""The LIGGGHTS pour benchmark problem (bench/liggghts_ref/README.md), exactly as defined there.

N monodisperse stalk spheres (r = 4.5 mm) on a simple-cubic lattice (a = 9.9 mm) filling a
0.3 m x 0.3 m steel box from the floor up, top layer trimmed to exactly N by position, initial
velocities a closed-form function of position, dt = 2e-5 s, skin 0.5 r, gravity 9.81 m/s^2.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from kgvision.errors import UserError

from .sphere_box import Diagnostics, Interaction, Material, SphereBox, box_planes

RADIUS = 0.0045
SPACING = 0.0099            # 2.2 r
ROW = 30                    # lattice points per row, centres at +-(k + 0.5) a, k = 0..14
PER_LAYER = ROW * ROW
DT = 2e-5
SKIN = 0.5 * RADIUS
HALF_BOX = 0.15
THERMO = 5000

# paper Table 1 (stalk, Q235 steel) as the LIGGGHTS benchmark uses them (materials.in)
STALK = Material(shear_modulus=10.45e6, poisson=0.34, density=1090.0)
STEEL = Material(shear_modulus=8.2e10, poisson=0.28, density=7850.0)
STALK_STALK = Interaction(restitution=0.523, friction=0.393, rolling_friction=0.072)
STALK_STEEL = Interaction(restitution=0.656, friction=0.372, rolling_friction=0.144)

# LIGGGHTS 3.8.0 reference run of this problem (bench/liggghts_ref/README.md, 2026-12-12,
# 1 process): N -> rows (step, KE [J], contacts x2, z_cm [m]) and the quiet-pass wall time of
# 20,000 steps (pass 4; us per sphere-step 0.180 / 0.199 / 0.215; 20k on 2 processes 39.90 s).
REFERENCE_TABLE = {
    5000: [(0, 0.390, 0, 0.0277), (5000, 0.0181, 10138, 0.0216), (10000, 2.3e-4, 18944, 0.0204),
           (15000, 1.8e-5, 20226, 0.0203), (20000, 5.2e-6, 20418, 0.0203)],
    20000: [(0, 1.56, 0, 0.110), (5000, 0.729, 54068, 0.0827), (10000, 2.0e-3, 84096, 0.0779),
            (15000, 1.4e-4, 88394, 0.0778), (20000, 1.3e-5, 89134, 0.0778)],
    80000: [(0, 6.24, 0, 0.440), (5000, 12.6, 58022, 0.397), (10000, 17.9, 256242, 0.316),
            (15000, 0.023, 358840, 0.302), (20000, 3.6e-4, 371388, 0.302)],
}
REFERENCE_WALL_S = {(5000, 1): 17.96, (20000, 1): 79.40, (80000, 1): 343.57, (20000, 2): 39.90}


def pour_initial_state(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Lattice positions and closed-form initial velocities of the pour, exactly N spheres.

    Points ((i+0.5)a, (j+0.5)a, (k+0.5)a), i, j = -15..14, k = 0..ceil(N/900)-1; the top layer
    loses its rows of largest y, then the points of largest x of the next row (pour.in).
    """
    if not isinstance(n, (int, np.integer)) or n < 1:
        raise UserError(f"--n: expected a number of spheres >= 1, got {n!r}")
    nlay = math.ceil(n / PER_LAYER)
    excess = nlay * PER_LAYER - n
    nrows = excess // ROW
    rem = excess - nrows * ROW
    idx = np.arange(-15, 15)
    k, j, i = np.meshgrid(np.arange(nlay), idx, idx, indexing="ij")
    k, j, i = k.ravel(), j.ravel(), i.ravel()
    top = k == nlay - 1
    drop = top & ((j >= 15 - nrows) | ((j == 14 - nrows) & (i >= 15 - rem)))
    k, j, i = k[~drop], j[~drop], i[~drop]
    pos = np.column_stack([(i + 0.5) * SPACING, (j + 0.5) * SPACING, (k + 0.5) * SPACING])
    assert pos.shape[0] == n
    x, y, z = pos[:, 0], pos[:, 1], pos[:, 2]
    vel = np.column_stack([0.5 * np.sin(1.0e4 * x + 2.3e4 * y + 3.7e4 * z),
                           0.5 * np.sin(2.9e4 * x + 1.3e4 * y + 4.1e4 * z),
                           0.5 * np.sin(3.1e4 * x + 4.7e4 * y + 1.7e4 * z)])
    return pos, vel


def pour_box(n: int, threads: int | None = None, dt: float = DT) -> SphereBox:
    """The pour scene, ready to run (step 0)."""
    pos, vel = pour_initial_state(n)
    return SphereBox(pos, vel, RADIUS, STALK, STEEL, STALK_STALK, STALK_STEEL,
                     box_planes(HALF_BOX, HALF_BOX), dt=dt, skin=SKIN, threads=threads)


@dataclass
class PourRun:
    """One timed pour: thermo rows every ``every`` steps and the loop's wall time."""

    n: int
    steps: int
    threads: int
    rows: list[Diagnostics] = field(default_factory=list)
    wall_s: float = 0.0            # the stepping loop only (set-up and compilation excluded)
    setup_s: float = 0.0
    rebuilds: int = 0

    @property
    def sphere_steps_per_s(self) -> float:
        return self.n * self.steps / self.wall_s if self.wall_s > 0 else float("nan")

    @property
    def us_per_sphere_step(self) -> float:
        return 1e6 * self.wall_s / (self.n * self.steps)


def run_pour(n: int, steps: int, threads: int | None = None, every: int = THERMO) -> PourRun:
    """Run the pour for ``steps`` steps, recording diagnostics every ``every`` steps."""
    if steps < 0:
        raise UserError(f"--steps: expected >= 0, got {steps}")
    if every < 1:
        raise UserError(f"every: expected >= 1, got {every}")
    warm_up()
    t0 = time.perf_counter()
    box = pour_box(n, threads)
    out = PourRun(n=n, steps=steps, threads=box.threads, setup_s=time.perf_counter() - t0)
    out.rows.append(box.diagnostics())
    done = 0
    while done < steps:
        s = min(every, steps - done)
        out.wall_s += box.run(s)
        done += s
        out.rows.append(box.diagnostics())
    out.rebuilds = box.rebuilds
    return out


_WARM = False


def warm_up() -> float:
    """Compile (or load from cache) every kernel on a tiny box; returns the seconds it took."""
    global _WARM
    if _WARM:
        return 0.0
    t0 = time.perf_counter()
    pos, vel = pour_initial_state(20)
    box = SphereBox(pos, vel, RADIUS, STALK, STEEL, STALK_STALK, STALK_STEEL,
                    box_planes(HALF_BOX, HALF_BOX), dt=DT, skin=SKIN)
    box.run(2)
    _WARM = True
    return time.perf_counter() - t0
