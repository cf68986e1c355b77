"""Analytic stand-ins for the four virtual bench tests, with known truth.

They let the campaign machinery (runner, store, resume, Dask, both calibrators) be tested in
seconds. The response curves are the paper's own fits where it gives them (Eq. 2, 4, 5 of
"Establishment and calibration of discrete element model of King Grass stalk based on
throwing test"), so the paper's calibrated set is the truth; the pile angle is a smooth
function of the three stacking parameters that one angle cannot separate, and the throw is
ballistic (projectile from the outlet height, no drag). Each run adds seeded Gaussian noise
standing for DEM repeat scatter; the noise depends only on (seed, test, conditions), so runs
with the same seed share it (common random numbers).
"""
from __future__ import annotations

import json
import math
import os
import zlib
from dataclasses import dataclass

import numpy as np

from pipelines.paper import CALIBRATED

from .spec import RunSpec

G = 9.81


def _p(params: dict, name: str) -> float:
    return float(params.get(name, CALIBRATED[name]))


@dataclass(frozen=True)
class AnalyticBench:
    """``bench(spec) -> dict`` for tests bounce, slope, pile, throw.

    ``noise``: multiplies every scatter; ``log_path``: each call appends one line (for tests
    that count simulator calls); ``delay_s``: sleep per call (to kill a campaign mid-way).
    """

    noise: float = 1.0
    log_path: str | None = None
    delay_s: float = 0.0
    effects: tuple = ()

    @property
    def version(self) -> str:
        """Model version for the run keys: the noise level changes the results."""
        return f"analytic-1:noise={self.noise:g}"

    def __call__(self, spec: RunSpec) -> dict:
        if self.delay_s:
            import time
            time.sleep(self.delay_s)
        c, p = spec.conditions, spec.params
        tag = zlib.crc32(json.dumps([spec.test, sorted(c.items())], default=str).encode())
        rng = np.random.default_rng([int(spec.seed), tag])
        z = rng.standard_normal(3) * self.noise
        if spec.test == "slope":
            mu = _p(p, "stalk_steel_csf")
            # paper Eq. 2 (angle against stalk-steel static friction), plus a weak rolling effect
            ang = 7.6856 * mu ** 2 + 46.36 * mu + 4.0672 + 3.0 * (_p(p, "stalk_steel_crf") - 0.144)
            ang += 0.15 * z[0]
            out = {"angle_deg": ang, "mu": math.tan(math.radians(ang))}
        elif spec.test == "bounce":
            h0 = float(c.get("release_height_mm", 350.0))
            if c.get("surface", "steel") == "steel":
                e = _p(p, "stalk_steel_cr")
                h1 = 338.81 * e ** 2 - 139.66 * e + 45.337          # paper Eq. 4 at H0 = 350
            else:
                e = _p(p, "stalk_stalk_cr")
                h1 = (281.98 * e ** 2 - 62.241 * e + 32.073          # paper Eq. 5 at H0 = 350
                      + 20.0 * (_p(p, "stalk_steel_cr") - 0.656))
            h1 = h1 * h0 / 350.0 + 1.2 * z[0]
            out = {"H0_mm": h0, "H1_mm": h1, "e": math.sqrt(max(h1, 0.0) / h0)}
        elif spec.test == "pile":
            x1 = _p(p, "stalk_stalk_csf") - 0.393
            x2 = _p(p, "stalk_stalk_crf") - 0.072
            x3 = _p(p, "stalk_steel_crf") - 0.144
            base = 26.22 + 40 * x1 + 60 * x2 + 25 * x3 - 60 * x1 ** 2 - 100 * x1 * x2 \
                + 4.0 * (_p(p, "stalk_steel_csf") - 0.372)
            left, right = base + 0.3 * z[0] + 0.2 * z[1], base + 0.3 * z[0] - 0.2 * z[1]
            # the time the funnel takes to empty: beyond the paper's single angle, it weighs
            # the three parameters differently (wall friction matters more than for the angle)
            t_empty = 3.0 + 8.0 * x1 + 2.0 * x2 + 12.0 * x3 + 0.03 * z[2]
            out = {"angle_deg": 0.5 * (left + right), "angle_left_deg": left,
                   "angle_right_deg": right, "discharge_time_s": t_empty}
        elif spec.test == "throw":
            rpm = float(c["rpm"])
            mu, crf = _p(p, "stalk_steel_csf"), _p(p, "stalk_steel_crf")
            # launch speed: rim speed of a 60 mm arm reduced by sliding and rolling losses
            v = rpm * 2 * math.pi / 60 * 0.06 * (1.25 - 0.5 * mu - 1.0 * crf)
            v *= 1.0 + 0.01 * z[0]
            th = math.radians(12.0 + 15.0 * (crf - 0.144))
            h = 0.25
            # projectile from height h (no drag): x = v cos(th) * t at y = -h
            t = (v * math.sin(th) + math.sqrt((v * math.sin(th)) ** 2 + 2 * G * h)) / G
            out = {"distance_mm": 1000 * v * math.cos(th) * t, "launch_speed_mps": v,
                   "launch_angle_deg": math.degrees(th)}
        elif spec.test == "roll":
            # the quick DEM's rolling onset (kgsim.experiments.roll, docs/virtual_tests.md):
            # tan(theta) = a + b mu_r, the four-lobed stalk's tipping offset a and its
            # rolling-friction slope b on steel and on the stalk rails; it slides instead
            # (a failed run, as in the DEM) where the static friction is below tan(theta)
            steel = c.get("surface", "steel") == "steel"
            a, b = ROLL_ONSET_FIT["steel" if steel else "stalk"]
            mu_r = _p(p, "stalk_steel_crf" if steel else "stalk_stalk_crf")
            tan_on = a + b * mu_r
            if _p(p, "stalk_steel_csf" if steel else "stalk_stalk_csf") < tan_on:
                raise RuntimeError(f"roll run could not be measured: the stalk slides instead "
                                   f"of rolling (static friction below tan(onset) = "
                                   f"{tan_on:.3f})")
            out = {"roll_onset_deg": math.degrees(math.atan(tan_on))
                   + (0.03 if steel else 0.5) * z[0]}
        else:
            raise ValueError(f"analytic bench has no test {spec.test!r}")
        if self.log_path:
            line = json.dumps({"pid": os.getpid(), "spec": spec.to_dict()}) + "\n"
            fd = os.open(self.log_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, line.encode())   # one write with O_APPEND: lines never interleave
            finally:
                os.close(fd)
        return out


