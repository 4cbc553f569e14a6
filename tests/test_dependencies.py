"""The installed JAX is one the project declares it supports, and the declaration has a ceiling.

Why a ceiling: :mod:`morphquad.scalarize` re-evaluates jaxprs by primitive name and parameter
layout (``custom_jvp_call``'s ``call_jaxpr``, ``scan``'s ``num_carry``, ...), which JAX changes
between releases without notice. A release past the tested one must be tested (these tests,
tests/test_scalarize.py in strict mode) before the bound is raised. CI runs the suite, so CI
checks the bound.
"""

from __future__ import annotations

import tomllib
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.version import Version

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def _requirements() -> dict[str, Requirement]:
    deps = tomllib.loads(PYPROJECT.read_text())["project"]["dependencies"]
    return {r.name: r for r in map(Requirement, deps)}


@pytest.mark.parametrize("name", ["jax", "jaxlib"])
def test_installed_jax_is_within_the_declared_bounds(name):
    req = _requirements()[name]
    installed = Version(metadata.version(name))
    assert req.specifier.contains(installed, prereleases=True), (
        f"{name} {installed} is outside pyproject's {req}: test morphquad.scalarize with it "
        "(tests/test_scalarize.py, tests/test_dependencies.py) and move the bound"
    )


@pytest.mark.parametrize("name", ["jax", "jaxlib"])
def test_jax_has_an_upper_bound(name):
    req = _requirements()[name]
    assert any(s.operator in ("<", "<=", "==", "~=") for s in req.specifier), (
        f"pyproject's {req} has no upper bound; morphquad.scalarize depends on JAX internals"
    )
