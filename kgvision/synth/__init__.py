"""Synthetic lab media with known truth: renderers from given motions and silhouettes.

Motions (``Motion``, ``BounceMotion``, ``SlopeMotion``) and silhouettes (``PileProfile``) are
inputs; the default generators (``bounce_motion``, ``throw_motion``, ``slope_motion``) are
simple closed-form physics, and a DEM can supply the same objects instead. Renderers add the
nuisances of real lab media (sensor noise, motion blur over the exposure, JPEG/codec
artefacts, uneven lighting, a slightly rotated coordinate paper, a tumbling stalk, protruding
stalk ends on a pile). ``write_lab(out_dir, runs, seed)`` writes a lab folder following
docs/lab_format.md, with ``truth.csv``; ``default_campaign`` gives the paper's conditions.

Example
-------
>>> from kgvision import synth
>>> runs = synth.default_campaign(("bounce",), runs_per_condition=1)
>>> truth = synth.write_lab("/tmp/lab", runs[:1], seed=1)      # doctest: +SKIP
"""
from ._bounce import BounceCamera, bounce_background, render_bounce
from ._lab import (BounceRun, PileRun, RollRun, SlopeRun, ThrowRun, default_campaign, random_shape,
                   render_run, run_rng, write_lab)
from ._motion import (BounceMotion, Motion, PileProfile, SlopeMotion, StalkShape,
                      ballistic_range_mm, bounce_motion, bounce_truth, slope_motion,
                      speed_for_range, throw_motion, throw_truth)
from ._pile import PileCamera, pile_mask, render_pile
from ._roll import RollCamera, RollMotion, render_roll_video, roll_motion
from ._slope import SlopeCamera, render_slope_photo, render_slope_video
from ._throw import ThrowCamera, render_throw_frames, render_throw_photo

__all__ = [
    "BounceCamera", "BounceMotion", "BounceRun", "Motion", "PileCamera", "PileProfile",
    "PileRun", "RollCamera", "RollMotion", "RollRun", "SlopeCamera", "SlopeMotion", "SlopeRun", "StalkShape", "ThrowCamera",
    "ThrowRun", "ballistic_range_mm", "bounce_background", "bounce_motion", "bounce_truth",
    "default_campaign", "pile_mask", "random_shape", "render_bounce", "render_pile",
    "render_roll_video", "render_run", "roll_motion", "render_slope_photo", "render_slope_video", "render_throw_frames",
    "render_throw_photo", "run_rng", "slope_motion", "speed_for_range", "throw_motion",
    "throw_truth", "write_lab",
]
