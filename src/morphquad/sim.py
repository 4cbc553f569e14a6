"""Closed-loop simulation: ``simulate(scenario) -> SimResult``.

One control sample of length ``dt`` (s) does, in order (NOTES.md C15, section 5):

1. measure the plant (position, velocity, ZYX Euler angles and rates, arm angles) with
   optional Gaussian noise;
2. advance the arm command (the morph schedule) through the servo model (rate limit, lag);
3. run the cascade controller (observers see the input applied over the last sample);
4. evaluate disturbances at mid-sample, wind drag from the relative air velocity;
5. log, including the true lumped disturbance ``f_true = x2' - b u - d`` of each attitude
   channel computed from the plant's own derivative;
6. advance the plant by ``plant_substeps`` RK4 steps with the rotor commands held.

A run whose state becomes NaN or leaves the :class:`DivergenceLimits` ends with that
:class:`~morphquad.errors.ExitStatus`; the state is frozen from then on and the result is
truncated there (no traceback).
"""

from __future__ import annotations

import abc
import os
from collections.abc import Callable
from typing import Any

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import Array

from .actuators import clip_rotor_speed, servo_rate
from .airframe import Airframe

# --------------------------------------------------------------------------------------------
# Configuration: the dataclasses live in morphquad.config (one set of validators); re-exported here
from .config.scenario import (  # noqa: E402
    ControllerConfig,
    DivergenceLimits,
    InitialConditions,
    ObserverConfig,
    Scenario,
    SensorNoise,
)
from .controllers import (
    CascadeController,
    Measurement,
)
from .disturbances import (
    ChannelDisturbance,
    ForceTorque,
    Wind,
    drag_force,
    wind_series,
)
from .errors import ConfigError, ExitStatus
from .frames import euler_from_quat, euler_rate_matrix, quat_to_rotmat
from .morphing import AbstractMorphSchedule, Hold
from .observers import AbstractObserver
from .plant import (
    PlantInput,
    PlantOptions,
    PlantState,
    dynamics,
    geometry,
    initial_state,
    rk4_step,
)
from .references import AbstractReference, Setpoints
from .scalarize import jit_with_barriers

__all__ = [
    "AbstractAccumulator",
    "ControllerConfig",
    "DivergenceLimits",
    "InitialConditions",
    "ObserverConfig",
    "Scenario",
    "SensorNoise",
    "SimModel",
    "build_model",
    "run_model",
    "simulate",
]


# --------------------------------------------------------------------------------------------
# The compiled model


class SimModel(eqx.Module):
    """Every numeric component of a run, as one pytree (what :func:`simulate_batch` vmaps)."""

    airframe: Airframe
    controller: CascadeController
    monitors: tuple[AbstractObserver, ...]
    reference: AbstractReference
    morph: AbstractMorphSchedule
    disturbance: ChannelDisturbance
    force_torque: ForceTorque
    wind: Wind | None
    drag_coeffs: Array
    noise: SensorNoise
    init_pos: Array
    init_vel: Array
    init_euler: Array
    init_omega: Array
    dt: float = eqx.field(static=True)
    n_steps: int = eqx.field(static=True)
    substeps: int = eqx.field(static=True)
    plant: PlantOptions = eqx.field(static=True)
    limits: DivergenceLimits = eqx.field(static=True)
    noisy: bool = eqx.field(static=True, default=True)
    """False when every sensor noise level is zero: no random numbers are drawn per sample."""


def _has_noise(noise: SensorNoise) -> bool:
    return any(bool(np.any(np.asarray(x) != 0)) for x in jax.tree_util.tree_leaves(noise))


