"""Scenario files: built-ins validate, dict -> Scenario round trip, one test per validation error.

No simulation here (fast); the runner tests run the few short simulations.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import morphquad as mq
from morphquad.disturbances import Sine, Square, Zero
from morphquad.errors import ConfigError, MorphquadError, ObserverDesignError
from morphquad.morphing import LinearRamp
from morphquad.references import Circle, Setpoints, Waypoints
from morphquad.scenario import check_scenario, list_scenarios, load_scenario, scenario_from_dict

BUILT_IN = (
    "hover",
    "paper-morph",
    "paper-internal",
    "paper-external",
    "paper-case1",
    "paper-case2",
    "paper-case3",
    "lagged-hover",
    "gusty",
)

BASE: dict[str, Any] = {
    "name": "t",
    "description": "test",
    "duration": 2.0,
    "dt": 0.002,
    "plant_substeps": 2,
    "seed": 3,
    "airframe": "default",
    "drag_coeffs": [0.1, 0.2, 0.3],
    "initial": {
        "pos_m": [1.0, 2.0, -3.0],
        "vel_m_s": [0.1, 0.0, 0.0],
        "euler_deg": [10.0, -20.0, 90.0],
        "omega_deg_s": [180.0, 0.0, -45.0],
    },
    "reference": {
        "kind": "setpoints",
        "times": [0.0, 1.0],
        "positions_m": [[0, 0, 0], [1, 1, -1]],
        "yaw_deg": [0.0, 30.0],
    },
    "morph": {
        "kind": "linear",
        "start_deg": [45, 45, 45, 45],
        "end_deg": [0, 90, 0, 90],
        "t0": 0.5,
        "t1": 1.5,
    },
    "disturbance": {
        "roll": {"kind": "square", "amplitude": 2.0, "period": 4.0},
        "pitch": {"kind": "sine", "amplitude": 8.0, "frequency": 2.0},
    },
    "noise": {"position_m": 0.01, "velocity_m_s": 0.02, "angle_deg": 0.5, "rate_deg_s": 2.0},
    "controller": {
        "attitude": "adrc",
        "kp": 81.0,
        "kd": 18.0,
        "position": "pd",
        "position_kp": 3.0,
        "position_kd": 5.0,
        "b_mode": "nominal",
        "rate_source": "observer",
        "mapping": "small_angle",
        "max_tilt_deg": 30.0,
        "allocation": "unbounded",
        "allocation_rows": "paper",
        "observer": {"kind": "gpi", "extended_states": 3, "bandwidth": 40.0},
        "position_observer": {"kind": "eso", "bandwidth": 5.0},
        "monitors": [{"kind": "eso", "bandwidth": 50.0}, {"kind": "gpi", "extended_states": 2}],
    },
    "plant": {"inertia_rate": False, "internal_momentum": True, "gravity": 9.8},
    "limits": {"position_m": 50.0, "speed_m_s": 20.0, "rate_rad_s": 30.0, "tilt_deg": 80.0},
}


def with_(path: str, value: Any, base: dict[str, Any] | None = None) -> dict[str, Any]:
    """A deep copy of ``base`` (default BASE) with ``path`` (dotted) set; ``...`` deletes it."""
    d = copy.deepcopy(BASE if base is None else base)
    *parents, last = path.split(".")
    node = d
    for p in parents:
        node = node.setdefault(p, {})
    if value is ...:
        del node[last]
    else:
        node[last] = value
    return d


# --- built-ins ---------------------------------------------------------------------------------


def test_list_scenarios_has_every_builtin() -> None:
    assert set(BUILT_IN) <= set(list_scenarios())


@pytest.mark.parametrize("name", BUILT_IN)
def test_builtin_scenarios_pass_check(name: str) -> None:
    sc = check_scenario(name)
    assert sc.name == name
    assert sc.description
    # brief / docs/paper-notes.md section 3: 1 kHz, GPI m=4 w0=50 (zoh), Kp=100 Kd=20, position PD 4/4
    assert sc.dt == 1e-3
    ctrl = sc.controller
    assert (ctrl.kp, ctrl.kd, ctrl.position_kp, ctrl.position_kd) == (100.0, 20.0, 4.0, 4.0)
    obs = ctrl.observer
    assert (obs.kind, obs.extended_states, obs.bandwidth, obs.discretization) == (
        "gpi",
        4,
        50.0,
        "zoh",
    )


@pytest.mark.parametrize("name", [n for n in BUILT_IN if n.startswith("paper-")])
def test_paper_scenarios_use_the_paper_morph(name: str) -> None:
    # paper Fig. 3: linear 45 deg -> (0, 90, 0, 90) deg between 7 and 8 s
    morph = load_scenario(name).morph
    assert isinstance(morph, LinearRamp)
    np.testing.assert_array_equal(np.asarray(morph.start), np.deg2rad([45.0] * 4))
    np.testing.assert_array_equal(np.asarray(morph.end), np.deg2rad([0.0, 90.0, 0.0, 90.0]))
    assert (float(morph.t0), float(morph.t1)) == (7.0, 8.0)


def test_paper_case_disturbances() -> None:
    # paper Fig. 6-8 and docs/paper-notes.md section 2: square wave 2 rad/s^2 / 4 s; 8 sin(2t) rad/s^2
    c1 = load_scenario("paper-case1").disturbance
    assert isinstance(c1.roll, Square)
    assert (float(c1.roll.amplitude), float(c1.roll.period)) == (2.0, 4.0)
    c2 = load_scenario("paper-case2").disturbance
    assert isinstance(c2.pitch, Sine) and isinstance(c2.roll, Zero)
    assert (float(c2.pitch.amplitude), float(c2.pitch.frequency_rad_s)) == (8.0, 2.0)
    c3 = load_scenario("paper-case3").disturbance
    assert isinstance(c3.roll, Sine) and isinstance(c3.pitch, Sine)
    assert load_scenario("paper-internal").controller.b_mode == "nominal"


def test_load_by_path(tmp_path: Path) -> None:
    src = Path(mq.__file__).parent / "scenarios" / "paper-case2.toml"
    p = tmp_path / "mine.toml"
    p.write_text(src.read_text())
    assert load_scenario(p).name == "paper-case2"


# --- round trip ----------------------------------------------------------------------------------


def test_round_trip_fields_and_units() -> None:
    sc = scenario_from_dict(BASE)
    assert (sc.name, sc.description, sc.duration, sc.dt) == ("t", "test", 2.0, 0.002)
    assert (sc.plant_substeps, sc.seed, sc.drag_coeffs) == (2, 3, (0.1, 0.2, 0.3))
    # deg -> rad: math.radians is the definition of the conversion, so equality is exact
    assert sc.initial.pos_w == (1.0, 2.0, -3.0)
    assert sc.initial.vel_w == (0.1, 0.0, 0.0)
    assert sc.initial.euler == (math.radians(10.0), math.radians(-20.0), math.radians(90.0))
    assert sc.initial.omega_b == (math.pi, 0.0, math.radians(-45.0))
    assert isinstance(sc.reference, Setpoints)
    np.testing.assert_array_equal(np.asarray(sc.reference.yaw), [0.0, math.radians(30.0)])
    np.testing.assert_array_equal(np.asarray(sc.reference.positions), [[0, 0, 0], [1, 1, -1]])
    assert isinstance(sc.morph, LinearRamp)
    np.testing.assert_array_equal(np.asarray(sc.morph.end), np.deg2rad([0.0, 90.0, 0.0, 90.0]))
    assert isinstance(sc.disturbance.roll, Square) and isinstance(sc.disturbance.yaw, Zero)
    assert float(sc.noise.angle) == math.radians(0.5)
    assert float(sc.noise.rate) == math.radians(2.0)
    assert float(sc.noise.position) == 0.01
    c = sc.controller
    assert (c.attitude, c.kp, c.kd, c.position, c.position_kp, c.position_kd) == (
        "adrc",
        81.0,
        18.0,
        "pd",
        3.0,
        5.0,
    )
    assert (c.b_mode, c.rate_source, c.mapping, c.max_tilt_deg) == (
        "nominal",
        "observer",
        "small_angle",
        30.0,
    )
    assert (c.allocation, c.allocation_rows) == ("unbounded", "paper")
    assert (c.observer.kind, c.observer.extended_states, c.observer.bandwidth) == ("gpi", 3, 40.0)
    # keys not given keep the ObserverConfig defaults
    assert (c.observer.discretization, c.observer.gains) == ("zoh", "binomial")
    assert (c.position_observer.kind, c.position_observer.bandwidth) == ("eso", 5.0)
    assert [(m.kind, m.extended_states) for m in c.monitors] == [("eso", 4), ("gpi", 2)]
    assert (sc.plant.inertia_rate, sc.plant.internal_momentum, sc.plant.gravity) == (
        False,
        True,
        9.8,
    )
    lim = sc.limits
    assert (lim.position, lim.speed, lim.rate, lim.tilt_deg) == (50.0, 20.0, 30.0, 80.0)
    check_scenario(sc)  # the model builds


def test_minimal_scenario_defaults() -> None:
    sc = scenario_from_dict({"duration": 1.0})
    assert (sc.name, sc.dt, sc.plant_substeps, sc.seed) == ("custom", 1e-3, 1, 0)
    assert sc.airframe is not None and sc.airframe.name == "default"
    assert sc.controller == mq.sim.ControllerConfig()


def test_other_references() -> None:
    circ = scenario_from_dict(
        {
            "duration": 1.0,
            "reference": {
                "kind": "circle",
                "center_m": [0, 0, -1],
                "radius_m": 1.0,
                "period_s": 5.0,
                "yaw_deg": 90.0,
            },
        }
    ).reference
    assert isinstance(circ, Circle) and float(circ.yaw0) == math.pi / 2
    wp = scenario_from_dict(
        with_("reference.kind", "waypoints", {"duration": 1.0, "reference": BASE["reference"]})
    ).reference
    assert isinstance(wp, Waypoints)


def test_inline_and_relative_airframe(tmp_path: Path) -> None:
    import tomllib

    preset = Path(mq.__file__).parent / "presets" / "default.toml"
    table = tomllib.loads(preset.read_text())
    table["body"]["mass"] = 0.5
    sc = scenario_from_dict(with_("airframe", table))
    assert sc.airframe is not None and float(sc.airframe.body_mass) == 0.5
    (tmp_path / "frames").mkdir()
    (tmp_path / "frames" / "mine.toml").write_text(preset.read_text())
    (tmp_path / "s.toml").write_text('duration = 1.0\nairframe = "frames/mine.toml"\n')
    assert load_scenario(tmp_path / "s.toml").airframe is not None


# --- validation errors: one per validator, matched on the field name ----------------------------


def test_unknown_top_level_key_suggests_closest() -> None:
    with pytest.raises(ConfigError, match=r"duratoin.*did you mean 'duration'"):
        scenario_from_dict(with_("duratoin", 3.0))


def test_unknown_nested_key() -> None:
    with pytest.raises(ConfigError, match=r"controller\.observer\.bandwith.*'bandwidth'"):
        scenario_from_dict(with_("controller.observer.bandwith", 50.0))
    with pytest.raises(ConfigError, match=r"initial\.pos.*'pos_m'"):
        scenario_from_dict(with_("initial.pos", [0, 0, 0]))


def test_wrong_type() -> None:
    with pytest.raises(ConfigError, match=r"controller\.kp.*'fast'.*a finite number"):
        scenario_from_dict(with_("controller.kp", "fast"))
    with pytest.raises(ConfigError, match=r"initial\.euler_deg.*list of 3"):
        scenario_from_dict(with_("initial.euler_deg", [1.0, 2.0]))
    with pytest.raises(ConfigError, match=r"plant\.inertia_rate.*true or false"):
        scenario_from_dict(with_("plant.inertia_rate", 1))
    with pytest.raises(ConfigError, match=r"plant_substeps.*integer"):
        scenario_from_dict(with_("plant_substeps", 1.5))


def test_missing_required_key() -> None:
    with pytest.raises(ConfigError, match=r"^duration.*required key missing"):
        scenario_from_dict(with_("duration", ...))
    with pytest.raises(ConfigError, match=r"reference\.positions_m.*required key missing"):
        scenario_from_dict(with_("reference.positions_m", ...))


def test_bad_enum_lists_valid_values() -> None:
    with pytest.raises(ConfigError, match=r"controller\.attitude.*'pid'.*'adrc', 'pd'"):
        scenario_from_dict(with_("controller.attitude", "pid"))
    with pytest.raises(ConfigError, match=r"controller\.observer\.kind.*'gpi', 'eso', 'nleso'"):
        scenario_from_dict(with_("controller.observer.kind", "kalman"))


def test_negative_duration() -> None:
    with pytest.raises(ConfigError, match=r"^duration.*-1.0.*> 0"):
        scenario_from_dict(with_("duration", -1.0))


def test_dt_too_large() -> None:
    with pytest.raises(ConfigError, match=r"^dt"):
        scenario_from_dict(with_("dt", 0.1))


def test_paper_gains_without_allow_unstable() -> None:
    # docs/paper-notes.md C1: the printed gains are not Hurwitz; building them must fail clearly
    data = with_("controller.observer", {"kind": "gpi", "gains": "paper"})
    sc = scenario_from_dict(data)  # loads: the design happens at check time
    with pytest.raises((ObserverDesignError, ConfigError), match=r"controller\.observer\.gains"):
        check_scenario(sc)


def test_paper_gains_in_monitor_named() -> None:
    data = with_("controller.monitors", [{"kind": "eso"}, {"gains": "paper"}])
    with pytest.raises(ConfigError, match=r"controller\.monitors\[1\]"):
        check_scenario(scenario_from_dict(data))


def test_missing_airframe_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"^airframe.*nope\.toml"):
        scenario_from_dict(with_("airframe", "nope.toml"), base_dir=tmp_path)
    with pytest.raises(ConfigError, match=r"^airframe.*'defualt'.*did you mean 'default'"):
        scenario_from_dict(with_("airframe", "defualt"))


def test_toml_syntax_error(tmp_path: Path) -> None:
    p = tmp_path / "broken.toml"
    p.write_text("duration = 3.0\n[controller\nkp = 1\n")
    with pytest.raises(ConfigError, match=r"^file.*broken\.toml.*valid TOML"):
        load_scenario(p)


def test_missing_scenario_file_and_name(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"^scenario.*absent\.toml"):
        load_scenario(tmp_path / "absent.toml")
    with pytest.raises(ConfigError, match=r"^scenario.*did you mean 'paper-case2'"):
        load_scenario("paper-cas2")


def test_nested_builder_errors_carry_the_dotted_field() -> None:
    with pytest.raises(ConfigError, match=r"morph\.t1"):
        scenario_from_dict(with_("morph.t1", 0.1))
    with pytest.raises(ConfigError, match=r"disturbance\.roll\.period"):
        scenario_from_dict(with_("disturbance.roll.period", -4.0))
    with pytest.raises(ConfigError, match=r"disturbance\.rol\b.*'roll'"):
        scenario_from_dict(with_("disturbance.rol", {"kind": "zero"}))
    with pytest.raises(ConfigError, match=r"reference\.times.*increasing"):
        scenario_from_dict(with_("reference.times", [1.0, 0.0]))


def test_errors_are_morphquad_errors_with_source(tmp_path: Path) -> None:
    p = tmp_path / "bad.toml"
    p.write_text('duration = 1.0\n[controller]\nattitude = "pid"\n')
    with pytest.raises(MorphquadError, match=r"controller\.attitude in .*bad\.toml"):
        load_scenario(p)


def test_reference_doc_full_example_is_valid(tmp_path: Path) -> None:
    # docs/scenario-reference.md's full example must stay a valid scenario with every key
    doc = Path(__file__).parents[1] / "docs" / "scenario-reference.md"
    if not doc.is_file():
        pytest.skip("docs not present in this checkout")
    text = doc.read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    p = tmp_path / "example.toml"
    p.write_text(block)
    sc = check_scenario(p)
    assert sc.name == "example" and len(sc.controller.monitors) == 1
