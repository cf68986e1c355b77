"""Words and constants that the LIGGGHTS material block and the bench decks share."""
from __future__ import annotations

import numpy as np

from . import facts

# LIGGGHTS wants prime seeds > 10000, all different (templates, distributions, insertions)
SEEDS = (15485863, 32452843, 49979687, 67867967, 86028121)
SEEDS_DIST = (15485867, 32452867, 49979693, 67867979, 86028157)
SEED_INSERT = (104395301, 122949823, 141650939)
TILTS = tuple(range(0, 91, 15))          # release tilts with a ready release file
G = 9.81


def model_words(rolling: str) -> str:
    """The LIGGGHTS ``model ...`` words of kgsim's contact model."""
    roll = {"cdt": " rolling_friction cdt", "epsd": " rolling_friction epsd", "none": ""}[rolling]
    return "model hertz tangential history" + roll


def slope_z0(pair: facts.Body) -> float:
    """Height of the pinned pair's centre of mass lying flat on z = 0 with a 1e-5 m overlap
    (kgsim.experiments.slope.run_slope)."""
    return -float(np.min(pair.centers[:, 2] - pair.radii)) - 1e-5
