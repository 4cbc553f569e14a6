"""``simulate`` keeps the wind it applied (``wind_w``), so a replay can draw it."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad.sim.model import build_model
from morphquad.sim.run import initial_carry, sample_step


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_logged_wind_is_the_wind_the_run_applied() -> None:
    # gusty: mean wind, a 1-cosine gust and Dryden turbulence (a random stream of the seed)
    sc = mq.load_scenario("gusty").replace(duration=0.2)
    res = mq.simulate(sc)
    wind = res.data["wind_w"]
    assert wind.shape == (len(res.t), 3)
    # independent computation: the loop driven sample by sample with the logged wind rows
    # reproduces the run (the same programme, so to rounding), and with no wind it does not
    model = build_model(sc)
    k_noise = jax.random.split(jax.random.PRNGKey(sc.seed))[1]
    step = jax.jit(sample_step)

    def fly(rows: np.ndarray | None) -> np.ndarray:
        carry, pos = initial_carry(model, k_noise), []
        for k in range(len(res.t)):
            w = None if rows is None else jnp.asarray(rows[k])
            carry, log, _ = step(model, carry, jnp.asarray(k), k_noise, w)
            pos.append(np.asarray(log.pos_w))
        return np.stack(pos)

    np.testing.assert_allclose(fly(wind), res.data["pos_w"], rtol=0, atol=1e-12)
    assert np.max(np.abs(fly(None) - res.data["pos_w"])) > 1e-6
    # a windless run logs no wind
    calm = mq.simulate(mq.load_scenario("hover").replace(duration=0.05))
    assert "wind_w" not in calm.data
