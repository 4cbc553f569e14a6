"""Monte-Carlo study on a local Dask cluster equals the single-process study exactly."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("distributed")

from morphquad.distributed import local_cluster, run_study_distributed  # noqa: E402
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
        with Client(cluster) as client:
            dist = run_study_distributed(SCENARIO, 5, tmp_path / "dask", client=client, **kw)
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


def test_exactly_one_cluster_option(tmp_path):
    with pytest.raises(ConfigError, match="exactly one"):
        run_study_distributed(SCENARIO, 2, tmp_path, workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(ConfigError, match="workers"):
        local_cluster(0)
