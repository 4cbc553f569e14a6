"""Monte-Carlo study on a local Dask cluster equals the single-process study exactly."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("distributed")

from morphquad.distributed import dask_executor, local_cluster  # noqa: E402
from morphquad.errors import ConfigError  # noqa: E402
from morphquad.montecarlo import METRICS, run_study  # noqa: E402
from morphquad.sim import Scenario  # noqa: E402

SCENARIO = Scenario(name="mc-dask", duration=0.3)
VARY = {"airframe.body_mass": "normal:0.3,0.03", "initial.pos_w[0]": "uniform:-0.2,0.2"}


@pytest.mark.slow  # starts a local Dask cluster (~20 s)
def test_local_cluster_equals_single_process(tmp_path):
    from distributed import Client

    kw = dict(seed=5, vary=VARY, chunk_size=2, progress=False, figures=False)
    cluster = local_cluster(2)
    try:
        with Client(cluster) as client, dask_executor(client) as ex:
            dist = run_study(SCENARIO, 5, tmp_path / "dask", executor=ex, **kw)
            assert client.status == "running"  # a given client is left open
    finally:
        cluster.close()
    local = run_study(SCENARIO, 5, tmp_path / "local", **kw)
    np.testing.assert_array_equal(dist.run_seed, local.run_seed)
    np.testing.assert_array_equal(dist.status, local.status)
    for m in METRICS:
        np.testing.assert_array_equal(dist.metrics[m], local.metrics[m])  # same seeds: exact
    assert sorted(p.name for p in (tmp_path / "dask" / "chunks").iterdir()) == [
        "chunk_00000.npz",
        "chunk_00001.npz",
        "chunk_00002.npz",
    ]


def test_exactly_one_cluster_option():
    with pytest.raises(ConfigError, match="exactly one"):
        dask_executor(workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ConfigError, match="exactly one"):
        dask_executor()
    with pytest.raises(ConfigError, match="workers"):
        dask_executor(workers=0)  # refused before any cluster starts
    with pytest.raises(ConfigError, match="PROTOCOL://HOST:PORT"):
        dask_executor(scheduler="localhost")
    with pytest.raises(ConfigError, match="workers"):
        local_cluster(0)


@pytest.mark.slow  # starts a local Dask cluster (~20 s)
def test_executor_closes_the_cluster_it_started(tmp_path):
    kw = dict(seed=5, chunk_size=2, progress=False, figures=False)
    with dask_executor(workers=1) as ex:
        res = run_study(SCENARIO, 2, tmp_path, executor=ex, **kw)
        client = ex.client
    assert res.n_runs == 2 and client.status == "closed" and ex.client is None
