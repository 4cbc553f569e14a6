"""tune's search (morphquad.tuning.search): exploration + multi-start projected Adam.

A cheap analytic problem with two basins in a 2-D log-box, the start in the shallower one: the
global method must reach the deeper basin's minimum, located independently by a brute-force
grid; the local method (the start only) must stay in the shallower basin. Every simulation is
counted, and a local search stops once it has converged.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from morphquad.errors import ConfigError
from morphquad.tuning import SearchRules, halton, search

LO, HI = np.array([-2.0, -2.0]), np.array([2.0, 2.0])
A, B = np.array([-1.0, -1.0]), np.array([1.2, 0.9])  # the shallow and the deep basin's centres


def f(z: np.ndarray) -> float:
    """1 - 0.5 exp(-|z - A|^2 / 0.5) - exp(-|z - B|^2 / 0.3): minima near A (about 0.5) and B."""
    return float(
        1.0 - 0.5 * np.exp(-np.sum((z - A) ** 2) / 0.5) - np.exp(-np.sum((z - B) ** 2) / 0.3)
    )


def grad(z: np.ndarray) -> np.ndarray:
    """The analytic gradient of :func:`f`."""
    ga = 0.5 * np.exp(-np.sum((z - A) ** 2) / 0.5) * 2 * (z - A) / 0.5
    gb = np.exp(-np.sum((z - B) ** 2) / 0.3) * 2 * (z - B) / 0.3
    return ga + gb


class Analytic:
    """A SearchProblem: the analytic objective, infeasible where z[0] > 1.8 (to test skipping)."""

    def __init__(self) -> None:
        self.evaluations = 0
        self.forward_evaluations = 0
        self.simulated: list[np.ndarray] = []

    def figures(self, z):
        # the records read disk_margin and noise_gain: constants here
        return SimpleNamespace(z=np.asarray(z, float), disk_margin=1.0, noise_gain=0.0)

    def feasible(self, fig) -> bool:
        return bool(fig.z[0] <= 1.8)

    def project(self, z, step, fig):
        return step

    def value(self, z, fig):
        assert self.feasible(fig)  # only feasible points are simulated
        self.forward_evaluations += 1
        self.simulated.append(np.asarray(z))
        return f(z), True

    def evaluate(self, z, fig):
        assert self.feasible(fig)
        self.evaluations += 1
        return f(z), grad(z), True


def grid_minimum() -> tuple[float, np.ndarray]:
    """Brute force: the least f on a 0.005-spaced grid of the feasible box (z[0] <= 1.8)."""
    g = np.linspace(-2.0, 2.0, 801)
    zz = np.stack(np.meshgrid(g, g, indexing="ij"), -1).reshape(-1, 2)
    zz = zz[zz[:, 0] <= 1.8]
    vals = 1 - 0.5 * np.exp(-np.sum((zz - A) ** 2, 1) / 0.5)
    vals -= np.exp(-np.sum((zz - B) ** 2, 1) / 0.3)
    i = int(np.argmin(vals))
    return float(vals[i]), zz[i]


PLAN = {"method": "global", "explore": 16, "starts": 2, "seed": 0, "iterations": 60}
RULES = SearchRules(lr=0.1, tolerance=1e-6, patience=3)


def test_global_search_reaches_the_deeper_basin_from_the_shallow_one():
    f_grid, z_grid = grid_minimum()
    # the grid's minimum is the deep basin's (B), not the start's (A, about 0.5 higher)
    assert np.linalg.norm(z_grid - B) < 0.05 and f_grid < f(A) - 0.4
    prob = Analytic()
    z, fz, f0, hist = search(prob, A.copy(), LO, HI, PLAN, RULES)
    assert f0 == f(A)  # the start's objective, reported as such
    # within 1e-3 of the grid's value and 0.02 of its location: the local search stops on its
    # tolerance a few hundredths of Adam's step (0.1) from the minimum (measured 1.0e-4 and
    # 0.006 away); 1e-3 is 400x smaller than the gap to the shallow basin's minimum (~0.5)
    assert fz <= f_grid + 1e-3
    assert np.linalg.norm(z - z_grid) < 0.02
    # every simulation counted: the start + 16 exploration points + the line searches' forward runs
    fwd_in_lines = sum(
        1
        for r in hist
        if r.get("phase") == "local"
        for t in r.get("trials", [])[1:]
        if "objective" in t
    )
    assert prob.forward_evaluations == 1 + 16 + fwd_in_lines
    assert len(prob.simulated) == prob.forward_evaluations


def test_local_search_stays_in_the_start_basin_and_stops_when_converged():
    prob = Analytic()
    plan = {**PLAN, "method": "local"}
    z, fz, _, hist = search(prob, A.copy(), LO, HI, plan, SearchRules(patience=2))
    # the shallow basin's minimum: A, shifted slightly by the deep basin's tail (< 0.05)
    assert np.linalg.norm(z - A) < 0.05 and fz > f(B) + 0.4
    # at A the gradient is ~0: the stopping rule ends the search long before 60 iterations
    local = [r for r in hist if r.get("phase") == "local" and r["iteration"] > 0]
    assert len(local) < 60
    assert prob.forward_evaluations == 1 + sum(
        1 for r in local for t in r["trials"][1:] if "objective" in t
    )


def test_halton_points_are_even_and_seeded():
    p = halton(64, 2, seed=0)
    assert p.shape == (64, 2) and np.all((p >= 0) & (p < 1))
    # unshifted Halton: the radical inverse of 1, 2, 3 in base 2 is 1/2, 1/4, 3/4 (exact)
    shift = np.random.default_rng(0).uniform(size=2)
    np.testing.assert_allclose((p[:3, 0] - shift[0]) % 1.0, [0.5, 0.25, 0.75], atol=1e-12)
    # even: each quarter of each axis holds 16 of the 64 points, to +-2
    for j in range(2):
        counts = np.histogram(p[:, j], bins=4, range=(0, 1))[0]
        assert np.all(np.abs(counts - 16) <= 2)  # a low-discrepancy set: +-2 of 64/4
    assert not np.allclose(halton(8, 2, seed=1), halton(8, 2, seed=0))


def test_search_refuses_an_infeasible_start():
    prob = Analytic()
    with pytest.raises(ConfigError, match="start design that meets the constraints"):
        search(prob, np.array([1.9, 0.0]), LO, HI, PLAN, RULES)


def test_tied_values_share_an_exploration_coordinate():
    # ties [0, 0]: both values are per-axis values of one quantity; every explored point then
    # lies on the box's diagonal (exact: the same Halton coordinate scaled into equal bounds)
    prob = Analytic()
    plan = {**PLAN, "method": "global", "iterations": 0, "ties": [0, 0]}
    search(prob, A.copy(), LO, HI, plan, RULES)
    explored = prob.simulated[1:]  # the start, then the exploration points
    assert len(explored) == 16
    for z in explored:
        assert z[0] == z[1]
    # without ties, the same seed spreads the points off the diagonal
    free = Analytic()
    search(free, A.copy(), LO, HI, {**PLAN, "iterations": 0}, RULES)
    assert any(z[0] != z[1] for z in free.simulated[1:])
