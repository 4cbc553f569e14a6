"""Per-axis attitude gains in the scenario file: ``[controller.roll]``, ``[controller.pitch]``,
``[controller.yaw]`` (``kp``, ``kd``, ``observer_bandwidth``), read by the loader, validated
with the field named, built into the channels, and written back by the tuning writer."""

from __future__ import annotations

import tomllib

import pytest

import morphquad as mq
from morphquad.config.scenario import AxisGains, ControllerConfig
from morphquad.errors import ConfigError, MorphquadError
from morphquad.scenario import list_scenarios, scenario_from_dict
from morphquad.sim import build_model
from morphquad.tuning import design_scenario, parse_params, write_scenario

BASE = {"duration": 1.0, "controller": {"kp": 100.0, "kd": 20.0}}


def _with_axis(axis: str, table: dict) -> dict:
    return {**BASE, "controller": {**BASE["controller"], axis: table}}


def test_axis_tables_override_the_shared_gains_in_the_built_channels():
    sc = scenario_from_dict(_with_axis("pitch", {"kp": 150.0, "observer_bandwidth": 70.0}))
    assert sc.controller.axes[1] == AxisGains(kp=150.0, observer_bandwidth=70.0)
    roll, pitch, yaw = build_model(sc).controller.attitude
    # pitch has its own kp and w0; kd and the other axes keep the shared values (the file's)
    assert (float(roll.kp), float(pitch.kp), float(yaw.kp)) == (100.0, 150.0, 100.0)
    assert float(pitch.kd) == 20.0
    assert (roll.observer.bandwidth, pitch.observer.bandwidth) == (50.0, 70.0)


def test_files_without_axis_tables_build_as_before():
    # every built-in scenario that loads (gap-too-narrow is refused by design): no axis table,
    # so no override on any axis
    for name in list_scenarios():
        try:
            axes = mq.load_scenario(name).controller.axes
        except MorphquadError:
            continue
        assert all(a.empty for a in axes), name


@pytest.mark.parametrize(
    ("axis", "table", "match"),
    [
        (
            "pitch",
            {"kp": -1.0},
            r"controller\.pitch\.kp: got -1\.0, expected positive finite values \(> 0\) \(1/s\^2\)",
        ),
        ("yaw", {"kd": "fast"}, r"controller\.yaw\.kd: got 'fast', expected a finite number"),
        ("roll", {"bandwidth": 60.0}, r"controller\.roll.*'bandwidth'.*observer_bandwidth"),
        ("roll", 5.0, r"controller\.roll: got 5\.0, expected a table \[controller\.roll\]"),
    ],
)
def test_bad_axis_keys_name_the_field(axis, table, match):
    with pytest.raises(ConfigError, match=match):
        scenario_from_dict(_with_axis(axis, table))


def test_axis_bandwidth_needs_an_adrc_law():
    data = _with_axis("pitch", {"observer_bandwidth": 60.0})
    data["controller"]["attitude"] = "pd"
    with pytest.raises(ConfigError, match=r"controller\.roll/pitch/yaw.*attitude = 'adrc'"):
        scenario_from_dict(data)
    with pytest.raises(ConfigError, match="three AxisGains"):
        ControllerConfig(axes=(AxisGains(),))  # type: ignore[arg-type]


def test_per_axis_tuned_design_writes_and_reads_back(tmp_path):
    sc = mq.load_scenario("paper-case2")
    ps = parse_params(sc, ["controller.kp[1]", "controller.kd", "controller.observer.bandwidth[1]"])
    values = [150.0, 22.5, 70.0]
    design = design_scenario(sc, ps, values)
    path = write_scenario("paper-case2", ps, values, tmp_path / "t.toml")
    table = tomllib.loads(path.read_text())["controller"]
    # the values written as given (exact: repr of a float)
    assert table["pitch"] == {"kp": 150.0, "observer_bandwidth": 70.0} and table["kd"] == 22.5
    back = mq.load_scenario(path)
    assert back.controller.axes == design.controller.axes
    assert back.controller.kd == design.controller.kd == 22.5
    # the read-back file builds the same channels as the design in memory
    for a, b in zip(
        build_model(back).controller.attitude,
        build_model(design).controller.attitude,
        strict=True,
    ):
        assert (float(a.kp), float(a.kd)) == (float(b.kp), float(b.kd))
        assert a.observer.bandwidth == b.observer.bandwidth
    # tuning that file again starts each axis from its own value
    again = parse_params(back, ["controller.kp[1]", "controller.kp[0]"])
    assert [p.start for p in again] == [150.0, 100.0]


def test_a_shared_value_replaces_the_axes_own(tmp_path):
    sc = scenario_from_dict(_with_axis("pitch", {"kp": 150.0, "kd": 30.0}))
    ps = parse_params(sc, ["controller.kp"])
    design = design_scenario(sc, ps, [120.0])
    # kp shared again (the axis's kp dropped), the pitch kd override kept
    assert design.controller.axes[1] == AxisGains(kd=30.0)
    assert [float(c.kp) for c in build_model(design).controller.attitude] == [120.0] * 3
    src = tmp_path / "src.toml"
    src.write_text(
        "duration = 1.0\n[controller]\nkp = 100.0\n[controller.pitch]\nkp = 150.0\nkd = 30.0\n"
    )
    back = mq.load_scenario(write_scenario(src, ps, [120.0], tmp_path / "t.toml"))
    assert back.controller.kp == 120.0 and back.controller.axes[1] == AxisGains(kd=30.0)


def test_per_axis_position_values_still_have_no_key(tmp_path):
    sc = mq.load_scenario("paper-case2")
    ps = parse_params(sc, ["controller.position_kp[2]"])
    with pytest.raises(ConfigError, match=r"params: got 'controller.position_kp\[2\]'.*shared"):
        write_scenario("paper-case2", ps, [5.0], tmp_path / "t.toml")
