"""One configuration layer: the configuration dataclasses and one set of validators.

- :mod:`morphquad.config.validators`: one validator (:class:`~morphquad.config.validators.Rule`)
  per quantity, written with numpy so that the same rule checks a constructor's argument, a TOML
  value and a batch of Monte-Carlo draws (one validity flag per run);
- :mod:`morphquad.config.scenario`: :class:`ObserverConfig`, :class:`ControllerConfig`,
  :class:`InitialConditions`, :class:`SensorNoise`, :class:`DivergenceLimits` and
  :class:`Scenario`, each validated at construction (also re-exported by :mod:`morphquad.sim`).

The dataclasses are loaded on first access: the airframe module imports the validators while
the package itself is still being imported, so this ``__init__`` imports nothing heavy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from . import validators as validators

if TYPE_CHECKING:
    from .scenario import (
        ControllerConfig,
        DivergenceLimits,
        InitialConditions,
        ObserverConfig,
        Scenario,
        SensorNoise,
    )

__all__ = [
    "ControllerConfig",
    "DivergenceLimits",
    "InitialConditions",
    "ObserverConfig",
    "Scenario",
    "SensorNoise",
    "validators",
]

_LAZY = {
    "ControllerConfig",
    "DivergenceLimits",
    "InitialConditions",
    "ObserverConfig",
    "Scenario",
    "SensorNoise",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        from . import scenario

        return getattr(scenario, name)
    raise AttributeError(f"module 'morphquad.config' has no attribute {name!r}")
