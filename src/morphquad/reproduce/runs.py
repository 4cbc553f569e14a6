"""The runs of ``morphquad reproduce``: scenarios, the shared compiled layout, the list of runs.

- the paper's scenarios (:func:`paper_scenario`: the built-in file, or an equivalent in-code
  fallback) and the asymmetric case (:func:`asym_scenario`);
- the shared layout (:func:`canonical`): every run of one mode gets the same duration, the same
  ESO monitor and the same pytree layout, so that runs differing only in numbers share one
  compilation of :func:`morphquad.sim.simulate`; :func:`execute` cuts each result back to its
  scenario's own duration;
- the paper-literal options of NOTES.md section 2 (:func:`_variants`) and the list of labelled
  runs (:func:`plan_runs`), executed in order by :func:`execute`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import warnings
from collections.abc import Callable
from typing import Any

import numpy as np

NOISE_STD = 1.0e-3
"""Angle-measurement noise (rad, standard deviation) of the noise run."""
QUICK_DURATION = 8.5
"""Duration (s) of every run in quick mode (covers the morph at 7-8 s)."""
YAW_KICK_DEG = 1.0
"""Initial yaw error (deg) of the C9 runs, so that an unstable yaw loop shows within the run."""
ASYM_IDS = ("C6", "C5", "C11", "C12", "C8", "C14")
"""The paper-literal options rerun on the asymmetric case (:func:`asym_scenario`)."""
ASYM_YAW_STEP_DEG = 90.0
"""Yaw set-point step (deg) of the asymmetric case at the start of the fold: saturates rotors."""
PAPER_SCENARIOS = (
    "paper-morph", "paper-internal", "paper-external",
    "paper-case1", "paper-case2", "paper-case3",
)  # fmt: skip
"""The paper's scenarios, in run order."""
CASES = ("paper-case1", "paper-case2", "paper-case3")
"""The position-control cases (Fig. 6-8), each also run with the PD baseline."""
VARIANT_BASE = "paper-case3"
"""The scenario that each paper-literal option changes."""
KICK_LABEL = f"{VARIANT_BASE} GPI, {YAW_KICK_DEG:g} deg initial yaw"
"""Label of the default run with the C9 initial yaw error."""


# --------------------------------------------------------------------------------------------
# Scenarios


def _arr(*xs: float) -> list[Any]:
    import jax.numpy as jnp

    return [jnp.asarray(x) for x in xs]


def _fallback_scenario(name: str) -> Any:
    """Equivalent in-code scenario, used only where the built-in file does not exist."""
    from ..disturbances import ChannelDisturbance, Sine, Square
    from ..morphing import paper_schedule
    from ..references import Setpoints
    from ..sim import ControllerConfig, InitialConditions, ObserverConfig, Scenario

    mon = (ObserverConfig(kind="eso", extended_states=1, bandwidth=50.0),)
    ctrl = ControllerConfig(monitors=mon)
    hover = Setpoints([0.0], [[0.0, 0.0, -1.0]])
    start = InitialConditions(pos_w=(0.0, 0.0, -1.0))
    base = Scenario(name=name, duration=10.0, initial=start, reference=hover, controller=ctrl)
    morph = paper_schedule()
    sine = Sine(*_arr(8.0, 2.0))
    square = Square(*_arr(2.0, 4.0))
    if name == "paper-morph":
        return base.replace(morph=morph, description="paper morph X -> H, 7-8 s (Fig. 2, 3)")
    if name == "paper-internal":
        return base.replace(
            morph=morph,
            disturbance=ChannelDisturbance(roll=sine, pitch=sine),
            controller=dataclasses.replace(ctrl, b_mode="nominal"),
            description="morph under 8 sin(2t) on roll and pitch, nominal b0 (Fig. 4, C15)",
        )
    if name == "paper-external":
        return base.replace(
            disturbance=ChannelDisturbance(roll=square),
            description="square wave 2 rad/s^2, period 4 s, on roll (Fig. 5)",
        )
    origin = InitialConditions(pos_w=(0.0, 0.0, 0.0))
    if name == "paper-case1":
        return base.replace(
            initial=origin,
            morph=morph,
            disturbance=ChannelDisturbance(roll=square),
            description="square wave on roll, morph 7-8 s (Fig. 6)",
        )
    if name == "paper-case2":
        return base.replace(
            initial=origin,
            reference=Setpoints([0.0], [[1.0, 0.0, -1.5]]),
            morph=morph,
            disturbance=ChannelDisturbance(pitch=sine),
            description="8 sin(2t) on pitch, other operating point, morph 7-8 s (Fig. 7)",
        )
    if name == "paper-case3":
        return base.replace(
            initial=origin,
            reference=Setpoints([0.0, 5.0], [[0.5, -0.5, -1.0], [1.0, 0.5, -1.5]]),
            morph=morph,
            disturbance=ChannelDisturbance(roll=sine, pitch=sine),
            description="8 sin(2t) on roll and pitch, set point changes at 5 s (Fig. 8)",
        )
    raise KeyError(name)


