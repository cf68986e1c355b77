"""A DEM pile's extra observables: the simulation side (views' mean of the same shape
function) and the funnel video a DEM-made lab carries, measured back against the DEM's
emptying time. A stand-in record (a simulated pile takes minutes): two cone views and an
outflow series."""
import math
from types import SimpleNamespace

import numpy as np
import pytest

from kgvision.measure.extras import pile_shape
from kgvision.measure.funnel import measure_funnel
from pipelines.campaign.observables import pile_extras


def _cone(H, angle, s=0.5):
    half = H / math.tan(math.radians(angle))
    x = np.arange(-half, half, s) + 0.5 * s
    return x, np.clip(H - np.abs(x) * math.tan(math.radians(angle)), 0, None)


def _record():
    t = np.arange(0.0, 3.0, 0.02)
    frac = np.clip(t / 1.1, 0, 1) ** 1.3
    views = [{"profile_x_mm": x, "profile_h_mm": h} for x, h in (_cone(70, 28), _cone(74, 30))]
    pv = {"views": views, "mm_per_px": 0.5, "n_stalks": 320,
          "funnel_out_fraction": np.column_stack([t, frac]),
          "funnel_empty_s": float(t[np.argmax(frac >= 0.95)])}
    return SimpleNamespace(test="pile", run_id="dem_pile_1", provenance=pv,
                           profile_x=views[0]["profile_x_mm"], profile_h=views[0]["profile_h_mm"])


def test_simulated_pile_shape_is_the_views_mean():
    rec = _record()
    ex = pile_extras(rec)
    per = [pile_shape(v["profile_x_mm"], v["profile_h_mm"], 1.0, 0.5)[0]
           for v in rec.provenance["views"]]
    assert ex["height_mm"] == pytest.approx(72.0, abs=0.5)
    assert ex["base_width_mm"] == pytest.approx(np.mean([p["base_width_mm"] for p in per]))
    assert ex["flank_left_h50_mm"] == pytest.approx(
        np.mean([0.5 * 70 / math.tan(math.radians(28)), 0.5 * 74 / math.tan(math.radians(30))]),
        abs=0.6)
    assert ex["funnel_empty_s"] == rec.provenance["funnel_empty_s"]


def test_dem_lab_funnel_video_measures_the_dems_emptying_time(tmp_path):
    from kgvision import io as kio
    from pipelines.render_lab.from_dem import _write_funnel_videos
    rec = _record()
    _write_funnel_videos(tmp_path, [rec], seed=3)
    path = tmp_path / "pile" / "dem_pile_1_funnel.avi"
    _msg, info = kio.probe_media(path)
    s, u, _ = measure_funnel(kio.iter_frames(path), info.fps)
    # the DEM samples its outflow every 20 ms: its own time is good to a sample
    truth = rec.provenance["funnel_empty_s"]
    assert abs(s - truth) < 2.5 * math.hypot(u, 0.02 / math.sqrt(12)), (s, u, truth)
