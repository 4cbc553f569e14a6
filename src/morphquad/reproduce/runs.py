"""The runs of ``morphquad reproduce``: scenarios, the shared compiled layout, the list of runs.

- the paper's scenarios (:func:`paper_scenario`: the shipped TOML files, the one source of truth;
  a missing or broken file raises :class:`~morphquad.errors.ConfigError` naming it) and the
  asymmetric case (:func:`asym_scenario`);
- the shared layout (:func:`canonical`): every run of one mode gets the same duration, the same
  ESO monitor and the same pytree layout, so that runs differing only in numbers share one
  compilation of :func:`morphquad.sim.simulate`; :func:`execute` cuts each result back to its
  scenario's own duration;
- the paper-literal options (corrections C1-C16 of ``docs/paper-notes.md``) (:func:`_variants`) and the list of labelled
  runs (:func:`plan_runs`), executed in order by :func:`execute`.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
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


def scenario_file(name: str, folder: str | Path | None = None) -> Path:
    """Path of the scenario file ``name`` (``<name>.toml``) in ``folder``.

    ``folder`` defaults to the shipped scenarios, ``src/morphquad/scenarios``: the one source of
    truth of the paper's scenarios.
    """
    if folder is None:
        from importlib import resources

        folder = str(resources.files("morphquad") / "scenarios")
    return Path(folder) / f"{name}.toml"


def paper_scenario(name: str, folder: str | Path | None = None) -> tuple[Any, dict[str, Any]]:
    """The paper scenario ``name`` from its file (:func:`scenario_file`) and the file's record.

    There is no fallback: a missing, unreadable or invalid file raises.

    Returns:
        ``(scenario, record)``; ``record`` has the file name (``file``), its SHA-256 (``sha256``,
        of the bytes that were parsed) and ``source`` = ``"file"``.

    Raises:
        ConfigError: the file is missing or invalid; the message names the file.
    """
    import hashlib
    import tomllib

    from ..errors import ConfigError, MorphquadError
    from ..scenario.build import scenario_from_dict

    path = scenario_file(name, folder)
    fix = "restore the file shipped with morphquad (or reinstall it)"
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ConfigError(
            "scenario file", str(path), f"the readable scenario file of {name!r}", fix, str(path)
        ) from exc
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(
            "file", str(path), "valid UTF-8 TOML", f"{exc}; {fix}", str(path)
        ) from exc
    try:
        sc = scenario_from_dict(data, source=str(path), base_dir=path.parent)
    except ConfigError:
        raise  # already names the file (source=path)
    except (MorphquadError, ValueError, TypeError, KeyError) as exc:
        raise ConfigError("scenario", name, f"a valid scenario ({exc})", fix, str(path)) from exc
    record = {
        "source": "file",
        "file": path.name,
        "sha256": hashlib.sha256(raw).hexdigest(),
        "duration_s": float(sc.duration),
        "dt_s": float(sc.dt),
        "seed": int(sc.seed),
    }
    return sc, record


def asym_scenario(base: Any) -> Any:
    """The asymmetric case of the paper-literal options, built from ``base`` (``paper-case3``).

    Only arm 1 folds, from 45 to 0 deg, linearly between 7 and 8 s (45 deg/s, the default servo's
    limit; arms 2-4 stay at 45 deg), so the CoG leaves the centre and Jxy becomes nonzero
    (``docs/paper-notes.md``, the checks of the geometry). The disturbances (8 sin(2t) on roll and pitch) stay; the set points are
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
# The variants (the paper options of docs/paper-notes.md)


def _ctrl(**kw: Any) -> Callable[[Any], Any]:
    """A scenario transform replacing fields of the controller configuration."""
    return lambda sc: sc.replace(controller=dataclasses.replace(sc.controller, **kw))


def _obs(**kw: Any) -> Callable[[Any], Any]:
    """A scenario transform replacing fields of the controller's observer configuration."""
    return lambda sc: sc.replace(
        controller=dataclasses.replace(
            sc.controller, observer=dataclasses.replace(sc.controller.observer, **kw)
        )
    )


def _af(**kw: Any) -> Callable[[Any], Any]:
    """A scenario transform changing the airframe's model options (``Airframe.with_options``)."""

    def f(sc: Any) -> Any:
        from ..airframe import load_airframe

        a = sc.airframe if sc.airframe is not None else load_airframe("default")
        return sc.replace(airframe=a.with_options(**kw))

    return f


def _plant(**kw: Any) -> Callable[[Any], Any]:
    """A scenario transform replacing fields of the plant options (``PlantOptions``)."""
    return lambda sc: sc.replace(plant=dataclasses.replace(sc.plant, **kw))


def _variants() -> list[tuple[str, str, Callable[[Any], Any], str]]:
    """(id, what changed, scenario transform, key metric) for each paper-literal option."""
    return [
        (
            "C1",
            "printed GPI gains 6w0, 15w0^2, 13w0^3, 15w0, 6w0, w0 (allow_unstable)",
            _obs(gains="paper", allow_unstable=True),
            "status",
        ),
        ("C9", "b = 1/Jyy on every channel (b_mode='paper')", _ctrl(b_mode="paper"), "yaw"),
        (
            "Euler",
            "forward-Euler observer discretisation instead of ZOH",
            _obs(discretization="euler"),
            "estimation",
        ),
        (
            "C13",
            "small-angle attitude mapping of the position loop",
            _ctrl(mapping="small_angle"),
            "position",
        ),
        (
            "C6",
            "diagonal-only inertia (inertia_model='diagonal')",
            _af(inertia_model="diagonal"),
            "position",
        ),
        (
            "C5",
            "arm inertia rotated by Rz(theta_i) (arm_rotation='paper')",
            _af(arm_rotation="paper"),
            "position",
        ),
        (
            "C11",
            "Eq. 12 allocation rows (allocation_rows='paper')",
            _ctrl(allocation_rows="paper"),
            "position",
        ),
        (
            "C12",
            "unbounded inverse Omega = M^-1 F (allocation='unbounded')",
            _ctrl(allocation="unbounded"),
            "position",
        ),
        (
            "C8",
            "no J' omega term in the plant (PlantOptions(inertia_rate=False))",
            _plant(inertia_rate=False),
            "estimation",
        ),
        (
            "C14",
            "e' from the observer x2_hat (rate_source='observer')",
            _ctrl(rate_source="observer"),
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


def load_paper_scenarios(
    folder: str | Path | None = None,
) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """The scenarios of :data:`PAPER_SCENARIOS` and each one's file record (:func:`paper_scenario`).

    Raises:
        ConfigError: a scenario file is missing or invalid (the message names the file).
    """
    loaded = {n: paper_scenario(n, folder) for n in PAPER_SCENARIOS}
    scen = {n: s for n, (s, _) in loaded.items()}
    records = {n: rec for n, (_, rec) in loaded.items()}
    return scen, records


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