def build_model(scenario: Scenario) -> SimModel:
    """Build the :class:`SimModel` of a scenario (observers designed, gains checked)."""
    from .airframe import load_airframe

    af = scenario.airframe if scenario.airframe is not None else load_airframe("default")
    ctrl_af = scenario.controller_airframe if scenario.controller_airframe is not None else af
    f = jnp.float64
    return SimModel(
        airframe=af,
        controller=scenario.controller.build(ctrl_af, scenario.dt, scenario.plant.gravity),
        monitors=tuple(m.build(scenario.dt) for m in scenario.controller.monitors),
        reference=scenario.reference
        if scenario.reference is not None
        else Setpoints([0.0], [[0.0, 0.0, 0.0]]),
        morph=scenario.morph
        if scenario.morph is not None
        else Hold(jnp.deg2rad(jnp.full(4, 45.0))),
        disturbance=scenario.disturbance,
        force_torque=scenario.force_torque,
        wind=scenario.wind,
        drag_coeffs=jnp.asarray(scenario.drag_coeffs, f),
        noise=scenario.noise,
        init_pos=jnp.asarray(scenario.initial.pos_w, f),
        init_vel=jnp.asarray(scenario.initial.vel_w, f),
        init_euler=jnp.asarray(scenario.initial.euler, f),
        init_omega=jnp.asarray(scenario.initial.omega_b, f),
        dt=scenario.dt,
        n_steps=scenario.n_steps,
        substeps=scenario.plant_substeps,
        plant=scenario.plant,
        limits=scenario.limits,
        noisy=_has_noise(scenario.noise),
    )


def _measure(state: PlantState, noise: SensorNoise, key: Array | None) -> Measurement:
    euler = euler_from_quat(state.quat_wb)
    rate = euler_rate_matrix(euler) @ state.omega_b
    if key is None:  # no sensor noise in this model: draw nothing
        return Measurement(state.pos_w, state.vel_w, euler, rate, state.arm_angle)
    k = jax.random.split(key, 4)
    n3 = lambda kk: jax.random.normal(kk, (3,), state.pos_w.dtype)  # noqa: E731
    return Measurement(
        pos_w=state.pos_w + noise.position * n3(k[0]),
        vel_w=state.vel_w + noise.velocity * n3(k[1]),
        euler=euler + noise.angle * n3(k[2]),
        euler_rate=rate + noise.rate * n3(k[3]),
        arm_angle=state.arm_angle,
    )


def _euler_accel(state: PlantState, deriv: PlantState) -> Array:
    """Second derivative of the ZYX Euler angles (rad/s^2) from the plant derivative."""

    def rate(q: Array, w: Array) -> Array:
        return euler_rate_matrix(euler_from_quat(q)) @ w

    _, acc = jax.jvp(rate, (state.quat_wb, state.omega_b), (deriv.quat_wb, deriv.omega_b))
    return acc


class _Carry(eqx.Module):
    plant: PlantState
    ctrl: Any
    monitors: tuple[Any, ...]
    mon_u: Array
    mon_b: Array
    status: Array
    step_end: Array


def _status_of(state: PlantState, limits: DivergenceLimits) -> Array:
    leaves = jax.tree_util.tree_leaves(state)
    finite = jnp.all(jnp.stack([jnp.all(jnp.isfinite(x)) for x in leaves]))
    tilt_cos = quat_to_rotmat(state.quat_wb)[2, 2]
    out = (
        (jnp.linalg.norm(state.pos_w) > limits.position)
        | (jnp.linalg.norm(state.vel_w) > limits.speed)
        | (jnp.linalg.norm(state.omega_b) > limits.rate)
        | (tilt_cos < np.cos(np.deg2rad(limits.tilt_deg)))
    )
    return jnp.where(
        ~finite,
        ExitStatus.NAN.code,
        jnp.where(out, ExitStatus.DIVERGED.code, ExitStatus.SUCCESS.code),
    )


