"""A first study: GPI-ADRC vs ESO-ADRC vs PD while hovering through a morph under a disturbance.

The arms go linearly from the X shape to the H shape (45 -> 0/90 deg) between 1 and 2 s while
8 sin(2t) rad/s^2 acts on roll and pitch (the paper's disturbance, on a shorter time line).

Run: ``python examples/first_study.py``.
"""

from __future__ import annotations

import numpy as np

from morphquad.disturbances import ChannelDisturbance, Sine
from morphquad.morphing import LinearRamp
from morphquad.sim import ControllerConfig, ObserverConfig, Scenario, simulate

CONTROLLERS = {
    "GPI (m=4)": ControllerConfig(),
    "ESO (m=1)": ControllerConfig(observer=ObserverConfig(kind="eso")),
    "PD": ControllerConfig(attitude="pd"),
}


def main(duration: float = 3.0) -> dict[str, dict[str, float]]:
    base = Scenario(
        name="first-study",
        duration=duration,
        morph=LinearRamp.from_deg([45.0] * 4, [0.0, 90.0, 0.0, 90.0], 1.0, 2.0),
        disturbance=ChannelDisturbance(roll=Sine(8.0, 2.0), pitch=Sine(8.0, 2.0)),
    )
    rows = {}
    for name, cfg in CONTROLLERS.items():
        r = simulate(base.replace(controller=cfg))
        err = r["pos_w"] - r["pos_ref"]
        att_err = r["euler"][:, :2] - r["attitude_sp"][:, :2]
        rows[name] = {
            "status": r.status.name,
            "max_horizontal_m": float(np.max(np.hypot(err[:, 0], err[:, 1]))),
            "rms_attitude_rad": float(np.sqrt(np.mean(att_err**2))),
            "max_rotor_rad_s": float(np.max(r["rotor_speed"])),
        }
    print(
        f"{'controller':12s} {'status':8s} {'max |p_h| m':>12s} {'rms att rad':>12s} {'max rotor':>10s}"
    )
    for name, row in rows.items():
        print(
            f"{name:12s} {row['status']:8s} {row['max_horizontal_m']:12.3e} "
            f"{row['rms_attitude_rad']:12.3e} {row['max_rotor_rad_s']:10.1f}"
        )
    return rows


if __name__ == "__main__":
    import jax

    jax.config.update("jax_enable_x64", True)  # float64, the reference accuracy: before any array
    main()
