"""Your own vehicle, from a preset to a tuned and analysed design.

1. The vehicle: ``examples/my-vehicle.toml``, an airframe file made from the ``lagged`` preset
   (heavier body, longer arms, 3 in propellers, 20 ms rotor lag); the flight:
   ``examples/my-vehicle-hover.toml`` (position hold through an X -> H morph under the paper's
   pitch disturbance, with sensor noise), the paper's gains as the start design.
2. Analyse the start design over the morph envelope (disk margins, noise-to-control gain).
3. Tune ``kp``, ``kd`` and the observer bandwidth through the simulator over a Monte-Carlo set
   (mass, inertia, rotor lag, disturbance phase), the start's disk margin and noise-to-control
   gain kept as constraints: ``tune``'s default search explores the bounds (32 simulated
   designs), then refines the best two by projected gradient descent.
4. Analyse the tuned design, write it as a scenario file and read it back.

Run: ``python examples/tune_own_vehicle.py [--quick] [--out DIR]`` (``--quick``: 0.3 s flights,
2 + 2 runs, 4 explored designs, 2 iterations: a smoke test of the steps, not a tuned design).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import jax

HERE = Path(__file__).parent
SCENARIO = HERE / "my-vehicle-hover.toml"
PARAMS = ["controller.kp", "controller.kd", "controller.observer.bandwidth"]
VARY = {
    "airframe.body_mass": "scale_uniform:0.8,1.2",
    "airframe.body_inertia": "scale_uniform:0.8,1.2",
    "airframe.rotor_time_constant": "uniform:0.015,0.025",
    "disturbance.pitch.phase": "uniform:0,6.283185307179586",
}


def worst(analysis) -> str:
    dm = analysis.field("disk_margin").min()
    noise = analysis.field("noise_to_control").max()
    return f"least disk margin {dm:.3f}, largest noise-to-control gain {noise:.4g} 1/s^2"


def main(quick: bool = False, out: str | Path = "tune-out") -> dict[str, float]:
    jax.config.update("jax_enable_x64", True)
    import morphquad as mq
    from morphquad.analysis import analyze
    from morphquad.tuning import tune

    source = SCENARIO
    if quick:  # the same flight on 0.3 s (the disturbance ramping up, no morph yet)
        text = SCENARIO.read_text().replace("duration = 3.0", "duration = 0.3")
        source = Path(out) / "my-vehicle-hover-quick.toml"
        source.parent.mkdir(parents=True, exist_ok=True)
        source.write_text(
            text.replace(
                'airframe = "my-vehicle.toml"',
                f'airframe = "{(HERE / "my-vehicle.toml").resolve()}"',
            )
        )
    sc = mq.load_scenario(source)
    print(f"start design: {worst(analyze(sc))}")
    res = tune(
        source,
        PARAMS,
        vary=VARY,
        objective="cvar95",
        train=2 if quick else 8,
        test=2 if quick else 16,
        iterations=2 if quick else 20,
        explore=4 if quick else 32,
    )
    print(res.table())
    print(f"tuned design: {worst(analyze(res.scenario))}")
    path = res.write_scenario(Path(out) / "my-vehicle-hover-tuned.toml")
    back = mq.load_scenario(path)
    print(
        f"wrote {path}: kp {back.controller.kp:.4g}, kd {back.controller.kd:.4g}, "
        f"w0 {back.controller.observer.bandwidth:.4g}"
    )
    return {
        "p95_start": res.test_start["p95_att_err"],
        "p95_tuned": res.test_tuned["p95_att_err"],
        "kp": back.controller.kp,
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke test: short flights, 2 iterations")
    ap.add_argument("--out", default="tune-out", help="folder of the tuned scenario file")
    a = ap.parse_args()
    main(a.quick, a.out)