def run_model(
    model: SimModel,
    key: Array,
    reducer: Callable[[dict[str, Array]], Any] | AbstractAccumulator | None = None,
    *,
    scan: Callable[..., Any] = jax.lax.scan,
) -> tuple[dict[str, Array], Array, Array]:
    """Run a model; pure and jit/vmap-able.

    Args:
        model: the :class:`SimModel`.
        key: ``jax.random`` key of the sensor noise and turbulence.
        reducer: if given, each sample's log is passed through it before stacking (summary
            studies keep only what they need). An :class:`AbstractAccumulator` instead folds
            the samples of the live part of the run into its state inside the scan (constant
            memory); ``log`` is then its final state.
        scan: the time loop, with :func:`jax.lax.scan`'s signature; the Monte-Carlo code
            passes :func:`morphquad.scalarize.scan_scalarized` for large vmapped batches.

    Returns:
        ``(log, status, step_end)``: the per-sample log (arrays with leading time axis),
        the :class:`ExitStatus` code and the sample index where the run ended.
    """
    af, ctrl, dt = model.airframe, model.controller, model.dt
    k_wind, k_noise = jax.random.split(key)
    wind_w = wind_series(model.wind, k_wind, dt, model.n_steps) if model.wind is not None else None
    theta0 = jnp.clip(model.morph(0.0), af.arm_min, af.arm_max)
    from .allocation import hover_speeds

    hover = hover_speeds(af, theta0, model.plant.gravity)
    s0 = initial_state(
        af, theta0, model.init_pos, model.init_vel, model.init_euler, model.init_omega, hover
    )

    def noise_key(i: Array | int) -> Array | None:
        return jax.random.fold_in(k_noise, i) if model.noisy else None

    m0 = _measure(s0, model.noise, noise_key(0))
    carry0 = _Carry(
        plant=s0,
        ctrl=ctrl.init(m0, hover),
        monitors=tuple(jax.vmap(obs.init)(m0.euler) for obs in model.monitors),
        mon_u=jnp.zeros(3),
        mon_b=jnp.ones(3),
        status=jnp.asarray(ExitStatus.SUCCESS.code),
        step_end=jnp.asarray(model.n_steps),
    )

    def sample(carry: _Carry, k: Array) -> tuple[_Carry, dict[str, Array], Array]:
        t = k * dt
        s = carry.plant
        meas = _measure(s, model.noise, noise_key(k + 1))
        arm_rate = servo_rate(af, s.arm_angle, model.morph(t + dt), dt)
        ref = model.reference(t)
        with jax.named_scope("controller"):
            ctrl_state, out = ctrl.step(carry.ctrl, meas, ref)
        cmd = clip_rotor_speed(af, out.rotor_command)
        mons = tuple(
            jax.vmap(obs.step)(ms, meas.euler, carry.mon_u, carry.mon_b)
            for obs, ms in zip(model.monitors, carry.monitors, strict=True)
        )
        t_mid = t + 0.5 * dt
        d_ch = model.disturbance(t_mid)
        f_ext, tau_ext = model.force_torque(t_mid)
        rot = quat_to_rotmat(s.quat_wb)
        if model.force_torque.frame == "body":
            f_ext_w, tau_ext_b = rot @ f_ext, tau_ext
        else:
            f_ext_w, tau_ext_b = f_ext, rot.T @ tau_ext
        if wind_w is not None:
            v_rel = rot.T @ (s.vel_w - wind_w[k])
            f_ext_w = f_ext_w + rot @ drag_force(v_rel, model.drag_coeffs)
        inp = PlantInput(cmd, arm_rate, f_ext_w, tau_ext_b, d_ch)
        # true lumped disturbance of each attitude channel, with the torque actually applied
        no_lag = ~(af.rotor_time_constant > 0)
        s_now = eqx.tree_at(lambda x: x.rotor_speed, s, jnp.where(no_lag, cmd, s.rotor_speed))
        with jax.named_scope("plant_derivative"):
            geo = geometry(af, s.arm_angle, arm_rate, model.plant)
            deriv = dynamics(s_now, inp, af, model.plant, geo)
            mp = geo.mass_properties
            tau_applied = (geo.effectiveness @ s_now.rotor_speed**2)[1:]
            f_true = _euler_accel(s_now, deriv) - out.b * tau_applied - d_ch
        # plant
        new = s
        with jax.named_scope("plant_rk4"):
            for _ in range(model.substeps):
                k1 = deriv if new is s else None  # the first substep starts at s_now
                new = rk4_step(new, inp, dt / model.substeps, af, model.plant, k1)
        alive = carry.status == ExitStatus.SUCCESS.code
        with jax.named_scope("status"):
            status = jnp.where(alive, _status_of(new, model.limits), carry.status)
        ended_now = alive & (status != ExitStatus.SUCCESS.code)
        keep = lambda a, b: jax.tree_util.tree_map(  # noqa: E731
            lambda x, y: jnp.where(alive, x, y), a, b
        )
        est = ctrl.attitude_estimates(ctrl_state)
        log: dict[str, Array] = {
            "pos_w": s.pos_w,
            "vel_w": s.vel_w,
            "euler": euler_from_quat(s.quat_wb),
            "omega_b": s.omega_b,
            "arm_angle": s.arm_angle,
            "rotor_speed": s_now.rotor_speed,
            "rotor_command": cmd,
            "pos_ref": ref.pos_w,
            "yaw_ref": ref.yaw,
            "attitude_sp": out.attitude_sp,
            "acc_cmd": out.acc_cmd,
            "wrench_cmd": out.wrench_cmd,
            "wrench_applied": out.wrench_applied,
            "b": out.b,
            "cog": mp.cog,
            "inertia": mp.inertia,
            "est_x1": est.x1,
            "est_x2": est.x2,
            "est_f": est.f,
            "f_true": f_true,
            "d_ext": d_ch,
            "saturated": out.allocation.saturated,
            "yaw_limited": out.allocation.yaw_limited,
            "tilt_scale": out.allocation.tilt_scale,
            "singular": out.allocation.singular,
        }
        for i, (obs, ms) in enumerate(zip(model.monitors, mons, strict=True)):
            e = jax.vmap(obs.estimate)(ms)
            log[f"mon{i}_f"] = e.f
            log[f"mon{i}_x1"] = e.x1
        new_carry = _Carry(
            plant=keep(new, s),
            ctrl=keep(ctrl_state, carry.ctrl),
            monitors=keep(mons, carry.monitors),
            mon_u=out.wrench_applied[1:],
            mon_b=out.b,
            status=status,
            step_end=jnp.where(ended_now, k + 1, carry.step_end),
        )
        return new_carry, log, alive

    if isinstance(reducer, AbstractAccumulator):
        acc_reducer = reducer

        # The accumulator rides in the scan carry; the samples are never stacked.
        def acc_body(c: tuple[_Carry, Any], k: Array) -> tuple[tuple[_Carry, Any], None]:
            new_carry, log, alive = sample(c[0], k)
            with jax.named_scope("accumulate"):
                return (new_carry, acc_reducer.update(c[1], log, alive)), None

        (final, acc_final), _ = scan(
            acc_body, (carry0, acc_reducer.init(model)), jnp.arange(model.n_steps)
        )
        return acc_final, final.status, final.step_end

    def body(carry: _Carry, k: Array) -> tuple[_Carry, Any]:
        new_carry, log, _ = sample(carry, k)
        return new_carry, (log if reducer is None else reducer(log))

    final, logs = scan(body, carry0, jnp.arange(model.n_steps))
    return logs, final.status, final.step_end


