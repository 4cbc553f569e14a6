"""morphquad: simulation, disturbance observers and ADRC for morphing quadrotors."""

from __future__ import annotations

import jax

jax.config.update("jax_enable_x64", True)

__version__ = "0.1.0"
