"""kgvision.measure: pure functions from arrays (frames, photos, tracks) to measurement records.

A trial that cannot be measured gives a falsy ``MeasurementFailure`` with the reason, never an
exception.

* ``find_grid_scale(image, grid_mm) -> GridScale``: coordinate-paper pitch, rotation, mm/px;
* bounce: ``background_model(samples)``, ``track_frames(frames, bg) -> Track``,
  ``analyse_track(track, fps, mm_per_px, ...) -> BounceRecord``, ``measure_bounce(...)``;
* pile: ``measure_pile(image) -> PileRecord``;
* throw: ``detect_in_frames``, ``link``, ``detect_in_photo``, ``measure_throw(points_px, ...)``;
* slope: ``slope_from_angle(angle_deg)``, ``measure_slope_video(frames, fps) -> SlopeRecord``;
* roll: ``measure_roll_video(frames, fps) -> RollRecord`` (rolling onset of a marked stalk).
"""
from kgvision.measure.bounce import (Background, BounceTracker, Track, analyse_run, analyse_track,
                                     background_model, clean_background, measure_bounce, motion_window,
                                     track_frames, track_objects)
from kgvision.measure.funnel import measure_funnel
from kgvision.measure.pile import measure_pile
from kgvision.measure.plausible import gate
from kgvision.measure.scale import (GridScale, RowRuler, Scale, find_grid_scale, resolve_scale,
                                   row_ruler)
from kgvision.measure.roll import measure_roll_video
from kgvision.measure.slope import measure_slope_video, slope_from_angle
from kgvision.measure.throw import (choose_path, detect_in_frames, detect_in_photo, link,
                                    measure_throw)

__all__ = ["Background", "BounceTracker", "Track", "analyse_run", "analyse_track",
           "background_model", "track_objects", "Scale", "resolve_scale", "RowRuler", "row_ruler",
           "clean_background",
           "measure_bounce", "motion_window", "track_frames", "measure_pile", "GridScale",
           "find_grid_scale",
           "measure_slope_video", "slope_from_angle", "detect_in_frames", "detect_in_photo",
           "link", "measure_throw", "choose_path", "gate", "measure_funnel",
           "measure_roll_video"]