class AbstractAccumulator(eqx.Module):
    """A reducer of :func:`run_model` that keeps a constant-size state instead of a time series.

    Rules:

    1. ``init(model)`` returns the initial state (a pytree of arrays).
    2. ``update(state, log, alive)`` folds one sample's log (the dict :func:`run_model` logs)
       into the state; ``alive`` is False for the samples after the run ended (ignore them).
    3. Both are pure and jit/vmap-able.
    """

    @abc.abstractmethod
    def init(self, model: SimModel) -> Any:
        """Initial accumulator state."""

    @abc.abstractmethod
    def update(self, state: Any, log: dict[str, Array], alive: Array) -> Any:
        """Fold one sample into the state."""


_run_jit = jit_with_barriers(run_model, fast_compile=True)


LOG_VALUES_PER_SAMPLE = 79
"""Numbers :func:`run_model` logs per sample without monitors (the entries of its log dict:
vectors of 1, 3, 4 and the 3x3 inertia); each monitor observer adds :data:`LOG_VALUES_PER_MONITOR`."""
LOG_VALUES_PER_MONITOR = 6


def log_bytes(scenario: Scenario, n_runs: int = 1) -> int:
    """Upper estimate of the memory (bytes) that the full logs of ``n_runs`` runs take.

    ``n_runs x n_steps x values per sample x 8`` (every value counted as float64).
    """
    values = LOG_VALUES_PER_SAMPLE + LOG_VALUES_PER_MONITOR * len(scenario.controller.monitors)
    return int(n_runs) * int(scenario.n_steps) * values * 8


