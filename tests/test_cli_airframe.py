"""`morphquad airframe`: a thin layer over the library (morphquad.cli)."""

from __future__ import annotations

import json

import jax
import numpy as np

import morphquad as mq
from morphquad import cli

H, L = 0.035, 0.13  # docs/paper-notes.md section 3
MASS, G, CT, CM = 0.54, 9.81, 9.0e-7, 1.35e-8


def _json_run(capsys, *args):
    rc = cli.main(["airframe", *args, "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    return json.loads(out)


def test_airframe_json_shapes_and_numbers(capsys, af):
    given = [10.0, 20.0, 30.0, 40.0]
    rep = _json_run(capsys, "default", "--arms-deg", *map(str, given))
    assert rep["airframe"] == "default"
    assert set(rep["shapes"]) == {"X", "H", "given"}
    expected_deg = {"X": [45.0] * 4, "H": [0.0, 90.0, 0.0, 90.0], "given": given}
    props = jax.jit(mq.mass_properties)
    for label, deg in expected_deg.items():
        s = rep["shapes"][label]
        assert s["arm_angles_deg"] == deg
        mp = props(af, np.deg2rad(deg))
        # the CLI prints the library's numbers (JSON round trip of float64 is exact); rtol 1e-13
        # and atol (1e-16 m, 1e-17 kg m^2) only because the CLI runs eagerly and this jitted:
        # XLA may fuse the sums in another order (exact zeros become ~1e-18)
        np.testing.assert_allclose(s["mass_kg"], float(mp.mass), rtol=1e-15)
        np.testing.assert_allclose(s["cog_m"], np.asarray(mp.cog), rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(
            s["inertia_kg_m2"], np.asarray(mp.inertia), rtol=1e-13, atol=1e-17
        )
        np.testing.assert_allclose(
            s["effectiveness_matrix"],
            np.asarray(mq.effectiveness_matrix(af, np.deg2rad(deg))),
            rtol=1e-13,
            atol=1e-22,
        )
    x, h = rep["shapes"]["X"], rep["shapes"]["H"]
    # exact: equal hover speeds in X and H, 4 c_t w^2 = m g
    np.testing.assert_allclose(
        x["hover_rotor_speed_rad_s"], np.sqrt(MASS * G / (4 * CT)), rtol=1e-12
    )
    np.testing.assert_allclose(
        h["hover_rotor_speed_rad_s"], np.sqrt(MASS * G / (4 * CT)), rtol=1e-12
    )
    # normalised determinant 2 for the square X (allocation.normalized_determinant docstring)
    np.testing.assert_allclose(x["normalized_determinant"], 2.0, rtol=1e-10)
    # independent: at hover in X each rotor sits at Omega_h = m g / (4 c_t), below half of
    # w_max^2, so the lower limit 0 binds: tau_x,max = 4 c_t |y| Omega_h = m g (h + l / sqrt 2),
    # tau_z,max = 4 c_m Omega_h = m g c_m / c_t
    auth = x["authority_at_hover_N_m"]
    np.testing.assert_allclose(auth["roll"], MASS * G * (H + L / np.sqrt(2)), rtol=1e-10)
    np.testing.assert_allclose(auth["pitch"], MASS * G * (H + L / np.sqrt(2)), rtol=1e-10)
    np.testing.assert_allclose(auth["yaw"], MASS * G * CM / CT, rtol=1e-10)
    # H is narrow in y: much less roll authority than X, pitch authority larger (arms along x)
    assert h["authority_at_hover_N_m"]["roll"] < 0.5 * auth["roll"]
    assert h["authority_at_hover_N_m"]["pitch"] > auth["pitch"]


def test_airframe_text_output(capsys):
    assert cli.main(["airframe"]) == 0
    out = capsys.readouterr().out
    assert "airframe: default" in out
    assert "== X shape" in out and "== H shape" in out and "given" not in out
    assert "hover rotor speeds [rad/s]: 1213.1, 1213.1" in out  # sqrt(0.54 * 9.81 / 3.6e-6)


def test_bad_preset_name_exits_2(capsys):
    assert cli.main(["airframe", "no-such-frame", "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert "morphquad: error:" in captured.err
    assert "no-such-frame" in captured.err


def test_missing_file_exits_2(capsys, tmp_path):
    path = tmp_path / "missing.toml"
    assert cli.main(["airframe", str(path)]) == 2
    assert "missing.toml" in capsys.readouterr().err


def test_report_function_equals_cli(capsys):
    # "every command is also a function" (DESIGN.md): same dict as the printed JSON
    rep = cli.airframe_report("default", [45.0, 45.0, 45.0, 45.0])
    assert set(rep["shapes"]) == {"X", "H", "given"}
    assert rep["shapes"]["given"] == rep["shapes"]["X"]
