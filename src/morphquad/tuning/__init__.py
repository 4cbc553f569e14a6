"""Gain tuning through the batched, differentiable simulator (``morphquad tune``).

- :mod:`.params`: tunable paths (``controller.kp``, ``controller.kd[1]``,
  ``controller.observer.bandwidth``, ...), their bounds, and where they live in the model;
- :mod:`.objective`: the Monte-Carlo run sets, per-run metrics accumulated in the time loop,
  smooth risk measures (p95, CVaR95, mean);
- :mod:`.design`: loop figures over the morph envelope (:func:`morphquad.analysis.analyze`):
  the disk-margin and noise-to-control constraints;
- :mod:`.optimize`: :func:`tune` (a Halton exploration of the log-box, then projected Adam
  with backtracking from the best few points) and :class:`TuneResult`;
- :mod:`.write`: the tuned design as a scenario file.
"""

from __future__ import annotations

from .design import DesignFigures, design_figures
from .objective import OBJECTIVES, RunSet, TuneAccumulator, build_run_set, risk, run_metrics
from .optimize import (
    METHODS,
    WEIGHTS,
    SearchProblem,
    SearchRules,
    TuneResult,
    evaluate,
    halton,
    objective_and_gradient,
    search,
    tune,
)
from .params import TUNABLE, TuneParam, apply_params, design_scenario, observer_leaves, parse_params
from .write import dumps, tuned_table, write_scenario

__all__ = [
    "METHODS",
    "OBJECTIVES",
    "TUNABLE",
    "WEIGHTS",
    "DesignFigures",
    "RunSet",
    "SearchProblem",
    "SearchRules",
    "TuneAccumulator",
    "TuneParam",
    "TuneResult",
    "apply_params",
    "build_run_set",
    "design_figures",
    "design_scenario",
    "dumps",
    "evaluate",
    "halton",
    "objective_and_gradient",
    "observer_leaves",
    "parse_params",
    "risk",
    "run_metrics",
    "search",
    "tune",
    "tuned_table",
    "write_scenario",
]
