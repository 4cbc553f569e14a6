"""Shared fixtures of the morphquad test suite."""

from __future__ import annotations

import os

# --- fast XLA compiles for the suite ---
# The suite is dominated by XLA's CPU compiles, not by run time. XLA's older fusion code
# generator (`--xla_cpu_use_fusion_emitters=false`) compiles the closed loops with 40 % less
# CPU time (tests/test_stages.py and tests/test_plant.py: 76-78 s -> 46-47 s user time), so
# every test process, and the subprocesses it starts (they inherit the environment), compiles
# that way. It must be set before JAX starts its CPU client. LLVM -O0 on top would save more
# (31-35 s) but miscompiles the disc-rectangle area (docs/decisions.md, "Test tiers and
# workers"), so the optimisation level stays XLA's. Users keep XLA's defaults; the slow tier
# checks that a closed loop gives the same numbers with them (tests/test_xla_level.py).
# MORPHQUAD_TEST_XLA=default keeps XLA's defaults here too.
if os.environ.get("MORPHQUAD_TEST_XLA", "fast") != "default":
    _flags = os.environ.get("XLA_FLAGS", "")
    if "xla_cpu_use_fusion_emitters" not in _flags:
        os.environ["XLA_FLAGS"] = f"{_flags} --xla_cpu_use_fusion_emitters=false".strip()
# --- end fast XLA compiles ---

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import settings  # noqa: E402

# The suite checks the reference accuracy: float64, chosen before any array is built (the
# library leaves JAX's configuration to its user; tests/test_architecture.py runs float32).
jax.config.update("jax_enable_x64", True)

import morphquad as mq  # noqa: E402

# The command line turns on a persistent compilation cache in the user's home; the suite stays
# hermetic (tests/test_cli_cache.py checks the cache itself in a temporary folder).
os.environ.setdefault("MORPHQUAD_CACHE_DIR", "off")

# --- morphquad.scalarize strict mode (issue 10) ---
# An operation of model code on small arrays that would fall back to whole-array evaluation
# (losing the scalarised layout's speed-up) fails the suite instead of passing silently.
os.environ.setdefault("MORPHQUAD_SCALARIZE_STRICT", "1")
# --- end scalarize strict mode ---

# Small example counts keep the suite fast on two cores; deadline=None because the first
# example of each test pays for jit compilation.
settings.register_profile("morphquad", max_examples=25, deadline=None, derandomize=True)
settings.load_profile("morphquad")

X_DEG = np.array([45.0, 45.0, 45.0, 45.0])
"""X shape (docs/paper-notes.md section 1)."""
H_DEG = np.array([0.0, 90.0, 0.0, 90.0])
"""H shape (docs/paper-notes.md section 1)."""


@pytest.fixture(scope="session")
def af() -> mq.Airframe:
    """The reference vehicle (docs/paper-notes.md section 3), loaded from the default preset."""
    return mq.load_airframe("default")


@pytest.fixture(scope="session")
def x_theta() -> np.ndarray:
    return np.deg2rad(X_DEG)


@pytest.fixture(scope="session")
def h_theta() -> np.ndarray:
    return np.deg2rad(H_DEG)
