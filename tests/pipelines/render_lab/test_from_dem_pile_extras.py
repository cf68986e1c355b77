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


def test_quick_dem_lab_has_several_piles_on_seeds_of_its_own(monkeypatch):
    # one pile cannot pin stalk-stalk rolling friction (its pile-to-pile scatter, 2.6 deg, is
    # one draw): the quick lab builds QUICK_PILE_TRIALS piles, each on a seed of its own, each
    # photographed from its views with its scale, the front view with the funnel's video
    import kgsim.experiments as X
    from pipelines.render_lab import from_dem as FD
    seeds = []

    def fake_simulate(test, cond, params, seed, quick, run_id, cache_dir=None):
        assert test == "pile" and quick
        seeds.append(seed)
        rec = _record()
        for v, a in zip(rec.provenance["views"], (28.0, 30.0)):
            v.update(angle_left_deg=a, angle_right_deg=a)
        rec.run_id, rec.angle_left_deg, rec.angle_right_deg = run_id, 28.0, 28.0
        return rec

    monkeypatch.setattr(X, "simulate", fake_simulate)
    runs, truths, recs = FD.dem_runs(("pile",), quick=True, seed=5)
    n = FD.QUICK_PILE_TRIALS
    assert n >= 4 and len(recs) == n and len(set(seeds)) == n
    assert seeds[0] == 5000                  # the first pile keeps the lab's historical seed
    # calibration runs take seeds campaign.seed + offset + i (small numbers): none of the lab's
    assert all(s > 10 ** 6 for s in seeds[1:])
    ids = [r.extra["pile_id"] for r in runs]
    assert sorted(set(ids)) == sorted(f"dem_pile_{i + 1}" for i in range(n))
    assert all(ids.count(f"dem_pile_{i + 1}") == 2 for i in range(n))     # two views each
    assert all(r.extra["mm_per_px"] == r.camera.mm_per_px > 0 for r in runs)
    assert sum("funnel_media" in r.extra for r in runs) == n
    assert sum("funnel_empty_s" in t for t in truths.values()) == n
