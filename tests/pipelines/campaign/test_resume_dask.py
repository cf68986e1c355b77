"""A killed campaign resumes without repeating a run; Dask gives the local pool's result."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from pipelines.campaign import ResultStore, RunSpec, run_campaign, run_key
from pipelines.campaign.analytic import AnalyticBench, synthetic_lab

DRIVER = """
import sys
from pipelines.campaign import run_campaign
from pipelines.campaign.analytic import AnalyticBench, synthetic_lab
out, log, delay, workers = sys.argv[1:5]
run_campaign(synthetic_lab(), AnalyticBench(delay_s=float(delay), log_path=log), None, out,
             quick=True, workers=int(workers), progress=False)
"""


def _params(out):
    d = json.loads((out / "calibration.json").read_text())
    return {k: v["value"] for k, v in d["parameters"].items()}


def _logged_keys(log):
    bench = AnalyticBench()
    if not log.exists():
        return []
    return [run_key(RunSpec.from_dict(json.loads(line)["spec"]), bench.version, bench.effects)
            for line in log.read_text().splitlines()]


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The quick campaign, uninterrupted, on the local process pool (2 workers)."""
    out = tmp_path_factory.mktemp("ref")
    res = run_campaign(synthetic_lab(), AnalyticBench(), None, out, quick=True, workers=2,
                       progress=False)
    with ResultStore(out / "runs.sqlite") as st:
        keys = st.keys()
    return _params(out), keys, res, out


def test_killed_campaign_resumes_without_repeating(tmp_path, reference):
    ref_params, ref_keys, _, _ = reference
    out, log1, log2 = tmp_path / "out", tmp_path / "calls1.log", tmp_path / "calls2.log"
    proc = subprocess.Popen([sys.executable, "-c", DRIVER, str(out), str(log1), "0.1", "2"],
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    store_path = out / "runs.sqlite"
    t0 = time.time()
    try:
        while time.time() - t0 < 120:
            if store_path.exists():
                with ResultStore(store_path) as st:
                    if st.count() >= 20:
                        break
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            time.sleep(0.05)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)   # the driver and its pool workers, mid-campaign
        proc.wait(30)
    with ResultStore(store_path) as st:
        stored1 = st.keys()
    assert 20 <= len(stored1) < len(ref_keys)
    assert not (out / "calibration.json").exists()
    # restart: finishes, and no run stored before the kill is simulated again
    run_campaign(synthetic_lab(), AnalyticBench(log_path=str(log2)), None, out, quick=True,
                 workers=0, progress=False)
    again = _logged_keys(log2)
    assert len(again) == len(set(again)), "a run was simulated twice after the restart"
    assert not set(again) & stored1
    with ResultStore(store_path) as st:
        assert st.keys() == ref_keys and st.count() == len(stored1) + len(again)
    assert _params(out) == pytest.approx(ref_params, rel=1e-12, abs=1e-12)
    assert len(_logged_keys(log1)) >= len(stored1)


class _InterruptAfter:
    """Raises KeyboardInterrupt (Ctrl-C) on its n-th call."""
    version, effects = AnalyticBench().version, ()

    def __init__(self, n):
        self.n, self.calls, self.bench = n, 0, AnalyticBench()

    def __call__(self, spec):
        self.calls += 1
        if self.calls == self.n:
            raise KeyboardInterrupt
        return self.bench(spec)


def test_ctrl_c_keeps_finished_runs(tmp_path, reference):
    ref_params, ref_keys, _, _ = reference
    sim = _InterruptAfter(25)
    with pytest.raises(KeyboardInterrupt):
        run_campaign(synthetic_lab(), sim, None, tmp_path, quick=True, workers=0,
                     progress=False)
    with ResultStore(tmp_path / "runs.sqlite") as st:
        assert st.count() == 24
    sim2 = _InterruptAfter(10 ** 9)
    run_campaign(synthetic_lab(), sim2, None, tmp_path, quick=True, workers=0, progress=False)
    assert sim2.calls == len(ref_keys) - 24
    assert _params(tmp_path) == pytest.approx(ref_params, rel=1e-12, abs=1e-12)


def test_dask_local_cluster_gives_the_local_pool_result(tmp_path, reference):
    from distributed import LocalCluster
    ref_params, ref_keys, ref, ref_out = reference
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                      protocol="tcp", dashboard_address=None) as cluster:
        res = run_campaign(synthetic_lab(), AnalyticBench(), None, tmp_path, quick=True,
                           scheduler=cluster.scheduler_address, progress=False)
    assert _params(tmp_path) == pytest.approx(ref_params, rel=1e-12, abs=1e-12)
    # the same calibration.json, to the byte, as the local pool's in another folder
    assert (tmp_path / "calibration.json").read_bytes() == \
        (ref_out / "calibration.json").read_bytes()
    assert res.session["scheduler"] == cluster.scheduler_address
    assert cluster.scheduler_address.startswith("tcp://")
    assert res.session["n_simulated_this_session"] == len(ref_keys)
    prov = json.loads((tmp_path / "provenance.json").read_text())["campaign_session"]
    assert prov["scheduler"] == cluster.scheduler_address
    with ResultStore(tmp_path / "runs.sqlite") as st:
        assert st.keys() == ref_keys


def test_quick_campaign_meets_the_issue_tolerances(reference):
    """--quick: both restitutions and stalk-steel static friction within 0.03 of the truth,
    the pile angle reproduced within 0.5 deg by the calibrated set."""
    from pipelines.paper import CALIBRATED
    _, keys, res, _ = reference
    for n in ("stalk_steel_csf", "stalk_steel_cr", "stalk_stalk_cr"):
        assert abs(res.parameters[n].value - CALIBRATED[n]) < 0.03
    pile = [c for c in res.confirmation if c["test"] == "pile"][0]
    assert pile["n_sim"] == 2 and abs(pile["sim_mean"] - pile["lab_mean"]) < 0.5
    exact = AnalyticBench(noise=0)(RunSpec("pile", {}, res.values()))["angle_deg"]
    assert abs(exact - pile["lab_mean"]) < 0.5
    # 57 calibration runs + 9 screening runs, every one stored
    assert res.n_simulations == 57 and len(keys) == 57 + 9
