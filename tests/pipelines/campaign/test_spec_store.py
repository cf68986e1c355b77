"""Run keys, the SQLite store, the lab summary and the campaign file."""
import multiprocessing
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from kgvision.errors import UserError
from pipelines.campaign import LabSummary, ResultStore, RunSpec, Simulator, load_campaign, run_key
from pipelines.campaign.analytic import AnalyticBench

SPEC = RunSpec("bounce", {"surface": "steel", "release_height_mm": 350},
               {"stalk_steel_cr": 0.656, "stalk_steel_csf": 0.372}, 3, {"quick": True})


def test_key_is_stable_and_canonical():
    k = run_key(SPEC, "v1", ("drag",))
    # same inputs in another order / number type / effects order give the same key
    same = RunSpec("bounce", {"release_height_mm": 350.0, "surface": "steel"},
                   {"stalk_steel_csf": 0.372, "stalk_steel_cr": 0.1 * 6.56}, 3, {"quick": True})
    assert run_key(same, "v1", ["drag"]) == k
    assert len(k) == 64 and int(k, 16) >= 0
    # a fresh interpreter (other hash seed) computes the same key
    code = ("from pipelines.campaign import RunSpec, run_key;"
            "print(run_key(RunSpec('bounce', {'surface': 'steel', 'release_height_mm': 350},"
            "{'stalk_steel_cr': 0.656, 'stalk_steel_csf': 0.372}, 3, {'quick': True}),"
            "'v1', ('drag',)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={"PYTHONHASHSEED": "123", "PATH": ""}).stdout.strip()
    assert out == k


@pytest.mark.parametrize("change", [
    dict(params={"stalk_steel_cr": 0.657, "stalk_steel_csf": 0.372}),
    dict(seed=4), dict(conditions={"surface": "stalk", "release_height_mm": 350}),
    dict(options={"quick": False}), dict(test="slope")])
def test_key_changes_with_any_input(change):
    d = {"test": SPEC.test, "conditions": SPEC.conditions, "params": SPEC.params,
         "seed": SPEC.seed, "options": SPEC.options, **change}
    assert run_key(RunSpec(**d), "v1", ("drag",)) != run_key(SPEC, "v1", ("drag",))


def test_key_changes_with_model_version_and_effects():
    k = run_key(SPEC, "v1", ("drag",))
    assert run_key(SPEC, "v2", ("drag",)) != k
    assert run_key(SPEC, "v1", ()) != k
    assert Simulator(AnalyticBench(), "v1", ("drag",)).key(SPEC) == k


def _writer(path, start, n):
    with ResultStore(path) as st:
        for i in range(start, start + n):
            st.put(f"k{i:04d}", RunSpec("slope", {}, {"stalk_steel_csf": i / 1000}, i),
                   {"angle_deg": float(i)})


def test_store_put_once_and_concurrent_writers(tmp_path):
    path = tmp_path / "runs.sqlite"
    with ResultStore(path) as st:
        assert st.put("a", SPEC, {"H1_mm": 99.8, "e": float("nan")})
        assert not st.put("a", SPEC, {"H1_mm": 0.0})      # stored once, first value kept
        got = st.get("a")
        assert got["H1_mm"] == 99.8 and got["e"] != got["e"] and got["_status"] == "ok"
        assert st.get("missing") is None
    ctx = multiprocessing.get_context("spawn")
    procs = [ctx.Process(target=_writer, args=(str(path), 100 * j, 60)) for j in range(3)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    with ResultStore(path) as st:
        assert st.count() == 181
        assert st.get("k0259")["angle_deg"] == 259.0
        assert len(st.table()) == 181


def test_lab_summary_errors_name_row_and_column():
    good = pd.DataFrame([{"test": "slope", "observable": "angle_deg", "condition": "",
                          "mean": 22.4, "std": 0.1, "n": 7}])
    lab = LabSummary.from_frame(good)
    v = lab.find("slope", "angle_deg", {})
    assert v.u == pytest.approx(0.1 / 7 ** 0.5)
    with pytest.raises(UserError, match="row 1, column 'mean'"):
        LabSummary.from_frame(good.assign(mean="abc"))
    with pytest.raises(UserError, match="row 1, column 'n'"):
        LabSummary.from_frame(good.assign(n=0))
    with pytest.raises(UserError, match="missing column"):
        LabSummary.from_frame(good.drop(columns="std"))
    with pytest.raises(UserError, match="no measurement of bounce/H1_mm"):
        lab.find("bounce", "H1_mm", {"surface": "steel"})


def test_campaign_file_default_quick_and_errors(tmp_path):
    full, quick = load_campaign(), load_campaign(quick=True)
    assert [s["name"] for s in full.steps] == ["slope", "bounce_steel", "bounce_stalk",
                                                 "stacking", "throw"]
    from pipelines.campaign.config import sweep_levels
    assert list(sweep_levels(full.steps[0])) == pytest.approx(
        [0.25, 0.30, 0.35, 0.40, 0.45, 0.50, 0.55])
    assert len(sweep_levels(quick.steps[0])) == 4 and quick.steps[0]["repeats"] == 1
    assert full.sha256 == quick.sha256
    text = load_campaign().source
    bad = tmp_path / "bad.toml"
    bad.write_text(open(text).read().replace('kind = "sweep"', 'kind = "sweeep"', 1))
    with pytest.raises(UserError, match=r"bad.toml: step 1 \(slope\) kind"):
        load_campaign(bad)
    bad.write_text("[campaign\n")
    with pytest.raises(UserError, match="not a valid TOML"):
        load_campaign(bad)


def test_summarize_measurements_groups_by_condition():
    from pipelines.campaign.lab import summarize_measurements
    df = pd.DataFrame(
        [{"test": "bounce", "surface": "steel", "release_height_mm": 350, "H1_mm": h,
          "H1_mm_u": 0.6} for h in (98.0, 100.0, 102.0, float("nan"))]
        + [{"test": "throw", "rpm": r, "distance_mm": d} for r, d in
           ((400, 600.0), (400, 610.0), (500, 700.0))])
    lab = summarize_measurements(df)
    b = lab.find("bounce", "H1_mm", {"surface": "steel", "release_height_mm": 350})
    assert (b.mean, b.std, b.n) == (100.0, 2.0, 3)
    assert b.u_instr == pytest.approx(0.6 / 3 ** 0.5)
    assert b.u == pytest.approx((4 / 3 + 0.36 / 3) ** 0.5)
    assert lab.find("throw", "distance_mm", {"rpm": 400}).mean == 605.0
    assert lab.find("throw", "distance_mm", {"rpm": 500}).n == 1


def test_pile_photos_are_averaged_per_pile_when_runs_csv_names_the_piles():
    from pipelines.campaign.lab import summarize_measurements
    # three piles, two photos each (front and back); one photo names no pile: its own pile
    ang = {"a": (24.0, 26.0), "b": (28.0, 30.0), "c": (20.0, 22.0)}
    rows = [{"run_id": f"{p}{i}", "test": "pile", "pile_id": p, "angle_deg": a,
             "angle_deg_u": 0.2} for p, v in ang.items() for i, a in enumerate(v)]
    rows.append({"run_id": "lone", "test": "pile", "pile_id": "", "angle_deg": 27.0,
                 "angle_deg_u": 0.2})
    v = summarize_measurements(pd.DataFrame(rows)).find("pile", "angle_deg", {})
    # pile means 25, 29, 21 and the lone 27: mean 25.5, sd of the four pile means
    assert (v.mean, v.n, v.n_piles) == (25.5, 4, 0)
    assert v.std == pytest.approx(np.std([25.0, 29.0, 21.0, 27.0], ddof=1))
    # one pile photographed four times: the photos' scatter, flagged as one pile
    one = [{"run_id": f"p{i}", "test": "pile", "pile_id": "P1", "angle_deg": a}
           for i, a in enumerate((25.0, 27.0, 29.0, 31.0))]
    v1 = summarize_measurements(pd.DataFrame(one)).find("pile", "angle_deg", {})
    assert (v1.mean, v1.n, v1.n_piles) == (28.0, 4, 1)
    # without the column every photo is a pile of its own (the contract)
    v0 = summarize_measurements(pd.DataFrame(one).drop(columns="pile_id")).find(
        "pile", "angle_deg", {})
    assert (v0.mean, v0.n, v0.n_piles) == (28.0, 4, 0)
    # the summary keeps n_piles through its CSV form, and checks it
    lab = LabSummary.from_frame(summarize_measurements(pd.DataFrame(one)).to_frame())
    assert lab.find("pile", "angle_deg", {}).n_piles == 1
    bad = summarize_measurements(pd.DataFrame(one)).to_frame().assign(n_piles=-1)
    with pytest.raises(UserError, match="row 1, column 'n_piles'"):
        LabSummary.from_frame(bad)


class _Flaky:
    """Fails on odd seeds; returns a kgvision record otherwise."""
    version, effects = "flaky-1", ()

    def __init__(self):
        self.calls = 0

    def __call__(self, spec):
        from kgvision.records import SlopeRecord
        self.calls += 1
        if spec.seed % 2:
            raise RuntimeError("DEM blew up")
        return SlopeRecord(run_id="sim", source="sim", angle_deg=20.0 + spec.seed, mu=0.4)


def test_runner_stores_failures_and_records(tmp_path):
    from pipelines.campaign import Runner
    sim = _Flaky()
    specs = [RunSpec("slope", {}, {"stalk_steel_csf": 0.3}, s) for s in range(4)]
    with ResultStore(tmp_path / "r.sqlite") as st:
        with Runner(sim, st, workers=0, progress=False) as r:
            res = r.run(specs + specs[:1])
            assert [x["_status"] for x in res] == ["ok", "failed", "ok", "failed", "ok"]
            assert res[2]["angle_deg"] == 22.0 and "DEM blew up" in res[1]["_error"]
            assert sim.calls == 4 and r.stats.failed == 2
            r.run(specs)
            assert sim.calls == 4                     # failures are results: not rerun
        with Runner(sim, st, workers=0, progress=False, retry_failed=True) as r:
            r.run(specs)
            assert sim.calls == 6 and st.count("failed") == 2


class _Timed:
    """Runs nothing: records the order it is called in; a pile 'takes' 30 s, a slope 1 s
    (``expected_wall_s``), and the stored wall time is what the runner measures."""
    version = "timed-1"

    def __init__(self):
        self.calls = []

    def expected_wall_s(self, spec):
        return {"pile": 30.0, "slope": 1.0}[spec.test]

    def __call__(self, spec):
        self.calls.append((spec.test, spec.seed))
        return {"angle_deg": 30.0 + spec.seed}


def test_runner_starts_the_longest_runs_first_and_returns_in_spec_order(tmp_path):
    from pipelines.campaign import Runner
    sim = _Timed()
    specs = [RunSpec("slope", {}, {}, s) for s in range(3)] + \
        [RunSpec("pile", {}, {}, s) for s in range(2)]
    with ResultStore(tmp_path / "r.sqlite") as st, \
            Runner(sim, st, workers=0, progress=False) as r:
        res = r.run(specs)
        # the simulator's estimate: piles first, ties in their order
        assert sim.calls == [("pile", 0), ("pile", 1), ("slope", 0), ("slope", 1), ("slope", 2)]
        assert [x["angle_deg"] for x in res] == [30.0, 31.0, 32.0, 30.0, 31.0]
        # once the store has finished runs, their mean wall time ranks the tests
        st._con.execute("UPDATE runs SET wall_s = CASE test WHEN 'slope' THEN 50 ELSE 2 END")
        assert st.mean_wall_s() == {"slope": 50.0, "pile": 2.0}
        sim.calls.clear()
        r.run([RunSpec("pile", {}, {}, 7), RunSpec("slope", {}, {}, 7)])
        assert sim.calls == [("slope", 7), ("pile", 7)]
