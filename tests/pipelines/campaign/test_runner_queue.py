"""``Runner.submit`` / ``wait``: batches submitted before the earlier ones are waited for
share the local pool's queue; each gets its own results in its specs' order, a run asked
for twice runs once, and the answers are those of running the batches one by one."""
from pipelines.campaign import ResultStore, Runner, RunSpec
from pipelines.campaign.analytic import AnalyticBench

P = {"stalk_steel_cr": 0.6, "stalk_steel_csf": 0.4, "stalk_stalk_csf": 0.4,
     "stalk_stalk_crf": 0.07, "stalk_steel_crf": 0.15, "stalk_stalk_cr": 0.45}


def _batches():
    a = [RunSpec("bounce", {"surface": "steel", "release_height_mm": h}, P, s)
         for h in (300, 350) for s in range(3)]
    b = [RunSpec("pile", {}, {**P, "stalk_stalk_csf": 0.3 + 0.05 * i}, 1) for i in range(3)]
    return a, b + a[:1]                         # the last one asked for by both


def test_overlapping_batches_give_the_one_by_one_answers(tmp_path):
    a, b = _batches()
    with ResultStore(tmp_path / "one.sqlite") as st, \
            Runner(AnalyticBench(), st, workers=0, progress=False) as r:
        ref_a, ref_b = r.run(a), r.run(b)
    with ResultStore(tmp_path / "two.sqlite") as st, \
            Runner(AnalyticBench(), st, workers=2, progress=False) as r:
        ba = r.submit(a, "a")
        bb = r.submit(b, "b")
        got_b = r.wait(bb)              # the later batch first
        got_a = r.wait(ba)
        assert r.wait(ba) == got_a      # waiting again gives the same
        assert r.stats.simulated == 9 and st.count() == 9   # 6 + 4 asked, 1 shared
        assert r.run(a + b) == ref_a + ref_b and r.stats.simulated == 9   # all from the store
    assert got_a == ref_a and got_b == ref_b
    assert [x["_status"] for x in got_a + got_b] == ["ok"] * 10


def test_without_a_pool_submit_runs_at_once(tmp_path):
    a, _ = _batches()
    with ResultStore(tmp_path / "r.sqlite") as st, \
            Runner(AnalyticBench(), st, workers=0, progress=False) as r:
        batch = r.submit(a)
        assert st.count() == 6 and r.stats.simulated == 6
        assert r.wait(batch) == r.run(a)


class _InlinePool:
    """A pool that runs each submitted call at once (its future is done) and records the
    order the runner handed the runs over in."""

    def __init__(self):
        self.order = []

    def submit(self, fn, sim, spec):
        from concurrent.futures import Future
        self.order.append((spec.test, spec.seed))
        f = Future()
        f.set_result(fn(sim, spec))
        return f


class _Timed:
    """A pile 'takes' 30 s, a slope 1 s (``expected_wall_s``: the runner's queue order)."""
    version = "timed-1"

    def expected_wall_s(self, spec):
        return {"pile": 30.0, "slope": 1.0}[spec.test]

    def __call__(self, spec):
        return {"angle_deg": 30.0 + spec.seed}


def test_a_long_run_submitted_later_goes_before_the_short_ones_waiting(tmp_path):
    short = [RunSpec("slope", {}, P, s) for s in range(6)]
    long_ = [RunSpec("pile", {}, P, s) for s in range(2)]
    pool = _InlinePool()
    with ResultStore(tmp_path / "r.sqlite") as st, \
            Runner(_Timed(), st, workers=2, progress=False, pool=pool) as r:
        a = r.submit(short, "confirm")          # 3 handed over (2 workers + 1 waiting)
        b = r.submit(long_, "design")
        assert [x["angle_deg"] for x in r.wait(b)] == [30.0, 31.0]
        assert [x["angle_deg"] for x in r.wait(a)] == [30.0 + i for i in range(6)]
    assert pool.order == [("slope", 0), ("slope", 1), ("slope", 2), ("pile", 0), ("pile", 1),
                          ("slope", 3), ("slope", 4), ("slope", 5)]