def _available_memory() -> int | None:
    """Bytes of memory available to new allocations (``MemAvailable``), None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        import psutil

        return int(psutil.virtual_memory().available)
    except Exception:  # noqa: BLE001 (psutil missing or unsupported platform: no check)
        return None


def _fmt_bytes(n: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n < 1000 or unit == "TB":
            return f"{n:.3g} {unit}"
        n /= 1000
    return f"{n:.3g} TB"  # pragma: no cover


def check_log_memory(
    scenario: Scenario, n_runs: int = 1, max_log_bytes: int | None = None, what: str = "simulate"
) -> int:
    """Refuse, before any work, a run whose full logs would not fit in memory.

    Args:
        scenario: the scenario (its duration, dt and monitors set the log size).
        n_runs: runs whose logs are kept together.
        max_log_bytes: the allowance (bytes); default ``$MORPHQUAD_MAX_LOG_BYTES`` or half of
            the memory available now (the logs are copied once from the device to numpy).
        what: the call named in the message.

    Returns:
        The estimate (bytes).

    Raises:
        ConfigError: the estimate exceeds the allowance; the message gives the estimate and
            the fixes.
    """
    need = log_bytes(scenario, n_runs)
    source = "max_log_bytes"
    if max_log_bytes is None and os.environ.get("MORPHQUAD_MAX_LOG_BYTES"):
        try:
            max_log_bytes = int(float(os.environ["MORPHQUAD_MAX_LOG_BYTES"]))
            source = "$MORPHQUAD_MAX_LOG_BYTES"
        except ValueError:
            raise ConfigError(
                "MORPHQUAD_MAX_LOG_BYTES",
                os.environ["MORPHQUAD_MAX_LOG_BYTES"],
                "a number of bytes",
                "e.g. MORPHQUAD_MAX_LOG_BYTES=8e9",
            ) from None
    if max_log_bytes is None:
        avail = _available_memory()
        if avail is None:
            return need
        max_log_bytes, source = avail // 2, "half the memory available now"
    if need <= max_log_bytes:
        return need
    values = need // (8 * max(int(n_runs), 1) * max(scenario.n_steps, 1))
    runs = f"{int(n_runs)} runs x " if n_runs != 1 else ""
    raise ConfigError(
        "duration",
        scenario.duration,
        f"a run whose logs fit in memory: {what} would keep {runs}{scenario.n_steps} samples x "
        f"{values} values x 8 bytes = {_fmt_bytes(need)} of logs, more than the "
        f"{_fmt_bytes(max_log_bytes)} allowed ({source})",
        "keep only the summary metrics (morphquad.simulate_batch(..., summary_only=True) or "
        "`morphquad montecarlo`, memory independent of the duration), or a shorter duration or "
        "a larger dt (there is no log decimation option); or raise the allowance with "
        "max_log_bytes= or $MORPHQUAD_MAX_LOG_BYTES",
    )


def simulate(scenario: Scenario, *, max_log_bytes: int | None = None) -> Any:
    """Simulate a scenario and return a :class:`~morphquad.results.SimResult`.

    A run that diverges or produces NaN ends with that status and the data up to that point
    (:attr:`~morphquad.results.SimResult.status_detail` says which limit tripped).

    Args:
        scenario: a :class:`Scenario` (``morphquad.load_scenario(name_or_path)`` reads one).
        max_log_bytes: refuse a run whose logs exceed this many bytes (default: half the
            available memory, see :func:`check_log_memory`).

    Raises:
        TypeError: ``scenario`` is not a :class:`Scenario` (e.g. a name or a path).
        ConfigError: the logs would not fit in memory.
    """
    from .results import SimResult

    if not isinstance(scenario, Scenario):
        hint = (
            f"morphquad.simulate(morphquad.load_scenario({str(scenario)!r}))"
            if isinstance(scenario, str | os.PathLike)
            else "morphquad.simulate(morphquad.Scenario(...))"
        )
        raise TypeError(
            f"simulate: scenario must be a morphquad.Scenario, got {type(scenario).__name__} "
            f"{scenario!r}; load it first: {hint}"
        )
    check_log_memory(scenario, 1, max_log_bytes)
    model = build_model(scenario)
    logs, status, step_end = _run_jit(model, jax.random.PRNGKey(scenario.seed))
    return SimResult.from_logs(scenario, jax.device_get(logs), int(status), int(step_end), model)
