"""The examples run (with a short duration) and show what they claim."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses/equinox look the module up while building classes
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_custom_controller(capsys):
    out = _load("custom_controller").main(duration=2.0)
    # PD leaves d / Kp = 0.02 rad under the 2 rad/s^2 step; the PID's integral removes it (its
    # slow mode of s^3 + 20 s^2 + 100 s + 200 leaves about a quarter after 1.8 s, measured 0.23)
    assert out["pd"] == pytest.approx(0.02, rel=0.1)
    assert out["pid"] < 0.3 * out["pd"]
    assert "pid" in capsys.readouterr().out


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_custom_observer():
    out = _load("custom_observer").main(duration=1.5)
    assert all(v < 1e-2 for v in out.values())  # both observers hold the position (m)


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_first_study(capsys):
    rows = _load("first_study").main(duration=2.5)
    assert all(r["status"] == "SUCCESS" for r in rows.values())
    gpi, pd = rows["GPI (m=4)"], rows["PD"]
    assert pd["max_horizontal_m"] > 10 * gpi["max_horizontal_m"]
    assert "ESO (m=1)" in capsys.readouterr().out


@pytest.mark.slow  # compiles a scalarised batch (~20 s on 2 cores)
def test_user_observer_runs_in_a_scalarised_batch():
    # a user's component needs nothing to run in the scalarised layout: it equals looped runs
    from morphquad.disturbances import ChannelDisturbance, Sine
    from morphquad.montecarlo import scenario_for_run, simulate_batch
    from morphquad.sim import ControllerConfig, Scenario, simulate

    obs = _load("custom_observer").PlacedESO()
    sc = Scenario(
        name="user-observer",
        duration=0.2,
        disturbance=ChannelDisturbance(roll=Sine(8.0, 2.0)),
        controller=ControllerConfig(observer=obs),
    )
    vary = {"airframe.body_mass": "scale_normal:0.05"}
    res = simulate_batch(sc, 2, seed=1, vary=vary, chunk_size=2, layout="scalar")
    single = simulate(scenario_for_run(sc, 1, 1, vary))
    np.testing.assert_allclose(res.logs["est_f"][1], single["est_f"], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(res.logs["pos_w"][1], single["pos_w"], rtol=1e-9, atol=1e-12)


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_tune_own_vehicle_quick(tmp_path, capsys):
    out = _load("tune_own_vehicle").main(quick=True, out=tmp_path)
    text = capsys.readouterr().out
    # the steps the example claims: analysis before and after, the table, the file read back
    assert "start design: least disk margin" in text and "tuned design:" in text
    assert (tmp_path / "my-vehicle-hover-tuned.toml").is_file()
    assert out["kp"] > 0 and np.isfinite(out["p95_tuned"])