# (a, b) of the quick DEM's rolling onset tan(theta) = a + b mu_r per surface, from the sweep
# of docs/virtual_tests.md ("Rolling onset"): steel 24.42 deg at mu_r 0.05, 31.68 at 0.35;
# rails 23.86 at 0.01, 26.28 at 0.20
ROLL_ONSET_FIT = {"steel": (0.427, 0.543), "stalk": (0.439, 0.274)}


# the lab measurements the paper's campaign uses: (test, observable, condition)
PAPER_TARGETS = (
    [("slope", "angle_deg", {})]
    + [("bounce", "H1_mm", {"surface": s, "release_height_mm": h})
       for s in ("steel", "stalk") for h in (300, 350, 400)]
    + [("pile", "angle_deg", {})]
    + [("throw", "distance_mm", {"rpm": r}) for r in (400, 500, 600, 700)]
)


def synthetic_lab(bench=None, truth: dict | None = None, targets=PAPER_TARGETS, n: int = 5,
                  seed: int = 10_000, u_instr: float = 0.0):
    """Lab summary DataFrame measured on ``bench`` at ``truth`` (n repeats per target)."""
    import pandas as pd

    from .lab import format_condition
    bench = bench or AnalyticBench()
    truth = dict(CALIBRATED if truth is None else truth)
    rows = []
    for test, obs, cond in targets:
        vals = [bench(RunSpec(test, cond, truth, seed + i))[obs] for i in range(n)]
        rows.append({"test": test, "observable": obs, "condition": format_condition(cond),
                     "mean": float(np.mean(vals)), "std": float(np.std(vals, ddof=1)),
                     "n": n, "u_instr": u_instr})
    return pd.DataFrame(rows)
