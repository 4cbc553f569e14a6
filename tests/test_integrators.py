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


def _textbook_rk4(af, s, inp, dt, options):
    """Classical RK4 with four full evaluations of the dynamics (nothing shared): the
    independent reference for :func:`rk4_step`, which shares stages 2 and 3's geometry."""
    from morphquad.frames import quat_normalize
    from morphquad.plant import dynamics

    no_lag = ~(af.rotor_time_constant > 0)
    s = eqx.tree_at(lambda x: x.rotor_speed, s, jnp.where(no_lag, inp.rotor_command, s.rotor_speed))

    def f(x):
        return dynamics(x, inp, af, options)

    def ax(a, k):
        return jax.tree_util.tree_map(lambda ki, si: si + a * ki, k, s)

    k1 = f(s)
    k2 = f(ax(dt / 2, k1))
    k3 = f(ax(dt / 2, k2))
    k4 = f(ax(dt, k3))
    tot = jax.tree_util.tree_map(lambda a, b, c, d: a + 2 * b + 2 * c + d, k1, k2, k3, k4)
    new = ax(dt, jax.tree_util.tree_map(lambda a: a / 6, tot))
    return eqx.tree_at(lambda x: x.quat_wb, new, quat_normalize(new.quat_wb))


@pytest.mark.parametrize("inertia_rate", [True, False])
def test_rk4_shared_geometry_equals_the_textbook_step(af, inertia_rate):
    # stages 2 and 3 share one geometry (their arm angles are the same number, theta + dt/2
    # rate); with the arms moving (0.3 rad/s, and mixed rates below) the step must equal four
    # full evaluations. Tolerance 1e-12 of each leaf's scale: XLA may fuse the two programs
    # differently (float64 rounding only); in practice the values agree bit for bit.
    options = PlantOptions(inertia_rate=inertia_rate)
    s, inp = _tumbling(af)
    for rate in (jnp.full(4, 0.3), jnp.array([2.0, -1.5, 0.0, 3.0])):
        i = eqx.tree_at(lambda x: x.arm_rate, inp, rate)
        got = jax.jit(lambda a, b: rk4_step(a, b, 0.002, af, options))(s, i)
        ref = jax.jit(lambda a, b: _textbook_rk4(af, a, b, 0.002, options))(s, i)
        for g, r in zip(
            jax.tree_util.tree_leaves(got), jax.tree_util.tree_leaves(ref), strict=True
        ):
            np.testing.assert_allclose(g, r, rtol=0, atol=1e-12 * (1 + float(jnp.max(jnp.abs(r)))))


def test_rk4_gradient_with_moving_arms_equals_the_textbook_gradient(af):
    # jax.grad through the shared geometry equals the gradient of the textbook step (the
    # gradient is a feature: the shared form must not change it). Tolerance as above.
    s, inp = _tumbling(af)
    options = PlantOptions()

    def loss(step, rate):
        i = eqx.tree_at(lambda x: x.arm_rate, inp, rate)
        new = step(s, i)
        return jnp.sum(new.omega_b**2) + jnp.sum(new.vel_w * jnp.array([1.0, 2.0, 3.0]))

    rate = jnp.array([2.0, -1.5, 0.5, 3.0])
    g = jax.jit(jax.grad(lambda r: loss(lambda a, b: rk4_step(a, b, 0.002, af, options), r)))(rate)
    ref = jax.jit(
        jax.grad(lambda r: loss(lambda a, b: _textbook_rk4(af, a, b, 0.002, options), r))
    )(rate)
    np.testing.assert_allclose(g, ref, rtol=1e-12, atol=1e-15)
