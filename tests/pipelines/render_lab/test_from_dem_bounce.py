"""The DEM lab's bounces: one definition of H0/H1/e for the DEM's truth and the lab's vision
(the parabola construction, docs/lab_format.md), the drop protocol drawn from the lab's own
generator, and the rendered bounce measured back within the vision's target."""
import json

import numpy as np
import pandas as pd
import pytest

from kgsim.experiments import Params
from kgsim.experiments.bounce import BounceConfig, lab_analysis, run_bounce


@pytest.fixture(scope="module")
def dem_bounce_lab(tmp_path_factory):
    from pipelines.render_lab.from_dem import write_dem_lab
    lab = tmp_path_factory.mktemp("dembounce")
    truth = write_dem_lab(lab, tests=("bounce",), quick=True, seed=4, bounce_trials=2)
    return lab, truth


def test_truth_is_the_parabola_construction_of_the_dem_centroid(dem_bounce_lab):
    lab, truth = dem_bounce_lab
    meta = json.loads((lab / "dem_params.json").read_text())
    trials = {t["run_id"]: t for t in meta["bounce_protocol"]["trials"]}
    assert len(truth) == 4 and set(trials) == set(truth["run_id"])
    row = truth.iloc[-1]
    t = trials[row["run_id"]]
    assert row["run_id"].startswith("dem_bounce_stalk")
    # replaying the lab's own drop (its tilt and its miss of the crest) gives its truth
    rec = run_bounce(BounceConfig(surface="stalk", orientation=(t["tilt_deg"], 0.0),
                                  drop_offset=t["drop_offset"]), Params(), seed=123)
    assert rec.H1_mm == pytest.approx(row["H1_mm"], abs=1e-4)
    assert rec.e == pytest.approx(np.sqrt(rec.H1_mm / rec.H0_mm), rel=1e-12)
    # the record is the lab analysis of its own centroid, not the first touch
    pv = rec.provenance
    again = lab_analysis(np.asarray(rec.t_s), pv["x_mm"] / 1000, np.asarray(rec.height_mm) / 1000,
                         np.asarray(rec.orientation_deg))
    assert again["H1_mm"] == pytest.approx(rec.H1_mm, abs=1e-6)
    assert rec.H0_mm > pv["first_touch"]["H0_mm"]
    # the lab's misses are its own draws: small (aimed at a crest), not what a simulation
    # seeded like a calibration's runs (campaign seed + repeat) draws
    offs = [v["drop_offset"] for v in trials.values() if v["drop_offset"] is not None]
    assert len(offs) == 2 and all(abs(o) < 5 * BounceConfig().aim_sd for o in offs)
    sim = [np.random.default_rng(s).normal(0, BounceConfig().aim_sd) for s in range(0, 2000)]
    assert not any(np.isclose(o, sim, rtol=0, atol=1e-12).any() for o in offs)


def test_dem_bounce_lab_measured_back_within_the_vision_target(dem_bounce_lab):
    from kgvision.io import check_lab
    from kgvision.lab import measure_lab
    lab, truth = dem_bounce_lab
    assert check_lab(lab) == []
    m = measure_lab(lab).table().merge(truth, on="run_id", suffixes=("", "_true"))
    assert len(m) == 4
    d = (m["H1_mm"] - m["H1_mm_true"]).abs()
    # kgvision's targets: 0.5 mm median, 1.5 mm worst (the definitions agree: what is left
    # is the imaging)
    assert d.median() < 0.5 and d.max() < 1.5, m[["run_id", "H1_mm", "H1_mm_true"]]
    assert (m["e"] - m["e_true"]).abs().max() < 0.015
    runs = pd.read_csv(lab / "runs.csv")
    assert sorted(runs["surface"].value_counts().tolist()) == [2, 2]


def test_dem_bounce_lab_extras_measured_back(dem_bounce_lab):
    """The tilt, the rebound's sideways speed and (where both see it) the second bounce of the
    rendered drops against the DEM's own (its ideal camera, the same function)."""
    from kgvision.lab import measure_lab
    lab, truth = dem_bounce_lab
    m = measure_lab(lab).table().merge(truth, on="run_id", suffixes=("", "_true"))
    assert m["release_tilt_deg_true"].notna().all() and m["rebound_vx_mps_true"].notna().all()
    dt = (m["release_tilt_deg"] - m["release_tilt_deg_true"]).abs()
    assert dt.max() < 1.5 and (dt <= 3 * m["release_tilt_deg_u"]).all(), m["release_tilt_deg"]
    dv = (m["rebound_vx_mps"] - m["rebound_vx_mps_true"]).abs()
    assert dv.max() < 0.01 and (dv <= 3 * m["rebound_vx_mps_u"] + 1e-3).all()
    both = m["e2"].notna() & m["e2_true"].notna()
    assert ((m["e2"] - m["e2_true"]).abs()[both] < 0.02).all()
    # a drop the vision gives no second bounce says why
    none = m["e2"].isna()
    assert m.loc[none, "extras_reasons"].astype(str).str.contains("e2: ").all()
