"""Monte-Carlo studies: many varied runs of one scenario in one compiled, vmapped call.

``simulate_batch(scenario, n_runs, vary=...)`` draws the varied parameters of every run, applies
them to the scenario's :class:`~morphquad.sim.SimModel` (stacked along a leading run axis) and
runs :func:`~morphquad.sim.run_model` under ``vmap``, chunk by chunk.

Reproducibility rules:

1. Run ``i`` of a study with seed ``s`` uses the seed ``run_seed(s, i)`` (a hash of both) for its
   parameter draws (``numpy.random.default_rng``) and as its noise key
   (``jax.random.PRNGKey``). Nothing else enters a run, so the chunk size, the number of runs,
   the worker that ran it and the chunk order do not change it.
2. :func:`scenario_for_run` returns run ``i`` as an ordinary :class:`~morphquad.sim.Scenario`
   (its ``seed`` set to the run's seed): ``morphquad.sim.simulate(scenario_for_run(...))`` reruns
   it alone.

Vary specifications map a parameter path to a distribution string:

=============================  ==================================================================
path                           what it changes
=============================  ==================================================================
``airframe.<field>``           the simulated vehicle (any numeric :class:`Airframe` field); the
                               controller keeps the nominal model (a robustness study). A
                               trailing ``[i]`` varies one element of a vector field.
``controller_airframe.<f>``    the controller's model of the vehicle.
``initial.<pos_w|vel_w|        initial state (SI units, rad), e.g. ``initial.pos_w[2]``.
euler|omega_b>``
``disturbance.<roll|pitch|     a field of a channel disturbance signal, e.g.
yaw>.<field>``                 ``disturbance.roll.amplitude``, ``.frequency_rad_s``, ``.phase``.
``force_torque.force[i].<f>``  external force/torque signal fields.
``morph.<field>``              morph schedule fields, e.g. ``morph.t0``, ``morph.t1``.
``noise.<field>``              sensor noise standard deviations (position, velocity, angle, rate).
``wind.<field>``               wind model fields, e.g. ``wind.mean_w[0]``.
``controller.observer.         attitude observer bandwidth (rad/s): the observer is redesigned
bandwidth``                    per run (GPI and ESO kinds).
``controller.position_         position observer bandwidth (``position = "adrc"``).
observer.bandwidth``
=============================  ==================================================================

Distributions: ``normal:MEAN,STD``, ``uniform:LO,HI``, ``choice:V1,V2,...`` (absolute values),
``scale_normal:STD`` (nominal times ``1 + STD z``) and ``scale_uniform:LO,HI`` (nominal times a
factor in ``[LO, HI]``). On a vector field each element is drawn independently; on a matrix
field (inertia) only the ``scale_*`` kinds are accepted and one factor scales the whole matrix.

Summary metrics (sample based, over the samples before the run ended):

- ``pos_rmse`` (m): RMS of ``|p - p_ref|``; ``pos_peak`` (m): its maximum;
- ``att_rmse`` (rad): RMS of ``|wrap(euler - attitude set point)|``;
- ``est_rms`` (rad/s^2): RMS of ``|f_hat - (f_true + d_ext)|`` over the three attitude channels
  (the observer estimates the whole lumped disturbance, external part included);
- ``sat_time`` (s): time with at least one rotor at a speed limit;
- ``status`` (:class:`~morphquad.errors.ExitStatus` code) and ``step_end``.

Layout of the package:

- :mod:`morphquad.montecarlo.vary`: vary specifications, distributions, per-run seeds and
  parameter draws, :func:`scenario_for_run`;
- :mod:`morphquad.montecarlo.batch`: the summary accumulator and metrics, batched execution
  (:func:`compute_chunk`, :func:`simulate_batch`), :class:`BatchResult` and summary statistics;
- :mod:`morphquad.montecarlo.study`: resumable studies on disk (:func:`run_study`, any executor:
  serial, or :func:`morphquad.distributed.dask_executor`) and reports; the figures are
  :func:`morphquad.plotting.plot_study`, the ``morphquad montecarlo`` command
  :mod:`morphquad.cli.montecarlo`.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from typing import Any

from ..sim import Scenario, check_log_memory
from . import batch as _batch
from .batch import (
    METRICS,
    BatchResult,
    compute_chunk,
    metrics_from_logs,
    summary_statistics,
)
from .batch import SummaryAccumulator as SummaryAccumulator
from .study import Executor as Executor
from .study import StudyInterrupted as StudyInterrupted
from .study import run_study
from .study import scenario_fingerprint as scenario_fingerprint
from .study import write_report as write_report
from .vary import (
    VarySpec,
    list_vary_paths,
    parse_vary,
    resolve_vary,
    run_seed,
    scenario_for_run,
    vary_registry,
)


@functools.wraps(_batch.simulate_batch)
def simulate_batch(
    scenario: Scenario,
    n_runs: int,
    *,
    seed: int = 0,
    vary: Mapping[str, str] | Sequence[str] | None = None,
    summary_only: bool = False,
    chunk_size: int | None = None,
    max_log_bytes: int | None = None,
    **kwargs: Any,
) -> BatchResult:
    # The boundary checks of the public entry point, before any compilation: a scenario object,
    # and full logs that fit in memory (see morphquad.sim.check_log_memory).
    """Check the scenario and the log memory, then run the batch (:func:`.batch.simulate_batch`).

    This docstring is replaced by that function's (``functools.wraps``).
    """
    if not isinstance(scenario, Scenario):
        raise TypeError(
            f"simulate_batch: scenario must be a morphquad.Scenario, got "
            f"{type(scenario).__name__} {scenario!r}; load it first: "
            "simulate_batch(morphquad.load_scenario(...), n_runs)"
        )
    if not summary_only and isinstance(n_runs, int) and n_runs > 0:
        check_log_memory(scenario, n_runs, max_log_bytes, what="simulate_batch")
    return _batch.simulate_batch(
        scenario,
        n_runs,
        seed=seed,
        vary=vary,
        summary_only=summary_only,
        chunk_size=chunk_size,
        **kwargs,
    )


__all__ = [
    "METRICS",
    "BatchResult",
    "VarySpec",
    "compute_chunk",
    "list_vary_paths",
    "metrics_from_logs",
    "parse_vary",
    "resolve_vary",
    "run_seed",
    "run_study",
    "scenario_for_run",
    "simulate_batch",
    "summary_statistics",
    "vary_registry",
]
