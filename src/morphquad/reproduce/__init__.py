"""``morphquad reproduce``: every simulation of He et al. 2023, its figures, and a verdict per claim.

:func:`reproduce` runs the paper's scenarios (``paper-morph``, ``paper-internal``,
``paper-external``, ``paper-case1..3``, read from the shipped files
``src/morphquad/scenarios/paper-*.toml``, the one source of truth: a missing or broken file raises
:class:`~morphquad.errors.ConfigError` naming it), a sensor-noise run, the PD baselines, one run
per paper-literal option (the corrections of ``docs/paper-notes.md``), the
options that the symmetric paper morph cannot show (:data:`ASYM_IDS`) again on an asymmetric case
(:func:`asym_scenario`: one arm folds, rotors saturate), and writes into the output folder:

- ``fig2-shapes``, ``fig3-arm-angles``, ``fig4-internal``, ``fig5-external``, ``fig6-case1``,
  ``fig7-case2``, ``fig8-case3`` (PNG and SVG), laid out like the paper's figures;
- ``report.md`` and ``report.json``: measured metrics side by side, a verdict per claim, and the
  configuration they were made with (morphquad and JAX versions, float precision, quick or full,
  durations, dt, seeds, the scenario files and their SHA-256).

Every run of one mode is given the same duration, the same ESO monitor and the same pytree layout
(disturbance signals, morph schedule and set points are padded into one canonical form that
evaluates to exactly the same values), so that runs differing only in numbers share one
compilation of :func:`morphquad.sim.simulate`; the results are cut back to each scenario's own
duration before any metric is computed.

Layout of the package:

- :mod:`morphquad.reproduce.runs`: the scenarios (the shipped files, the asymmetric case), the shared layout (:func:`canonical`), the paper-literal options, the list of
  runs (:func:`~morphquad.reproduce.runs.plan_runs`) and their execution;
- :mod:`morphquad.reproduce.analysis`: metrics of single runs (estimation at consistent times,
  the internal part's lag, disturbance steps, position, attitude, the C9 yaw growth before
  saturation, the asymmetric case);
- :mod:`morphquad.reproduce.verdicts`: the tables per figure and per option, a verdict per claim
  (:data:`CLAIMS`) and one sentence per option on the asymmetric case;
- :mod:`morphquad.reproduce.report`: :class:`Report`, the figures (drawn by
  :mod:`morphquad.plotting`), ``report.md`` / ``report.json`` and :func:`reproduce`;
- the ``morphquad reproduce`` command is :mod:`morphquad.cli.reproduce`.
"""

from __future__ import annotations

from .analysis import FLAT_AFTER as FLAT_AFTER
from .analysis import OSC_LIMIT as OSC_LIMIT
from .analysis import OSC_RATIO as OSC_RATIO
from .analysis import SETTLE_AFTER as SETTLE_AFTER
from .analysis import SETTLE_BAND as SETTLE_BAND
from .analysis import T_FROM as T_FROM
from .analysis import THIN_MARGIN as THIN_MARGIN
from .analysis import estimation_metrics as estimation_metrics
from .analysis import internal_lag_metrics as internal_lag_metrics
from .analysis import linear_yaw_growth as linear_yaw_growth
from .analysis import position_metrics as position_metrics
from .analysis import step_metrics as step_metrics
from .analysis import true_disturbance as true_disturbance
from .analysis import yaw_growth_fit as yaw_growth_fit
from .report import Report, reproduce
from .report import render_markdown as render_markdown
from .runs import ASYM_IDS as ASYM_IDS
from .runs import ASYM_YAW_STEP_DEG as ASYM_YAW_STEP_DEG
from .runs import NOISE_STD as NOISE_STD
from .runs import QUICK_DURATION as QUICK_DURATION
from .runs import YAW_KICK_DEG as YAW_KICK_DEG
from .runs import asym_scenario as asym_scenario
from .runs import canonical as canonical
from .runs import load_paper_scenarios as load_paper_scenarios
from .runs import paper_scenario as paper_scenario
from .runs import scenario_file as scenario_file
from .verdicts import CHANGE_TOL as CHANGE_TOL
from .verdicts import CLAIMS

__all__ = ["CLAIMS", "Report", "reproduce"]
