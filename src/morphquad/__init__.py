"""morphquad: simulation, disturbance observers and ADRC for morphing quadrotors.

Importing morphquad enables JAX float64 (``jax_enable_x64``): the reference accuracy of the
library is float64; float32 is available by passing float32 arrays (see docs/decisions.md).
"""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

from .airframe import (  # noqa: E402
    Airframe,
    MassProperties,
    airframe_from_dict,
    inertia_rate,
    internal_angular_momentum,
    list_airframes,
    load_airframe,
    mass_properties,
    rotor_positions,
)
from .allocation import (  # noqa: E402
    AllocationResult,
    allocate,
    effectiveness_matrix,
    hover_speeds,
)
from .controllers import (  # noqa: E402
    AbstractChannelController,
    ADRCChannel,
    CascadeController,
    PDChannel,
)
from .errors import (  # noqa: E402
    AllocationError,
    ConfigError,
    ExitStatus,
    MorphquadError,
    ObserverDesignError,
)
from .montecarlo import BatchResult, scenario_for_run, simulate_batch  # noqa: E402
from .observers import (  # noqa: E402
    ESO,
    AbstractObserver,
    Estimate,
    GPIObserver,
    NonlinearESO,
)
from .plant import PlantInput, PlantOptions, PlantState, dynamics, rk4_step  # noqa: E402
from .results import SimResult, load_result  # noqa: E402
from .scenario import list_scenarios, load_scenario  # noqa: E402
from .sim import ControllerConfig, ObserverConfig, Scenario, simulate  # noqa: E402

__version__ = "0.1.0"

__all__ = [
    "ADRCChannel",
    "AbstractChannelController",
    "AbstractObserver",
    "Airframe",
    "AllocationError",
    "AllocationResult",
    "BatchResult",
    "CascadeController",
    "ConfigError",
    "ControllerConfig",
    "ESO",
    "Estimate",
    "ExitStatus",
    "GPIObserver",
    "MassProperties",
    "MorphquadError",
    "NonlinearESO",
    "ObserverConfig",
    "ObserverDesignError",
    "PDChannel",
    "PlantInput",
    "PlantOptions",
    "PlantState",
    "Scenario",
    "SimResult",
    "airframe_from_dict",
    "allocate",
    "dynamics",
    "effectiveness_matrix",
    "hover_speeds",
    "inertia_rate",
    "internal_angular_momentum",
    "list_airframes",
    "list_scenarios",
    "load_airframe",
    "load_result",
    "load_scenario",
    "mass_properties",
    "rk4_step",
    "rotor_positions",
    "scenario_for_run",
    "simulate",
    "simulate_batch",
]
