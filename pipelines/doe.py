"""Designs of experiments: one-factor sweeps, the steepest-ascent path, central composite designs.

Every design is a :class:`pandas.DataFrame` with one row per run and the columns

* ``std_order``: the run's index in the standard (unrandomised) order, 1-based;
* ``run_order``: the order to run it in (equal to ``std_order`` unless randomised), 1-based;
* one column per factor in actual units (the parameter's own value, e.g. a friction
  coefficient), named after the factor;
* for designs built in coded units, one column ``<factor>_coded`` per factor;
* design-specific columns (``repeat``, ``point``, ``step``) documented per function.

Coded units follow the response-surface convention (Montgomery, *Design and Analysis of
Experiments*, 8th ed., sec. 11.4): ``z = (x - centre) / half_range``, so the factorial points of
a central composite design sit at ``z = +/-1`` and its axial points at ``z = +/-alpha``.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

__all__ = [
    "Factor", "to_coded", "to_actual", "ccd_alpha", "one_factor_sweep",
    "steepest_ascent_path", "central_composite",
]


@dataclass(frozen=True)
class Factor:
    """A factor of a design with its coding ``z = (x - centre) / half_range``.

    Parameters
    ----------
    name : str
        Column name of the factor (actual units).
    centre : float
        Actual value at coded 0.
    half_range : float
        Actual distance from coded 0 to coded 1 (> 0).

    Examples
    --------
    The paper's stalk-stalk static friction: range 0.35-0.45 at the axial points +/-1.682.

    >>> f = Factor.from_bounds("stalk_stalk_csf", 0.35, 0.45, at=1.682)
    >>> round(f.to_actual(-1.0), 4)
    0.3703
    """

    name: str
    centre: float
    half_range: float

    def __post_init__(self):
        if not np.isfinite(self.centre) or not np.isfinite(self.half_range) or self.half_range <= 0:
            raise ValueError(f"factor {self.name!r}: centre must be finite and half_range > 0 "
                             f"(got centre={self.centre}, half_range={self.half_range})")

    @classmethod
    def from_bounds(cls, name: str, low: float, high: float, at: float = 1.0) -> "Factor":
        """Factor whose actual ``low`` and ``high`` sit at coded ``-at`` and ``+at``.

        ``at=1`` (default) gives the factorial levels; ``at=alpha`` says the bounds are the
        axial points, as Design-Expert's "alpha" entry of the factor ranges does.
        """
        if not high > low:
            raise ValueError(f"factor {name!r}: high ({high}) must exceed low ({low})")
        return cls(name, 0.5 * (low + high), 0.5 * (high - low) / float(at))

    def to_coded(self, x):
        """Actual -> coded units (works on scalars and arrays)."""
        return (np.asarray(x, dtype=float) - self.centre) / self.half_range

    def to_actual(self, z):
        """Coded -> actual units (works on scalars and arrays)."""
        return self.centre + np.asarray(z, dtype=float) * self.half_range


def _factor_map(factors: Sequence[Factor]) -> dict[str, Factor]:
    return {f.name: f for f in factors}


def to_coded(frame: pd.DataFrame, factors: Sequence[Factor]) -> pd.DataFrame:
    """Return a copy of ``frame`` with the actual factor columns replaced by coded ones.

    Parameters
    ----------
    frame : DataFrame
        Has one column per factor name, in actual units.
    factors : sequence of Factor
        The codings.
    """
    out = frame.copy()
    for f in factors:
        out[f.name] = f.to_coded(frame[f.name].to_numpy(dtype=float))
    return out


def to_actual(frame: pd.DataFrame, factors: Sequence[Factor]) -> pd.DataFrame:
    """Return a copy of ``frame`` with the coded factor columns replaced by actual ones."""
    out = frame.copy()
    for f in factors:
        out[f.name] = f.to_actual(frame[f.name].to_numpy(dtype=float))
    return out


def ccd_alpha(k: int, kind: str | float = "rotatable") -> float:
    """Axial distance of a central composite design with ``k`` factors.

    Parameters
    ----------
    k : int
        Number of factors (>= 2).
    kind : {"rotatable", "face"} or float
        "rotatable" gives ``(2**k) ** 0.25`` (Box and Hunter 1957; Montgomery eq. 11.22), i.e.
        1.682 for three factors; "face" gives 1 (face-centred CCD); a number is used as is.
    """
    if isinstance(kind, (int, float)) and not isinstance(kind, bool):
        if kind <= 0:
            raise ValueError(f"alpha must be > 0, got {kind}")
        return float(kind)
    if kind == "rotatable":
        return float((2 ** k) ** 0.25)
    if kind == "face":
        return 1.0
    raise ValueError(f"unknown alpha kind {kind!r}; expected 'rotatable', 'face' or a number")


def _orders(n: int, randomize: bool, seed) -> np.ndarray:
    if not randomize:
        return np.arange(1, n + 1)
    return np.random.default_rng(seed).permutation(n) + 1


def one_factor_sweep(name: str, levels: Sequence[float], repeats: int = 1, *,
                     fixed: Mapping[str, float] | None = None, randomize: bool = False,
                     seed: int | None = None) -> pd.DataFrame:
    """One-factor-at-a-time sweep with repeats (the paper's Tables 2-4).

    Parameters
    ----------
    name : str
        The swept factor.
    levels : sequence of float
        Its values (actual units), e.g. ``np.arange(0.25, 0.56, 0.05)``.
    repeats : int
        Runs per level (each with its own ``repeat`` index, 0-based, to seed the simulation).
    fixed : mapping, optional
        Other parameters held constant; each becomes a constant column.
    randomize : bool
        Shuffle ``run_order`` (with ``seed``).

    Returns
    -------
    DataFrame
        Columns ``std_order, run_order, <name>, repeat`` and one per fixed parameter.
    """
    levels = np.asarray(levels, dtype=float)
    if levels.ndim != 1 or levels.size == 0 or not np.all(np.isfinite(levels)):
        raise ValueError(f"sweep of {name!r}: levels must be a non-empty 1-D finite sequence")
    if int(repeats) < 1:
        raise ValueError(f"sweep of {name!r}: repeats must be >= 1, got {repeats}")
    rows = [(lev, r) for lev in levels for r in range(int(repeats))]
    df = pd.DataFrame(rows, columns=[name, "repeat"])
    for k, v in (fixed or {}).items():
        if k == name:
            raise ValueError(f"sweep of {name!r}: the swept factor cannot also be fixed")
        df[k] = float(v)
    df.insert(0, "run_order", _orders(len(df), randomize, seed))
    df.insert(0, "std_order", np.arange(1, len(df) + 1))
    return df


def steepest_ascent_path(start: Mapping[str, float], n_steps: int, *,
                         step: Mapping[str, float] | None = None,
                         coefficients: Mapping[str, float] | None = None,
                         factors: Sequence[Factor] | None = None,
                         base: str | None = None, base_step: float = 1.0,
                         direction: str = "ascent", repeats: int = 1) -> pd.DataFrame:
    """Points along the path of steepest ascent (or descent).

    Two ways to give the direction:

    * ``step``: the increment of each factor per step in actual units (the paper's Table 5:
      0.05, 0.03, 0.05 from 0.30, 0.01, 0.05);
    * ``coefficients`` of a fitted first-order model in coded units with ``factors`` (their
      codings): the coded step is proportional to the coefficients, with the ``base`` factor
      (default: largest ``|b|``) moving ``base_step`` coded units per step (Montgomery sec.
      11.2, the path of steepest ascent ``dz_j = b_j / |b_base| * dz_base``).

    Parameters
    ----------
    start : mapping
        The path's first point, actual units (step 0).
    n_steps : int
        Number of points, step 0 included.
    step, coefficients, factors, base, base_step
        See above; give ``step`` or ``coefficients`` + ``factors``, not both.
    direction : {"ascent", "descent"}
        With ``coefficients``: "descent" walks against the gradient (to minimise a response
        such as a relative error).
    repeats : int
        Runs per point (``repeat`` column).

    Returns
    -------
    DataFrame
        Columns ``std_order, run_order, step, repeat`` and one per factor (actual units).
    """
    if (step is None) == (coefficients is None):
        raise ValueError("give exactly one of step= (actual increments) or coefficients=")
    if int(n_steps) < 1:
        raise ValueError(f"n_steps must be >= 1, got {n_steps}")
    if direction not in ("ascent", "descent"):
        raise ValueError(f"direction must be 'ascent' or 'descent', got {direction!r}")
    names = list(start)
    if step is not None:
        missing = [n for n in names if n not in step]
        if missing:
            raise ValueError(f"step is missing factor(s) {missing}")
        delta = {n: float(step[n]) for n in names}
    else:
        if factors is None:
            raise ValueError("coefficients= needs factors= (the codings of the first-order model)")
        fmap = _factor_map(factors)
        missing = [n for n in names if n not in coefficients or n not in fmap]
        if missing:
            raise ValueError(f"coefficients/factors are missing factor(s) {missing}")
        b = np.array([float(coefficients[n]) for n in names])
        if base is None:
            base = names[int(np.argmax(np.abs(b)))]
        b_base = abs(float(coefficients[base]))
        if b_base == 0:
            raise ValueError(f"base factor {base!r} has a zero coefficient: no direction")
        sign = 1.0 if direction == "ascent" else -1.0
        dz = sign * b / b_base * float(base_step)
        delta = {n: dz[i] * fmap[n].half_range for i, n in enumerate(names)}
    rows = []
    for i in range(int(n_steps)):
        for r in range(int(repeats)):
            rows.append({"step": i, "repeat": r,
                         **{n: float(start[n]) + i * delta[n] for n in names}})
    df = pd.DataFrame(rows)
    df.insert(0, "run_order", np.arange(1, len(df) + 1))
    df.insert(0, "std_order", np.arange(1, len(df) + 1))
    return df


def central_composite(factors: Sequence[Factor], *, n_centre: int = 6,
                      alpha: str | float = "rotatable", randomize: bool = False,
                      seed: int | None = None) -> pd.DataFrame:
    """Central composite design: 2^k factorial + 2k axial + ``n_centre`` centre points.

    Parameters
    ----------
    factors : sequence of Factor
        Codings of the k >= 2 factors; actual levels are ``centre + z * half_range``.
    n_centre : int
        Centre replicates (the paper uses 9 for three factors); they give the pure error.
    alpha : {"rotatable", "face"} or float
        Axial distance, see :func:`ccd_alpha` (rotatable: 1.682 for k = 3).
    randomize : bool
        Shuffle ``run_order`` with ``seed``.

    Returns
    -------
    DataFrame
        Columns ``std_order, run_order, point`` ("factorial", "axial", "centre"), each factor in
        actual units and ``<factor>_coded``. Standard order: factorial points with the first
        factor changing fastest (Yates order), then axial points -alpha, +alpha per factor,
        then centres, as in the paper's Table 7.

    Examples
    --------
    >>> fs = [Factor.from_bounds(n, lo, hi, at=1.682) for n, lo, hi in
    ...       [("X1", 0.35, 0.45), ("X2", 0.04, 0.10), ("X3", 0.10, 0.20)]]
    >>> d = central_composite(fs, n_centre=9, alpha=1.682)
    >>> len(d), d["point"].value_counts()["axial"]
    (23, 6)
    """
    k = len(factors)
    if k < 2:
        raise ValueError("a central composite design needs at least 2 factors")
    if int(n_centre) < 0:
        raise ValueError(f"n_centre must be >= 0, got {n_centre}")
    a = ccd_alpha(k, alpha)
    # Yates order: first factor alternates fastest
    fact = np.array([p[::-1] for p in itertools.product((-1.0, 1.0), repeat=k)])
    axial = np.zeros((2 * k, k))
    for j in range(k):
        axial[2 * j, j] = -a
        axial[2 * j + 1, j] = a
    centre = np.zeros((int(n_centre), k))
    z = np.vstack([fact, axial, centre])
    point = ["factorial"] * len(fact) + ["axial"] * len(axial) + ["centre"] * len(centre)
    df = pd.DataFrame({"std_order": np.arange(1, len(z) + 1),
                       "run_order": _orders(len(z), randomize, seed), "point": point})
    for j, f in enumerate(factors):
        df[f.name] = f.to_actual(z[:, j])
    for j, f in enumerate(factors):
        df[f.name + "_coded"] = z[:, j]
    return df
