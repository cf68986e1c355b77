"""The same answer everywhere (issue 15, point 3): a campaign run cold and warm, with one and
two workers, in different folders, writes the same calibration.json to the byte; the run keys
and the pile's filling key change with everything that changes a result."""
from __future__ import annotations

import dataclasses
import json

import pandas as pd
import pytest

from pipelines import cli
from pipelines.campaign import RunSpec, run_campaign
from pipelines.campaign.analytic import AnalyticBench, synthetic_lab
from pipelines.campaign.dem import DEMBench
from pipelines.campaign.runner import RunEnvironmentError, Runner
from pipelines.campaign.store import ResultStore


def _tables(out):
    return {p.name: p.read_bytes() for p in sorted((out / "tables").glob("*.csv"))}


def test_cold_warm_one_two_workers_give_identical_files(tmp_path):
    lab = synthetic_lab()
    a, b = tmp_path / "a", tmp_path / "elsewhere" / "b"
    run_campaign(lab, AnalyticBench(), None, a, quick=True, workers=1, progress=False)
    cold_1 = (a / "calibration.json").read_bytes()
    tables_1 = _tables(a)
    sess = json.loads((a / "provenance.json").read_text())["campaign_session"]
    assert sess["n_simulated_this_session"] == 66 and sess["workers"] == 1
    # warm (every run from the store) with two workers
    run_campaign(lab, AnalyticBench(), None, a, quick=True, workers=2, progress=False)
    sess = json.loads((a / "provenance.json").read_text())["campaign_session"]
    assert sess["n_simulated_this_session"] == 0 and sess["n_reused_from_store"] >= 66
    assert (a / "calibration.json").read_bytes() == cold_1
    # cold, two workers, another folder
    run_campaign(lab, AnalyticBench(), None, b, quick=True, workers=2, progress=False)
    assert (b / "calibration.json").read_bytes() == cold_1
    assert _tables(b) == tables_1 and len(tables_1) > 10
    d = json.loads(cold_1)
    assert d["simulations"] == 66 and d["n_simulations"] == 57
    text = cold_1.decode()
    # nothing of the session: no folder, no time, no counts of this session
    for s in (str(tmp_path), "started_at", "run_time_s", "n_reused", "this_session"):
        assert s not in text


def _measurements(tmp_path):
    bench = AnalyticBench(noise=0.0)
    rows = []
    for i, (test, cond, obs) in enumerate([
            ("slope", {}, "angle_deg"),
            ("bounce", {"surface": "steel", "release_height_mm": 350}, "H1_mm")]):
        r = bench(RunSpec(test, cond, {}, 0, {}))
        rows.append({"run_id": f"r{i}", "test": test, "source": "lab", **cond, obs: r[obs]})
    m = tmp_path / "m" / "measurements.csv"
    m.parent.mkdir()
    pd.DataFrame(rows).to_csv(m, index=False)
    return m


def test_kg_calibrate_same_bytes_in_two_folders_and_warm(tmp_path, capsys):
    m = _measurements(tmp_path)
    lab = tmp_path / "lab"
    lab.mkdir()
    files = []
    for out, workers in ((tmp_path / "o1", "0"), (tmp_path / "o2", "2"), (tmp_path / "o1", "1")):
        assert cli.main(["calibrate", str(lab), "-o", str(out), "--quick", "--workers", workers,
                         "--simulator", "analytic", "--measurements", str(m), "--no-progress",
                         "--no-report"]) == 0
        files.append((out / "calibration.json").read_bytes())
    assert files[0] == files[1] == files[2]
    cal = json.loads(files[0])
    assert abs(cal["parameters"]["stalk_steel_cr"]["value"] - 0.656) < 0.01


def _key(bench, spec):
    from pipelines.campaign.spec import as_simulator
    return as_simulator(bench).key(spec)


def test_dem_run_key_changes_with_engine_template_seed_step_skin(monkeypatch):
    import kgsim.experiments._engine as E
    import kgsim.experiments.pile as P
    bench = DEMBench()
    bounce = RunSpec("bounce", {"surface": "steel", "release_height_mm": 350}, {}, 1,
                     {"quick": True})
    pile = RunSpec("pile", {}, {}, 1, {"quick": True})
    k_b, k_p = _key(bench, bounce), _key(bench, pile)
    assert k_b == _key(DEMBench(), bounce)        # stable
    # seed
    assert _key(bench, dataclasses.replace(bounce, seed=2)) != k_b
    # the stalk template
    assert _key(bench, dataclasses.replace(
        bounce, conditions={**bounce.conditions, "template": "small"})) != k_b
    # the quick pile's time step and Verlet skin
    for field, v in (("dt_fraction", 0.2), ("skin_mm", 2.0)):
        monkeypatch.setattr(P, "QUICK", dataclasses.replace(P.QUICK, **{field: v}))
        assert _key(bench, pile) != k_p, field
        monkeypatch.setattr(P, "QUICK", dataclasses.replace(P.QUICK))
    monkeypatch.undo()
    assert _key(bench, pile) == k_p
    # the engine's source
    monkeypatch.setattr(E, "engine_version", lambda: "edited")
    assert _key(bench, bounce) != k_b and _key(bench, pile) != k_p


def test_pile_fill_key_changes_with_engine_template_seed_step_skin(monkeypatch):
    import kgsim.experiments._engine as E
    from kgsim.experiments import Params
    from kgsim.experiments._cache import key_of
    from kgsim.experiments.pile import QUICK, _fill_key
    k0 = key_of(_fill_key(QUICK, 1, Params()))
    assert key_of(_fill_key(QUICK, 1, Params())) == k0
    assert key_of(_fill_key(QUICK, 2, Params())) != k0
    for field, v in (("dt_fraction", 0.2), ("skin_mm", 2.0),
                     ("mix", (("small", 6), ("medium", 15)))):
        assert key_of(_fill_key(dataclasses.replace(QUICK, **{field: v}), 1, Params())) != k0
    monkeypatch.setattr(E, "templates_signature", lambda names: "other-geometry")
    assert key_of(_fill_key(QUICK, 1, Params())) != k0
    monkeypatch.setattr(E, "engine_version", lambda: "edited")
    assert key_of(_fill_key(QUICK, 1, Params())) != k0


def test_engine_version_hashes_the_source():
    import kgsim.experiments._engine as E
    v = E.engine_version()
    assert "+src." in v and len(v.split("+src.")[1]) == 16


class _OutOfMemoryOnce:
    version, effects = "oom-test", ()

    def __call__(self, spec):
        if spec.seed == 1:
            raise MemoryError("no memory")
        if spec.seed == 2:
            raise RuntimeError("the trial could not be measured")
        return {"y": float(spec.seed)}


def test_machine_failures_are_not_stored_trial_failures_are(tmp_path):
    specs = [RunSpec("t", {}, {}, s) for s in (0, 1, 2)]
    with ResultStore(tmp_path / "runs.sqlite") as st:
        with Runner(_OutOfMemoryOnce(), st, workers=0, progress=False) as r:
            with pytest.raises(RunEnvironmentError, match="MemoryError"):
                r.run(specs)
        # the good run and the trial's own failure are stored; the machine's failure is not
        assert st.count() == 2 and st.count("failed") == 1
