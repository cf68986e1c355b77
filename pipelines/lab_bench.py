"""The virtual bench of a calibration against one lab: kgsim's tests with the lab's protocol.

The bounce protocol. A multi-sphere stalk dropped on a plate or on a stalk row rebounds to a
height that depends strongly on its tilt at impact (in this DEM, at stalk-steel restitution
0.656 from 350 mm: 23 mm at 10 deg, 79 mm level, 120 mm at 35 deg), far more than on the
restitution in the usual range. A simulation compared with a lab mean must therefore drop its
stalks as the lab did. The tilt of a falling stalk does not change before impact (released at
rest), and the lab's video shows it, so the simulator replays the lab's measured release tilts
(``--bounce-orientation lab``, the default; a repeat with seed ``s`` uses tilt ``s mod n`` of the
lab's ``n`` trials at that condition), the common practice of simulating a trial from its
measured initial state (e.g. Coetzee 2017, Powder Technol. 310:104, doi:
10.1016/j.powtec.2017.01.015, on matching calibration experiments' boundary conditions).
``inplane`` draws tilts uniformly within +/- 35 deg in the camera's plane (the protocol of
``kg synth --from-dem``), ``random`` uses kgsim's uniform random rotations.

What a simulated bounce replays and what it draws. The tilt is measured, so it is replayed. The
drop point on the stalk row is not measured (the video does not show where the row's crests
are): every simulated drop follows the bench protocol of ``kgsim.experiments.bounce`` (the
operator aims the tweezers at a crest and misses by N(0, ``BounceConfig.aim_sd``) row
diameters), drawn from the simulation's own seed (``campaign.seed + repeat``; confirmation runs
``+ 1000``). A synthetic lab (``kg synth --from-dem``) draws its tilts and misses from its own
generator, so no virtual run reuses the lab's random state. Because 1 mm off the crest changes
the rebound by tens of mm, a stalk-row restitution needs many drops (docs/virtual_tests.md).
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass

from kgvision.errors import UserError

SIMULATORS = ("dem", "mixed", "analytic")
BOUNCE_ORIENTATIONS = ("lab", "inplane", "random")
TILT_RANGE_DEG = 35.0          # pipelines.render_lab.from_dem draws in-plane tilts in +/- 35 deg


@dataclass(frozen=True)
class LabDEMBench:
    """The virtual bench tests for a campaign against one lab: kgsim's ``simulate`` with the
    lab's bounce protocol (see the module docstring), optionally with some tests given to the
    analytic stand-in (``pipelines.campaign.analytic.AnalyticBench``). Picklable (workers, Dask).

    ``bounce_tilts``: ``((surface, release_height_mm, (tilt_deg, ...)), ...)`` measured in
    the lab; ``orientation``: ``"lab"``, ``"inplane"`` or ``"random"``.
    """

    bounce_tilts: tuple = ()
    orientation: str = "lab"
    analytic_tests: tuple = ()
    rolling_model: str = "cdt"
    effects: tuple = ()

    @property
    def version(self) -> str:
        import kgsim
        v = f"kgsim-{getattr(kgsim, '__version__', '0')}:rolling={self.rolling_model}"
        # bounce records take the lab's parabola definition of first contact, fitted on free
        # flight only, with the not-measurable flags (docs/lab_format.md)
        v += ":bounce-def=parabola-mm-freeflight"
        # pile rows carry the views-mean estimator, the quick bench of 3191585, the
        # quantile flank fit and the sub-pixel top (docs/pile_measurement.md)
        v += ":pile=views-mean-q200-quantile-subpixel-top"
        # slope records take the onset where the slip leaves the springs' creep
        # (kgsim.experiments._series.onset_of_sliding), not the cube-root line's zero
        v += ":slope=onset-departure"
        if self.orientation == "lab" and self.bounce_tilts:
            h = hashlib.sha256(json.dumps(self.bounce_tilts).encode()).hexdigest()[:12]
            v += f":bounce=lab-tilts-{h}"
        else:
            v += f":bounce={self.orientation if self.orientation != 'lab' else 'inplane'}"
        if self.analytic_tests:
            from pipelines.campaign.analytic import AnalyticBench
            v += f":analytic[{','.join(self.analytic_tests)}]={AnalyticBench().version}"
        return v

    # mean wall seconds of one quick run of each test on one core (the demo's 197 runs,
    # 2026-12-18): only their order matters, for the runner's longest-first queue
    # (pipelines.campaign.runner.Runner._longest_first) before the store has its own
    TYPICAL_WALL_S = {"pile": 27.0, "throw": 11.0, "bounce": 2.5, "roll": 5.0, "slope": 1.0}

    def expected_wall_s(self, spec) -> float:
        """About how long ``spec`` runs (seconds; 0 for a test given to the stand-in)."""
        if spec.test in self.analytic_tests:
            return 0.0
        return self.TYPICAL_WALL_S.get(spec.test, 0.0)

    def lab_tilts(self, conditions: dict) -> list:
        """The lab's measured tilts replayed at ``conditions``: those of the same surface and
        release height, else of the same surface (the tilt does not depend on the height)."""
        surf = conditions.get("surface", "steel")
        h0 = float(conditions.get("release_height_mm", 350.0))
        same = [t for s, h, t in self.bounce_tilts if s == surf and abs(h - h0) < 1e-6]
        if not same:
            same = [t for s, h, t in self.bounce_tilts if s == surf]
        return [x for t in same for x in t]

    def tilt_for(self, conditions: dict, seed: int) -> float | None:
        """The release tilt (deg) of a simulated bounce, or None for kgsim's random rotation."""
        if self.orientation == "random":
            return None
        if self.orientation == "lab":
            tilts = self.lab_tilts(conditions)
            if tilts:
                return float(tilts[int(seed) % len(tilts)])
        import numpy as np
        return float(np.random.default_rng([int(seed), 7]).uniform(-TILT_RANGE_DEG,
                                                                    TILT_RANGE_DEG))

    def key_context(self, spec) -> dict:
        """What the run key needs beyond the spec (pipelines.campaign.fingerprint)."""
        if spec.test in self.analytic_tests:
            return {}
        from pipelines.campaign.fingerprint import dem_context
        cond, tilt = dict(spec.conditions), self.tilt_for(spec.conditions, spec.seed)
        if spec.test == "bounce" and tilt is not None:
            cond["orientation"] = (tilt, 0.0)
        return dem_context(spec.test, cond, spec.params, bool(spec.options.get("quick")))

    def __call__(self, spec):
        if spec.test in self.analytic_tests:
            from pipelines.campaign.analytic import AnalyticBench
            return AnalyticBench()(spec)
        from kgsim.experiments import Params, simulate
        params = Params.from_dict({**spec.params, "rolling_model": self.rolling_model,
                                   "effects": list(self.effects)}, source="run spec")
        cond = dict(spec.conditions)
        if spec.test == "bounce":
            tilt = self.tilt_for(cond, spec.seed)
            if tilt is not None:
                cond["orientation"] = (tilt, 0.0)
        rec = simulate(spec.test, cond, params, seed=spec.seed,
                       quick=bool(spec.options.get("quick", False)),
                       run_id=f"sim-{spec.test}-{spec.seed}")
        if not rec:
            raise RuntimeError(f"{spec.test} run could not be measured: {rec}")
        from pipelines.campaign.dem import not_measurable
        not_measurable(rec)
        if spec.test == "pile":     # plus what only the simulation knows (stacking step)
            from pipelines.campaign.stacking import pile_row
            return pile_row(rec)
        from pipelines.campaign.dem import with_extras
        return with_extras(rec)