def paper_scenario(name: str) -> tuple[Any, str]:
    """The built-in scenario ``name`` and where it came from (``"file"`` or ``"in-code"``)."""
    from ..errors import MorphquadError

    try:
        from ..scenario import list_scenarios, load_scenario

        if name in list_scenarios():
            return load_scenario(name), "file"
    except (ImportError, MorphquadError, FileNotFoundError):
        pass
    return _fallback_scenario(name), "in-code"


def asym_scenario(base: Any) -> Any:
    """The asymmetric case of the paper-literal options, built from ``base`` (``paper-case3``).

    Only arm 1 folds, from 45 to 0 deg, linearly between 7 and 8 s (45 deg/s, the default servo's
    limit; arms 2-4 stay at 45 deg), so the CoG leaves the centre and Jxy becomes nonzero
    (NOTES.md section 4). The disturbances (8 sin(2t) on roll and pitch) stay; the set points are
    the origin, (1, 1, -1) m NED at 3 s, and at 7 s, with the fold, a yaw step of
    :data:`ASYM_YAW_STEP_DEG` that drives rotors into their limits.
    """
    from ..morphing import LinearRamp
    from ..references import Setpoints

    yaw = math.radians(ASYM_YAW_STEP_DEG)
    return base.replace(
        name="asym-fold",
        description=(
            "paper-case3 with only arm 1 folding 45 -> 0 deg between 7 and 8 s (arms 2-4 at "
            "45 deg), 8 sin(2t) on roll and pitch, set points origin, (1, 1, -1) m NED at 3 s, "
            f"and a yaw step of {ASYM_YAW_STEP_DEG:g} deg at 7 s (in code, reproduce.asym_scenario)"
        ),
        morph=LinearRamp.from_deg([45.0] * 4, [0.0, 45.0, 45.0, 45.0], 7.0, 8.0),
        reference=Setpoints(
            [0.0, 3.0, 7.0], [[0.0, 0.0, 0.0], [1.0, 1.0, -1.0], [1.0, 1.0, -1.0]], [0.0, 0.0, yaw]
        ),
    )


def _canon_signal(sig: Any) -> Any:
    """A :class:`Sum` of (Square, Sine) equal to ``sig`` (same values), or ``sig`` unchanged."""
    from ..disturbances import Sine, Square, Sum, Zero

    zsq, zsin = Square(*_arr(0.0, 1.0)), Sine(*_arr(0.0, 1.0))
    if type(sig) is Zero:
        return Sum((zsq, zsin))
    if type(sig) is Square:
        return Sum((sig, zsin))
    if type(sig) is Sine:
        return Sum((zsq, sig))
    return sig


