"""``morphquad airframe``: mass properties, allocation matrix and authority of an airframe."""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError

__all__ = ["airframe_report", "check_arms_deg", "main", "print_airframe"]


def airframe_report(
    name_or_path: str = "default", arms_deg: Sequence[float] | None = None
) -> dict[str, Any]:
    """Mass properties, allocation matrix and authority for the X, H and given shapes.

    Hover uses the plant's gravity, :data:`morphquad.plant.GRAVITY` (m/s^2).

    Args:
        name_or_path: preset name or airframe TOML file.
        arms_deg: 4 arm angles (deg) of a shape to report besides X and H
            (:func:`check_arms_deg`).

    Returns a JSON-serialisable dict; ``morphquad airframe`` prints it.
    """
    import jax.numpy as jnp

    from ..airframe import effectiveness_matrix, load_airframe, mass_properties
    from ..allocation import hover_speeds, normalized_determinant
    from ..plant import GRAVITY

    af = load_airframe(name_or_path)
    shapes: dict[str, list[float]] = {"X": [45.0] * 4, "H": [0.0, 90.0, 0.0, 90.0]}
    if arms_deg is not None:
        shapes["given"] = check_arms_deg(af, arms_deg)
    path = Path(name_or_path)
    source = str(path.resolve()) if path.is_file() else f"built-in preset {str(name_or_path)!r}"
    out: dict[str, Any] = {"airframe": af.name, "source": source, "shapes": {}}
    for label, deg in shapes.items():
        theta = jnp.deg2rad(jnp.asarray(deg, dtype=float))
        mp = mass_properties(af, theta)
        m = effectiveness_matrix(af, theta)
        hover = hover_speeds(af, theta, gravity=GRAVITY)
        wmax2 = float(af.rotor_speed_max) ** 2
        # authority: largest |tau| on each axis with all rotors within [0, omega_max^2]
        # while holding hover thrust (linear program solved in closed form per axis via
        # the feasible interval along M^-1 e_k).
        minv = np.linalg.inv(np.asarray(m, dtype=float))
        base = minv @ np.array([float(mp.mass) * GRAVITY, 0, 0, 0])
        auth = []
        for k in (1, 2, 3):
            d = minv[:, k]
            lo, hi = -np.inf, np.inf
            for bi, di in zip(base, d, strict=True):
                if abs(di) < 1e-300:
                    continue
                a, b = (0 - bi) / di, (wmax2 - bi) / di
                lo, hi = max(lo, min(a, b)), min(hi, max(a, b))
            auth.append(float(min(abs(lo), abs(hi))))
        out["shapes"][label] = {
            "arm_angles_deg": deg,
            "mass_kg": float(mp.mass),
            "cog_m": np.asarray(mp.cog).tolist(),
            "inertia_kg_m2": np.asarray(mp.inertia).tolist(),
            "effectiveness_matrix": np.asarray(m).tolist(),
            "condition_number": float(np.linalg.cond(np.asarray(m))),
            "normalized_determinant": float(normalized_determinant(af, m)),
            "hover_rotor_speed_rad_s": np.asarray(hover).tolist(),
            "authority_at_hover_N_m": dict(zip(("roll", "pitch", "yaw"), auth, strict=True)),
        }
    return out


def check_arms_deg(af: Any, arms_deg: Sequence[float]) -> list[float]:
    """The four arm angles (deg) of ``--arms-deg``, checked against the airframe's limits.

    Raises:
        ConfigError: not 4 values, a NaN or infinite value, or an angle outside
            ``[arm_min, arm_max]`` of the airframe (the message names the limits).
    """
    vals = [float(a) for a in arms_deg]
    if len(vals) != 4:
        raise ConfigError(
            "--arms-deg",
            vals,
            "4 angles (deg), one per arm",
            f"--arms-deg needs 4 angles (deg), got {len(vals)}: e.g. --arms-deg 0 45 45 45",
        )
    bad = [v for v in vals if not np.isfinite(v)]
    if bad:
        raise ConfigError(
            "--arms-deg",
            vals,
            "4 finite angles (deg)",
            f"--arms-deg got {', '.join(map(str, bad))}; give numbers such as 0 45 45 45",
        )
    lo = np.broadcast_to(np.degrees(np.asarray(af.arm_min, float)), (4,))
    hi = np.broadcast_to(np.degrees(np.asarray(af.arm_max, float)), (4,))
    # a hair of tolerance: the limits are stored in rad, the angles typed in deg
    out = [i for i, v in enumerate(vals) if not lo[i] - 1e-9 <= v <= hi[i] + 1e-9]
    if out:
        arms = ", ".join(f"arm {i + 1} = {vals[i]:g}" for i in out)
        raise ConfigError(
            "--arms-deg",
            vals,
            f"angles within the airframe's arm limits [{lo.min():g}, {hi.max():g}] deg "
            f"(arm_min, arm_max of {af.name!r})",
            f"{arms} deg is outside; give angles between {lo.min():g} and {hi.max():g} deg",
        )
    return vals


def print_airframe(rep: dict[str, Any]) -> None:
    """Print an :func:`airframe_report` as text (``morphquad airframe`` without ``--json``)."""
    print(f"airframe: {rep['airframe']} (from {rep.get('source', 'a preset')})")
    for label, s in rep["shapes"].items():
        print(f"\n== {label} shape, arms {s['arm_angles_deg']} deg ==")
        print(
            f"mass {s['mass_kg']:.4f} kg   CoG [m] {np.array2string(np.array(s['cog_m']), precision=5)}"
        )
        print("inertia about CoG [kg m^2]:")
        print(np.array2string(np.array(s["inertia_kg_m2"]), precision=4, suppress_small=True))
        print("effectiveness matrix (rows f, tau_x, tau_y, tau_z per (rad/s)^2):")
        print(np.array2string(np.array(s["effectiveness_matrix"]), precision=3))
        print(
            f"condition number {s['condition_number']:.1f}, normalised det "
            f"{s['normalized_determinant']:.3f}"
        )
        hs = ", ".join(f"{v:.1f}" for v in s["hover_rotor_speed_rad_s"])
        print(f"hover rotor speeds [rad/s]: {hs}")
        a = s["authority_at_hover_N_m"]
        print(
            f"authority at hover [N m]: roll {a['roll']:.4f}  pitch {a['pitch']:.4f}  "
            f"yaw {a['yaw']:.4f}"
        )


def main(args: Any) -> int:
    """``morphquad airframe``: ``args.airframe``, ``args.arms_deg``, ``args.json``."""
    rep = airframe_report(args.airframe, args.arms_deg)
    if args.json:
        print(json.dumps(rep, indent=2))
    else:
        print_airframe(rep)
    return 0
