"""Tests of morphquad.results: netCDF round trip, CSV export, runs that end early.

Sources of the expected values: the SimResult contract (results.py docstrings: save/load give the
same arrays and status; to_csv is one flat table with units in the headers) and sim.py's (a run that
leaves the divergence limits ends with that status and the data up to that point, no traceback).
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from morphquad.disturbances import ChannelDisturbance, Sine, Step
from morphquad.errors import ConfigError, ExitStatus
from morphquad.results import load_result
from morphquad.sim import Scenario, simulate


@pytest.fixture(scope="module")
def short_run():
    # 0.2 s of hover under a roll sine: every logged variable is non-trivial
    return simulate(
        Scenario(name="short", duration=0.2, disturbance=ChannelDisturbance(roll=Sine(8.0, 2.0)))
    )


def test_save_load_round_trip(short_run, tmp_path):
    r = short_run
    path = r.save(tmp_path / "run.nc")
    back = load_result(path)
    assert back.status is r.status is ExitStatus.SUCCESS
    assert back.scenario == "short"
    assert back.meta == r.meta
    np.testing.assert_array_equal(back.t, r.t)
    assert set(back.data) == set(r.data)
    for name, arr in r.data.items():
        if name == "tilt_scale":
            continue  # known bug, see test_round_trip_keeps_tilt_scale
        assert back[name].dtype == arr.dtype, name
        np.testing.assert_array_equal(back[name], arr, err_msg=name)  # netCDF float64 is lossless


def test_round_trip_keeps_tilt_scale(short_run, tmp_path):
    back = load_result(short_run.save(tmp_path / "run.nc"))
    assert back["tilt_scale"].dtype == short_run["tilt_scale"].dtype
    np.testing.assert_array_equal(back["tilt_scale"], short_run["tilt_scale"])


def test_save_rejects_other_suffixes(short_run, tmp_path):
    with pytest.raises(ConfigError, match=r"\.nc"):
        short_run.save(tmp_path / "run.h5")


def test_csv_is_readable_by_pandas(short_run, tmp_path):
    r = short_run
    df = pd.read_csv(r.to_csv(tmp_path / "run.csv"), index_col=0)
    assert df.index.name == "time (s)"
    assert len(df) == len(r.t)
    for col in ("pos_w[x] (m)", "euler[roll] (rad)", "rotor_speed[1] (rad/s)", "saturated[4]"):
        assert col in df.columns, col
    np.testing.assert_allclose(df["euler[roll] (rad)"].to_numpy(), r["euler"][:, 0], rtol=1e-15)
    # one column per component: 3 x 3 inertia gives 9 columns
    assert sum(c.startswith("inertia[") for c in df.columns) == 9


def test_diverging_run_ends_with_a_status():
    # 1e4 rad/s^2 on roll from 0.1 s exceeds any rotor authority (the vehicle's roll acceleration
    # authority is a few hundred rad/s^2): the rate passes the 60 rad/s limit within ~10 ms.
    t0 = 0.1
    r = simulate(
        Scenario(name="diverge", duration=0.5, disturbance=ChannelDisturbance(roll=Step(1e4, t0)))
    )
    assert r.status in (ExitStatus.DIVERGED, ExitStatus.NAN)
    assert not r.ok
    n = len(r.t)
    assert t0 / r.meta["dt"] < n < 0.5 / r.meta["dt"]  # truncated after the step, before the end
    for arr in r.data.values():
        assert len(arr) == n
        assert np.all(np.isfinite(arr))  # data up to the end point are valid
    assert np.max(np.abs(r["euler"][:, 0])) > 0.05  # the vehicle did start to roll over
    with pytest.raises(KeyError, match="available"):
        r["no_such_variable"]
