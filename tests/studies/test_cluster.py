"""Studies on Dask: a LocalCluster on 127.0.0.1 gives the single-process result, bit for bit.

Small and short on purpose (a few runs, short flights): what is tested is where the chunks
run and how they come back, not the physics (tests/studies/test_montecarlo.py).
"""

from __future__ import annotations

import copy
import operator
import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from studies import cluster
from studies import montecarlo as mc

distributed = pytest.importorskip("distributed", reason="the cluster extra is not installed")

ROOT = Path(__file__).resolve().parents[2]
CASE2 = ROOT / "scenarios" / "montecarlo-case2.toml"


@pytest.fixture(scope="module")
def spec() -> mc.MonteCarloSpec:
    """Six runs in three chunks, flights cut at 3 s (they time out: results still differ)."""
    base = mc.load_montecarlo_spec(CASE2).with_(runs=6, chunk=2, seed=4242)
    doc = copy.deepcopy(base.base_doc)
    doc["cases"][0].setdefault("sim", {})["t_max_s"] = 3.0
    return replace(base, base_doc=doc)


@pytest.fixture(scope="module")
def single(spec: mc.MonteCarloSpec) -> mc.MonteCarloResult:
    return mc.run_montecarlo(spec, workers=1)


def _same(a: mc.MonteCarloResult, b: mc.MonteCarloResult) -> None:
    assert len({r.summary["t_end_s"] for r in a.records}) >= 1
    assert len({repr(r.summary["r_final_m"]) for r in a.records}) == len(a.records)  # distinct
    assert [r.index for r in a.records] == [r.index for r in b.records]
    for x, y in zip(a.records, b.records, strict=True):
        assert pickle.dumps(x.summary) == pickle.dumps(y.summary)  # bit-identical floats
        assert x.sample == y.sample
        assert (x.traj is None) == (y.traj is None)
        if x.traj is not None:
            assert np.array_equal(x.traj, y.traj)
    assert a.params == b.params


@pytest.mark.parametrize("processes", [True, False], ids=["processes", "threads"])
def test_montecarlo_on_a_local_cluster_is_bit_identical(spec, single, processes: bool) -> None:
    # threads: the in-process transport (no socket); processes: TCP on 127.0.0.1
    net = {"host": "127.0.0.1"} if processes else {}
    with distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=processes,
        dashboard_address=None,
        silence_logs=40,
        **net,
    ) as lc:
        seen: list[int] = []
        res = mc.run_montecarlo(
            spec, workers=2, progress=seen.append, scheduler=lc.scheduler_address
        )
        assert seen == [2, 2, 2]  # one progress call per chunk, all of them
        _same(single, res)
        with distributed.Client(lc) as client:  # both workers took part
            assert len(client.scheduler_info()["workers"]) == 2


def test_default_local_cluster_and_process_pool_agree(spec, single, monkeypatch) -> None:
    assert cluster.describe(2, None).startswith("Dask LocalCluster")
    _same(single, mc.run_montecarlo(spec, workers=2))  # a LocalCluster on 127.0.0.1
    monkeypatch.setattr(cluster, "have_dask", lambda: False)  # the fallback without dask
    assert cluster.describe(2, None) == "2 local processes"
    _same(single, mc.run_montecarlo(spec, workers=2))


def test_unreachable_scheduler_is_a_clear_error(spec, monkeypatch) -> None:
    monkeypatch.setattr(cluster, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(cluster.ClusterError, match=r"scheduler: cannot reach tcp://127\.0\.0\.1:9"):
        mc.run_montecarlo(replace(spec, runs=2), scheduler="tcp://127.0.0.1:9")


def test_engine_keeps_order_and_shares(spec) -> None:
    with cluster.Engine(2, cluster.LOCAL) as eng:
        assert eng.map(operator.mul, [3, 1, 2], shared=10) == [30, 10, 20]
        assert eng.map(operator.mul, [5], shared=2) == [10]  # the same cluster, a second batch
    assert cluster.run_ordered(operator.mul, [], 2) == []
    with pytest.raises(ValueError, match="workers: must be an integer >= 1"):
        cluster.Engine(0)


def test_tune_on_a_cluster_equals_in_process(stationary, monkeypatch) -> None:
    """`tandem compare --tune --scheduler`: the same grid scores, in the same order."""
    from studies import compare

    monkeypatch.setattr(compare, "GRID_RANGE", {"c1": (0.8,), "k1": (1.0,), "q1": (4.0, 8.0)})
    monkeypatch.setattr(compare, "GRID_LOS", {"c2": (1.0,), "k2": (0.2,), "q2": (1.0,)})
    monkeypatch.setattr(compare, "TUNING_RUNS", 2)
    one = compare.tune_baseline(stationary)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                  dashboard_address=None, silence_logs=40) as lc:  # fmt: skip
        two = compare.tune_baseline(stationary, workers=2, scheduler=lc.scheduler_address)
    assert pickle.dumps(one.evaluated) == pickle.dumps(two.evaluated)
    assert one.gains == two.gains