def canonical(sc: Any, duration: float) -> Any:
    """``sc`` run for ``duration`` s in the shared layout (see the module docstring).

    The disturbance signals, the morph schedule and the set points are rewritten into forms that
    give exactly the same values; the ESO monitor (m = 1, the controller's w0) is the only monitor.
    """
    from ..disturbances import ChannelDisturbance
    from ..morphing import Hold, LinearRamp
    from ..references import Setpoints
    from ..sim import ObserverConfig

    d = sc.disturbance
    dist = ChannelDisturbance(
        roll=_canon_signal(d.roll), pitch=_canon_signal(d.pitch), yaw=_canon_signal(d.yaw)
    )
    morph = sc.morph
    if morph is None or type(morph) is Hold:
        a = morph.angles if morph is not None else np.deg2rad(np.full(4, 45.0))
        morph = LinearRamp(a, a, *_arr(0.0, 1.0))
    ref = sc.reference
    if ref is None:
        ref = Setpoints([0.0], [list(sc.initial.pos_w)])
    if type(ref) is Setpoints and len(ref.times) < 4:
        times = list(np.asarray(ref.times))
        pos = [list(p) for p in np.asarray(ref.positions)]
        yaw = list(np.asarray(ref.yaw))
        while len(times) < 4:
            times.append(max(times[-1], duration) + 1.0e3)
            pos.append(pos[-1])
            yaw.append(yaw[-1])
        ref = Setpoints(times, pos, yaw)
    eso = ObserverConfig(kind="eso", extended_states=1, bandwidth=sc.controller.observer.bandwidth)
    ctrl = dataclasses.replace(sc.controller, monitors=(eso,))
    return sc.replace(
        duration=duration, disturbance=dist, morph=morph, reference=ref, controller=ctrl
    )


def _truncate(result: Any, duration: float) -> Any:
    n = min(len(result.t), int(round(duration / result.meta.get("dt", 1e-3))))
    return dataclasses.replace(
        result, t=result.t[:n], data={k: v[:n] for k, v in result.data.items()}
    )


# --------------------------------------------------------------------------------------------
# The variants (NOTES.md section 2)


def _variants() -> list[tuple[str, str, Callable[[Any], Any], str]]:
    """(id, what changed, scenario transform, key metric) for each paper-literal option."""
    from ..plant import PlantOptions

    def ctrl(**kw: Any) -> Callable[[Any], Any]:
        return lambda sc: sc.replace(controller=dataclasses.replace(sc.controller, **kw))

    def obs(**kw: Any) -> Callable[[Any], Any]:
        return lambda sc: sc.replace(
            controller=dataclasses.replace(
                sc.controller, observer=dataclasses.replace(sc.controller.observer, **kw)
            )
        )

    def af(**kw: Any) -> Callable[[Any], Any]:
        def f(sc: Any) -> Any:
            from ..airframe import load_airframe

            a = sc.airframe if sc.airframe is not None else load_airframe("default")
            return sc.replace(airframe=a.with_options(**kw))

        return f

    def plant(**kw: Any) -> Callable[[Any], Any]:
        return lambda sc: sc.replace(plant=dataclasses.replace(sc.plant, **kw))

    _ = PlantOptions
    return [
        (
            "C1",
            "printed GPI gains 6w0, 15w0^2, 13w0^3, 15w0, 6w0, w0 (allow_unstable)",
            obs(gains="paper", allow_unstable=True),
            "status",
        ),
        ("C9", "b = 1/Jyy on every channel (b_mode='paper')", ctrl(b_mode="paper"), "yaw"),
        (
            "Euler",
            "forward-Euler observer discretisation instead of ZOH",
            obs(discretization="euler"),
            "estimation",
        ),
        (
            "C13",
            "small-angle attitude mapping of the position loop",
            ctrl(mapping="small_angle"),
            "position",
        ),
        (
            "C6",
            "diagonal-only inertia (inertia_model='diagonal')",
            af(inertia_model="diagonal"),
            "position",
        ),
        (
            "C5",
            "arm inertia rotated by Rz(theta_i) (arm_rotation='paper')",
            af(arm_rotation="paper"),
            "position",
        ),
        (
            "C11",
            "Eq. 12 allocation rows (allocation_rows='paper')",
            ctrl(allocation_rows="paper"),
            "position",
        ),
        (
            "C12",
            "unbounded inverse Omega = M^-1 F (allocation='unbounded')",
            ctrl(allocation="unbounded"),
            "position",
        ),
        (
            "C8",
            "no J' omega term in the plant (PlantOptions(inertia_rate=False))",
            plant(inertia_rate=False),
            "estimation",
        ),
        (
            "C14",
            "e' from the observer x2_hat (rate_source='observer')",
            ctrl(rate_source="observer"),
            "position",
        ),
    ]


def _kick_yaw(sc: Any) -> Any:
    e = sc.initial.euler
    init = dataclasses.replace(sc.initial, euler=(e[0], e[1], e[2] + math.radians(YAW_KICK_DEG)))
    return sc.replace(initial=init)


