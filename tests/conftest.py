"""Shared fixtures of the morphquad test suite."""

from __future__ import annotations

import os

import jax
import numpy as np
import pytest
from hypothesis import settings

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
