"""Integrators of the plant: the model's integrator slot (:attr:`morphquad.sim.SimModel.integrator`).

An integrator advances a :class:`~morphquad.plant.PlantState` by one step of length ``dt`` (s)
with the :class:`~morphquad.plant.PlantInput` held over the step. :class:`RK4` is the default;
:class:`SemiImplicitEuler` is a first-order method at one derivative per step (a quarter of
RK4's cost), for large batches where accuracy matters less than throughput (e.g. RL). A scenario
names one in ``[plant] integrator``; :func:`integrator_from_name` maps the name to the class.
"""

from __future__ import annotations

import abc
from typing import ClassVar, cast

import equinox as eqx
import jax.numpy as jnp

from .airframe import Airframe
from .errors import ConfigError
from .frames import quat_derivative, quat_normalize
from .plant import (
    DEFAULT_OPTIONS,
    IntegratorKind,
    PlantInput,
    PlantOptions,
    PlantState,
    dynamics,
    rk4_step,
)

__all__ = [
    "INTEGRATORS",
    "RK4",
    "AbstractIntegrator",
    "SemiImplicitEuler",
    "integrator_from_name",
]


class AbstractIntegrator(eqx.Module):
    """One step of the plant's equations of motion (:func:`morphquad.plant.dynamics`).

    Rules (every implementation follows them; tests/test_integrators.py checks each one):

    1. ``step(state, inp, dt, airframe, options, k1)`` returns the state after ``dt`` (s) with
       ``inp`` held over the step; it is pure and jit-, vmap- and grad-able.
    2. Without rotor lag (``airframe.rotor_time_constant == 0``) the rotor speeds are set to
       ``inp.rotor_command`` at the start of the step, as in :func:`~morphquad.plant.rk4_step`.
    3. ``k1``, if given, is ``dynamics`` at that start state (after rule 2); the simulator
       computes it anyway for its log, so an integrator should use it rather than recompute.
    4. The attitude quaternion is renormalised to unit norm after the step.
    5. ``order`` is the global order of accuracy: halving ``dt`` divides the error after a
       fixed time by about ``2**order``.
    """

    order: ClassVar[int]

    @abc.abstractmethod
    def step(
        self,
        state: PlantState,
        inp: PlantInput,
        dt: float,
        airframe: Airframe,
        options: PlantOptions = DEFAULT_OPTIONS,
        k1: PlantState | None = None,
    ) -> PlantState:
        """The state after one step of ``dt`` (s)."""


def _rotors_without_lag(state: PlantState, inp: PlantInput, airframe: Airframe) -> PlantState:
    no_lag = ~(airframe.rotor_time_constant > 0)
    speed = jnp.where(no_lag, inp.rotor_command, state.rotor_speed)
    return cast("PlantState", eqx.tree_at(lambda s: s.rotor_speed, state, speed))


class RK4(AbstractIntegrator):
    """Classical fourth-order Runge-Kutta (:func:`morphquad.plant.rk4_step`), the default."""

    order: ClassVar[int] = 4

    def step(
        self,
        state: PlantState,
        inp: PlantInput,
        dt: float,
        airframe: Airframe,
        options: PlantOptions = DEFAULT_OPTIONS,
        k1: PlantState | None = None,
    ) -> PlantState:
        """One classical Runge-Kutta step.

        Args:
            state: the plant state at the start of the step (NED world, FRD body, SI units).
            inp: the input held over the step (rotor speed commands in rad/s, arm angles in rad,
                external force and torque).
            dt: the step (s).
            airframe: the vehicle.
            options: which terms of the dynamics are modelled.
            k1: the state derivative at ``state``, if the caller already has it (saves one
                evaluation).

        Returns:
            The state after ``dt``.
        """
        return rk4_step(state, inp, dt, airframe, options, k1)


class SemiImplicitEuler(AbstractIntegrator):
    """Symplectic (semi-implicit) Euler: velocities first, then positions from the new velocities.

    ``v+ = v + dt v'(x, v)``, ``w+ = w + dt w'``, rotor speeds likewise; then
    ``p+ = p + dt v+``, ``q+ = normalise(q + dt q'(q, w+))`` and ``theta+ = theta + dt theta'``.
    One derivative per step; first order, but it keeps oscillators bounded where explicit Euler
    lets them grow.
    """

    order: ClassVar[int] = 1

    def step(
        self,
        state: PlantState,
        inp: PlantInput,
        dt: float,
        airframe: Airframe,
        options: PlantOptions = DEFAULT_OPTIONS,
        k1: PlantState | None = None,
    ) -> PlantState:
        """One semi-implicit Euler step: velocities first, positions from them.

        Args:
            state: the plant state at the start of the step (NED world, FRD body, SI units).
            inp: the input held over the step (rotor speed commands in rad/s, arm angles in rad,
                external force and torque).
            dt: the step (s).
            airframe: the vehicle.
            options: which terms of the dynamics are modelled.
            k1: the state derivative at ``state``, if the caller already has it (saves one
                evaluation).

        Returns:
            The state after ``dt``.
        """
        state = _rotors_without_lag(state, inp, airframe)
        if k1 is None:
            k1 = dynamics(state, inp, airframe, options)
        vel = state.vel_w + dt * k1.vel_w
        omega = state.omega_b + dt * k1.omega_b
        quat = state.quat_wb + dt * quat_derivative(state.quat_wb, omega)
        return PlantState(
            pos_w=state.pos_w + dt * vel,
            vel_w=vel,
            quat_wb=quat_normalize(quat),
            omega_b=omega,
            rotor_speed=state.rotor_speed + dt * k1.rotor_speed,
            arm_angle=state.arm_angle + dt * k1.arm_angle,
        )


INTEGRATORS: dict[str, type[AbstractIntegrator]] = {
    "rk4": RK4,
    "semi_implicit_euler": SemiImplicitEuler,
}
"""Integrators by their scenario name (``[plant] integrator``, :data:`~morphquad.plant.IntegratorKind`)."""


def integrator_from_name(name: IntegratorKind | str) -> AbstractIntegrator:
    """The integrator named ``name`` (one of :data:`INTEGRATORS`)."""
    try:
        return INTEGRATORS[name]()
    except KeyError:
        raise ConfigError(
            "plant.integrator", name, "one of " + ", ".join(map(repr, INTEGRATORS))
        ) from None