# --------------------------------------------------------------------------------------------
# Running


class _Progress:
    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled, self.i = total, enabled, 0
        self.bar: Any = None
        if enabled:
            try:
                from tqdm import tqdm

                self.bar = tqdm(total=total, file=sys.stderr, leave=False)
            except ImportError:
                self.bar = None

    def start(self, label: str) -> None:
        self.i += 1
        if self.bar is not None:
            self.bar.set_description(label)

    def done(self, label: str, seconds: float, status: str) -> None:
        if not self.enabled:
            return
        tail = "" if status == "SUCCESS" else f" ({status})"
        line = f"[{self.i}/{self.total}] {label} ... {seconds:.1f} s{tail}"
        if self.bar is not None:
            self.bar.write(line, file=sys.stderr)
            self.bar.update(1)
        else:
            print(line, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def load_paper_scenarios() -> tuple[dict[str, Any], dict[str, str]]:
    """The scenarios of :data:`PAPER_SCENARIOS` and where each came from (:func:`paper_scenario`)."""
    loaded = {n: paper_scenario(n) for n in PAPER_SCENARIOS}
    scen = {n: s for n, (s, _) in loaded.items()}
    source = {n: src for n, (_, src) in loaded.items()}
    return scen, source


def _pd(sc: Any) -> Any:
    return sc.replace(controller=dataclasses.replace(sc.controller, attitude="pd"))


def plan_runs(
    scen: dict[str, Any], own: dict[str, float], asym: Any
) -> list[tuple[str, Any, float]]:
    """Every run of :func:`~morphquad.reproduce.reproduce`, in order: (label, scenario, duration).

    ``scen``: the paper's scenarios; ``own``: each one's duration (s); ``asym``: the asymmetric
    case (:func:`asym_scenario`).
    """
    from ..sim import SensorNoise

    jobs: list[tuple[str, Any, float]] = []
    for n in PAPER_SCENARIOS:
        jobs.append((f"{n} GPI", scen[n], own[n]))
    noisy = scen["paper-external"].replace(noise=SensorNoise(angle=NOISE_STD))
    jobs.append(("paper-external GPI + angle noise", noisy, own["paper-external"]))
    for n in CASES:
        jobs.append((f"{n} PD", _pd(scen[n]), own[n]))
    variants = _variants()
    kicked = _kick_yaw(scen[VARIANT_BASE])
    jobs.append((KICK_LABEL, kicked, own[VARIANT_BASE]))
    for vid, _, fn, _ in variants:
        base = kicked if vid == "C9" else scen[VARIANT_BASE]
        jobs.append((f"{VARIANT_BASE} {vid}", fn(base), own[VARIANT_BASE]))

    vfn = {vid: fn for vid, _, fn, _ in variants}
    jobs.append(("asym-fold GPI", asym, own[VARIANT_BASE]))
    for vid in ASYM_IDS:
        jobs.append((f"asym-fold {vid}", vfn[vid](asym), own[VARIANT_BASE]))
    return jobs


def execute(
    jobs: list[tuple[str, Any, float]], common: float, progress: bool
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run ``jobs`` (:func:`plan_runs`), each for ``common`` s in the shared layout, then cut back.

    Returns the results by label and one row (label, status, simulated and wall time) per run.
    """
    from ..sim import simulate

    prog = _Progress(len(jobs), progress)
    results: dict[str, Any] = {}
    runs: list[dict[str, Any]] = []
    try:
        for label, sc, dur in jobs:
            prog.start(label)
            t0 = time.perf_counter()
            with warnings.catch_warnings():
                # the C1 variant builds the printed, unstable observer on purpose
                warnings.filterwarnings("ignore", message=".*unstable observer.*")
                res = simulate(canonical(sc, common))
            res = _truncate(res, dur)
            dt_run = time.perf_counter() - t0
            results[label] = res
            runs.append(
                {
                    "label": label,
                    "status": res.status.name,
                    "t_end_s": float(res.t[-1]) if len(res.t) else 0.0,
                    "seconds": round(dt_run, 2),
                }
            )
            prog.done(label, dt_run, res.status.name)
    finally:
        prog.close()
    return results, runs