def parse_effects(specs, files=()) -> tuple:
    """``--effect NAME[:k=v,...]`` options (after loading ``--effects`` files) as the
    ``(name, {param: value})`` entries of ``kgsim.experiments.Params.effects``."""
    from kgsim.effects import load_effects_file
    from pipelines.render_lab.hidden import parse_hidden

    for f in files:
        load_effects_file(f)
    out = []
    for text in specs:
        h = parse_hidden(text)
        if h.effect is None:
            continue
        out.append((h.effect, dict(h.values)))
    return tuple(out)


def make_simulator(kind: str, bounce_tilts=(), orientation: str = "lab", effects: tuple = ()):
    if kind not in SIMULATORS:
        raise UserError(f"--simulator: expected one of {', '.join(SIMULATORS)}, got {kind!r}")
    if kind == "analytic":
        from pipelines.campaign.analytic import AnalyticBench
        return AnalyticBench()
    return LabDEMBench(bounce_tilts=tuple(bounce_tilts), orientation=orientation,
                       analytic_tests=("pile", "throw") if kind == "mixed" else (),
                       effects=tuple(effects))


def release_tilts(measurements, trajectories) -> tuple:
    """Measured release tilt (deg, axis angle from the horizontal in (-90, 90]) of every
    bounce trial, grouped as ``((surface, release_height_mm, (tilt, ...)), ...)``.

    A stalk released at rest falls without turning, so its axis angle over the fall (frames
    above half the release height, before the lowest point) is its tilt at impact; the median
    resists a frame where the silhouette merged with the background."""
    import numpy as np
    import pandas as pd
    if trajectories is None or "orientation_deg" not in trajectories.columns:
        return ()
    m = measurements[measurements["test"] == "bounce"]
    groups: dict = {}
    for _, row in m.iterrows():
        tr = trajectories[trajectories["run_id"] == row["run_id"]]
        if tr.empty or "height_mm" not in tr.columns:
            continue
        tr = tr.sort_values("t_s") if "t_s" in tr.columns else tr
        h = pd.to_numeric(tr["height_mm"], errors="coerce").to_numpy()
        a = pd.to_numeric(tr["orientation_deg"], errors="coerce").to_numpy()
        if not np.isfinite(h).any():
            continue
        i_low = int(np.nanargmin(h))
        sel = np.arange(len(h)) < i_low
        sel &= np.isfinite(a) & (h > 0.5 * np.nanmax(h))
        if sel.sum() < 3:
            continue
        ang = (a[sel] + 90.0) % 180.0 - 90.0          # an axis: angles mod 180
        try:
            surf = str(row["surface"])
            h0 = float(row["release_height_mm"])
        except (KeyError, TypeError, ValueError):
            continue
        if not math.isfinite(h0):
            continue
        groups.setdefault((surf, h0), []).append(round(float(np.median(ang)), 3))
    return tuple((s, h, tuple(t)) for (s, h), t in sorted(groups.items()))


def replay_every_tilt(camp, tilts) -> list[str]:
    """Raise the repeats of bounce steps to the lab's trial count at their condition, so that
    every measured release tilt is replayed once per design point (repeat ``r`` has seed
    ``base + r``, and seed ``s`` replays tilt ``s mod n``): a sim mean over fewer tilts than
    the lab's would compare different drops."""
    notes = []
    bench = LabDEMBench(bounce_tilts=tuple(tilts))
    for step in camp.steps:
        if step["test"] != "bounce" or not tilts:
            continue
        need = {"repeats": len(bench.lab_tilts(step.get("conditions", {}))),
                "confirm_repeats": max([len(bench.lab_tilts(c)) for c in
                                        step.get("confirm_conditions") or
                                        [step.get("conditions", {})]], default=0)}
        for key, n in need.items():
            if key == "repeats" and step["kind"] == "verify":
                continue
            old = int(step.get(key, 3 if key == "confirm_repeats" else 1))
            if n > old:
                step[key] = n
                notes.append(f"step {step['name']}: {key} {old} -> {n}, one per lab trial, so "
                             "that every measured release tilt is replayed")
    return notes
