"""Plug your own attitude channel controller into the cascade.

A user-written PID with integral action (``u = (-Kp e - Ki int e - Kd e' + x_d'') / b``) subclasses
:class:`morphquad.controllers.AbstractChannelController`; it replaces the three attitude channels of
the cascade by passing three instances as ``ControllerConfig(attitude=(...))``, then
:func:`morphquad.simulate` runs it like any scenario. The integral removes the steady error of the PD baseline under a
constant roll disturbance (2 rad/s^2 here), which the plain PD leaves at d / Kp.

Run: ``python examples/custom_controller.py``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from morphquad.controllers import AbstractChannelController, ChannelRef
from morphquad.disturbances import ChannelDisturbance, Step
from morphquad.frames import wrap_angle
from morphquad.observers import Estimate
from morphquad.sim import ControllerConfig, Scenario, simulate


class PIDState(eqx.Module):
    integral: jax.Array  # rad s
    y: jax.Array  # rad
    y_rate: jax.Array  # rad/s


class PIDChannel(AbstractChannelController):
    """PID law; the integral is clamped to +-``i_max`` (anti wind-up). ``dt`` in s."""

    kp: float = 100.0
    ki: float = 200.0
    kd: float = 20.0
    dt: float = 1e-3
    i_max: float = 0.5
    angle: bool = eqx.field(static=True, default=False)

    def init(self, y0):
        y0 = jnp.asarray(y0)
        z = jnp.zeros_like(y0)
        return PIDState(z, y0, z)

    def control(self, state, y, y_rate, ref: ChannelRef, b):
        e = y - ref.x
        e = wrap_angle(e) if self.angle else e
        integral = jnp.clip(state.integral + e * self.dt, -self.i_max, self.i_max)
        u = (-self.kp * e - self.ki * integral - self.kd * (y_rate - ref.v) + ref.a) / b
        return PIDState(integral, y, y_rate), u

    def applied(self, state, u, b):
        return state  # no observer: nothing to record

    def estimate(self, state):
        return Estimate(x1=state.y, x2=state.y_rate, f=jnp.zeros_like(state.y))


def main(duration: float = 3.0) -> dict[str, float]:
    scenario = Scenario(
        name="constant-roll-disturbance",
        duration=duration,
        disturbance=ChannelDisturbance(roll=Step(2.0, 0.2)),
        controller=ControllerConfig(attitude="pd"),
    )
    pid = (PIDChannel(), PIDChannel(), PIDChannel(angle=True))
    out = {}
    for name, att in (("pd", "pd"), ("pid", pid)):
        # the user's channels go straight into the controller settings: no library change
        sc = scenario.replace(controller=ControllerConfig(attitude=att))
        r = simulate(sc)
        roll_err = r["euler"][:, 0] - r["attitude_sp"][:, 0]
        out[name] = float(np.abs(roll_err[-1]))
        print(f"{name:4s} status {r.status.name:8s} final roll error {out[name]:.3e} rad")
    print(f"PD steady error expected d / Kp = {2.0 / 100.0:.3e} rad")
    return out


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)  # float64, the reference accuracy: before any array
    main()
