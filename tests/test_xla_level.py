"""The suite compiles with XLA's older CPU fusion generator (tests/conftest.py); users get defaults.

This checks that the two give the same closed loop, so what the suite verifies with XLA's older
fusion code generator holds for the compiled code users run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

import morphquad as mq


def _final_state(env: dict[str, str]) -> dict[str, list[float]]:
    code = (
        "import json, jax\n"
        "jax.config.update('jax_enable_x64', True)\n"
        "from tests.test_xla_level import _run\n"
        "print(json.dumps(_run()))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def _run() -> dict[str, list[float]]:
    """The hover scenario (GPI-ADRC, PD position loop, X -> H morph at 3-5 s): final state."""
    sc = mq.load_scenario("hover")
    res = mq.simulate(sc)
    return {
        k: np.asarray(res.data[k][-1], dtype=float).ravel().tolist()
        for k in ("pos_w", "vel_w", "euler", "omega_b", "arm_angle", "rotor_speed", "est_f")
    }


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_default_xla_level_gives_the_suites_numbers() -> None:
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    base = {k: v for k, v in os.environ.items() if k != "XLA_FLAGS"}
    base["PYTHONPATH"] = root + os.pathsep + base.get("PYTHONPATH", "")
    fast = _final_state({**base, "XLA_FLAGS": os.environ.get("XLA_FLAGS", "")})
    default = _final_state({**base, "MORPHQUAD_TEST_XLA": "default"})
    assert "xla_cpu_use_fusion_emitters=false" in os.environ.get("XLA_FLAGS", "")
    assert set(fast) == set(default) and fast
    for k in fast:
        # Independent compilations of the same float64 program: only rounding may differ (a
        # different fusion order); 1e-9 relative over the closed loop leaves room for that
        # and none for a different program.
        np.testing.assert_allclose(fast[k], default[k], rtol=1e-9, atol=1e-12, err_msg=k)
