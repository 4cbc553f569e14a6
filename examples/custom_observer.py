"""Plug your own disturbance observer into the ADRC channels.

``PlacedESO`` subclasses :class:`morphquad.observers.AbstractObserver`: an extended state observer
with two extended states (f, f') whose discrete poles are placed individually with
``scipy.signal.place_poles`` on the exact zero-order-hold model (a current observer, like the
library's zoh GPI), instead of the binomial ``(s + w0)^4``. It is passed as ``ControllerConfig(observer=PlacedESO())``, so the ADRC
channels on roll, pitch and yaw use it, and compared with the built-in GPI.

Run: ``python examples/custom_observer.py``.
"""

from __future__ import annotations

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import scipy.linalg
import scipy.signal

from morphquad.disturbances import ChannelDisturbance, Sine
from morphquad.observers import AbstractObserver, Estimate
from morphquad.sim import ControllerConfig, ObserverConfig, Scenario, simulate


class PlacedESO(AbstractObserver):
    """ESO with state ``[x1, x2, f, f']`` and continuous poles ``-bandwidth * spread``.

    Args:
        bandwidth: rad/s. spread: pole multipliers (distinct, positive). dt: sample time, s.
    """

    dt: float = eqx.field(static=True)
    phi: jax.Array
    gamma: jax.Array
    gain: jax.Array

    def __init__(self, bandwidth=50.0, spread=(0.7, 0.9, 1.1, 1.3), dt=1e-3):
        n = 4
        a = np.eye(n, k=1)  # x1' = x2, x2' = f + b u, f' = f1, f1' = 0
        phi = scipy.linalg.expm(a * dt)
        gamma = np.array([dt**2 / 2, dt, 0.0, 0.0])  # b u held over the sample
        c = np.eye(n)[0]
        poles = np.exp(-bandwidth * np.asarray(spread) * dt)
        # current observer X = Xp + L (y - C Xp), error matrix (I - L C) Phi = Phi - L (C Phi)
        placed = scipy.signal.place_poles(phi.T, (c @ phi)[:, None], poles)
        self.dt = dt
        self.phi = jnp.asarray(phi)
        self.gamma = jnp.asarray(gamma)
        self.gain = jnp.asarray(placed.gain_matrix[0])

    def init(self, y0):
        y0 = jnp.asarray(y0, float)
        return jnp.stack([y0, 0 * y0, 0 * y0, 0 * y0])

    def step(self, state, y, u, b):
        pred = self.phi @ state + self.gamma * (jnp.asarray(b) * jnp.asarray(u))
        return pred + self.gain * (jnp.asarray(y) - pred[0])

    def estimate(self, state):
        return Estimate(x1=state[0], x2=state[1], f=state[2])


def main(duration: float = 3.0) -> dict[str, float]:
    scenario = Scenario(
        name="roll-sine", duration=duration, disturbance=ChannelDisturbance(roll=Sine(8.0, 2.0))
    )
    out = {}
    for name, obs in (("gpi (built-in)", ObserverConfig()), ("placed ESO", PlacedESO())):
        # the user's observer goes straight into the controller settings: no library change
        r = simulate(scenario.replace(controller=ControllerConfig(observer=obs)))
        est_err = r["f_true"][:, 0] + r["d_ext"][:, 0] - r["est_f"][:, 0]
        k = len(r.t) // 3
        out[name] = float(np.max(np.abs(r["pos_w"][:, 1])))
        print(
            f"{name:15s} {r.status.name:8s} max |y| {out[name]:.3e} m, "
            f"max |f - f_hat| after {r.t[k]:.1f} s {np.max(np.abs(est_err[k:])):.3e} rad/s^2"
        )
    return out


if __name__ == "__main__":
    jax.config.update("jax_enable_x64", True)  # float64, the reference accuracy: before any array
    main()
