"""Integrators (morphquad.integrators): the contract over every implementation, the order of
semi-implicit Euler against RK4, hover, and the scenario key ``[plant] integrator``."""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad.airframe import load_airframe
from morphquad.allocation import hover_speeds
from morphquad.integrators import INTEGRATORS, RK4, SemiImplicitEuler, integrator_from_name
from morphquad.plant import PlantInput, PlantOptions, initial_state, rk4_step
from morphquad.scenario import scenario_from_dict
from morphquad.sim import Scenario, build_model

ARMS = jnp.deg2rad(jnp.full(4, 45.0))


@pytest.fixture(scope="module")
def af():
    return load_airframe("default")


def _tumbling(af):
    hover = hover_speeds(af, ARMS)
    s = initial_state(
        af,
        ARMS,
        vel_w=jnp.array([0.5, -0.2, 0.1]),
        euler=jnp.array([0.1, -0.2, 0.3]),
        omega_b=jnp.array([1.0, -2.0, 0.5]),
        rotor_speed=hover,
    )
    inp = PlantInput(
        hover * jnp.array([1.02, 0.99, 1.01, 0.98]),
        jnp.full(4, 0.3),
        jnp.zeros(3),
        jnp.zeros(3),
        jnp.zeros(3),
    )
    return s, inp


def _run(integ, af, s, inp, dt, n):
    def body(x, _):
        return integ.step(x, inp, dt, af), None

    return jax.lax.scan(body, s, None, length=n)[0]


_run_jit = jax.jit(_run, static_argnums=(0, 5))


@pytest.mark.parametrize("name", sorted(INTEGRATORS))
def test_contract(af, name):
    integ = integrator_from_name(name)
    s, inp = _tumbling(af)
    new = integ.step(s, inp, 1e-3, af)
    # rule 4: unit quaternion; rule 1: the same result when jitted
    assert float(jnp.linalg.norm(new.quat_wb)) == pytest.approx(1.0, abs=1e-15)
    jit_new = jax.jit(lambda x: integ.step(x, inp, 1e-3, af))(s)
    np.testing.assert_allclose(jit_new.omega_b, new.omega_b, rtol=1e-14)
    # rule 3: k1 given = k1 recomputed
    k1 = mq.plant.dynamics(eqx.tree_at(lambda x: x.rotor_speed, s, inp.rotor_command), inp, af)
    if float(af.rotor_time_constant) == 0.0:
        with_k1 = integ.step(s, inp, 1e-3, af, PlantOptions(), k1)
        np.testing.assert_array_equal(with_k1.pos_w, new.pos_w)
    # rule 5: the declared order
    assert integ.order in (1, 4)


def test_rk4_is_plant_rk4_step(af):
    s, inp = _tumbling(af)
    a, b = RK4().step(s, inp, 1e-3, af), rk4_step(s, inp, 1e-3, af)
    for x, y in zip(jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b), strict=True):
        np.testing.assert_array_equal(x, y)  # exact: the same function


@pytest.mark.slow  # three closed-loop compiles (~5 s)
def test_semi_implicit_euler_converges_at_first_order_to_rk4(af):
    s, inp = _tumbling(af)
    t_end = 0.2
    ref = _run_jit(RK4(), af, s, inp, 1e-4, 2000)  # RK4 error ~1e-16 here: the reference

    def err(n):
        x = _run_jit(SemiImplicitEuler(), af, s, inp, t_end / n, n)
        return float(
            jnp.linalg.norm(x.pos_w - ref.pos_w) + jnp.linalg.norm(x.omega_b - ref.omega_b)
        )

    e1, e2, e3 = err(200), err(400), err(800)
    # first order: the error halves with dt (the ratio tends to 2 as dt -> 0)
    assert 1.8 < e1 / e2 < 2.2 and 1.9 < e2 / e3 < 2.1


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_semi_implicit_euler_holds_hover(af):
    hover = hover_speeds(af, ARMS)
    s = initial_state(af, ARMS, rotor_speed=hover)
    x = _run_jit(SemiImplicitEuler(), af, s, PlantInput.zeros(hover), 1e-3, 1000)
    # exact equilibrium up to the rounding of m g = c_t sum(omega^2) (~1e-15 m/s^2 over 1 s)
    assert float(jnp.max(jnp.abs(x.pos_w))) < 1e-9
    res = mq.simulate(Scenario(duration=1.0, plant=PlantOptions(integrator="semi_implicit_euler")))
    assert res.ok and float(np.max(np.abs(res["pos_w"]))) < 1e-9


def test_scenario_key_selects_the_integrator():
    sc = scenario_from_dict({"duration": 0.1, "plant": {"integrator": "semi_implicit_euler"}})
    assert isinstance(build_model(sc).integrator, SemiImplicitEuler)
    assert isinstance(build_model(Scenario(duration=0.1)).integrator, RK4)
    with pytest.raises(mq.ConfigError, match=r"plant\.integrator.*did you mean 'rk4'"):
        scenario_from_dict({"duration": 0.1, "plant": {"integrator": "rk44"}})
    with pytest.raises(mq.ConfigError, match=r"plant\.integrator"):
        Scenario(plant=PlantOptions(integrator="euler"))  # type: ignore[arg-type]
