"""``morphquad tune SCENARIO --params PATHS``: tune gains through the simulator, write the design.

The command runs :func:`morphquad.tuning.tune` (by default a global exploration of the bounds,
then projected Adam from the best points: ``--method``, ``--explore``, ``--starts``) on the
scenario with the given tunable paths
(comma-separated, e.g. ``controller.kp,controller.kd,controller.observer.bandwidth``), a training
set of ``--train`` runs and a held-out set of ``--test`` runs (``--vary`` distributions as in
``morphquad montecarlo``), prints the start and tuned values with the held-out figures, and
writes into ``--out``: ``NAME-tuned.toml`` (the design as a scenario file, when every path is
shared by the axes) and ``NAME-tune.json`` (everything, iteration history included). Exit 0, or
2 on bad input (the message names the parameter).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from ..results import json_safe

__all__ = ["add_parser", "main"]


def add_parser(sub: Any) -> None:
    """Register the ``tune`` subcommand on ``sub`` (an argparse subparsers action)."""
    t = sub.add_parser(
        "tune",
        help="tune controller gains and observer bandwidths by gradient descent through the "
        "batched simulator",
    )
    t.add_argument("scenario", help="scenario name or TOML file (the start design)")
    t.add_argument(
        "--params",
        required=True,
        metavar="PATHS",
        help="comma-separated tunable paths: controller.kp, controller.kd, "
        "controller.observer.bandwidth, controller.position_kp, controller.position_kd, "
        "controller.position_observer.bandwidth; [i] for one axis (0 roll, 1 pitch, 2 yaw)",
    )
    t.add_argument("--train", type=int, default=16, metavar="N", help="training runs")
    t.add_argument("--test", type=int, default=32, metavar="M", help="held-out runs")
    t.add_argument(
        "--objective",
        choices=("p95", "cvar95", "mean"),
        default="cvar95",
        help="risk measure of the per-run RMS attitude error over the training runs",
    )
    t.add_argument(
        "--iterations",
        type=int,
        default=30,
        metavar="K",
        help="Adam iterations in all (shared by the local starts)",
    )
    t.add_argument(
        "--method",
        choices=("global", "local"),
        default="global",
        help="global (default): explore the log-box, then refine the best few points; "
        "local: refine the start only",
    )
    t.add_argument(
        "--explore",
        type=int,
        default=32,
        metavar="N",
        help="feasible exploration points simulated (method global)",
    )
    t.add_argument(
        "--starts", type=int, default=2, metavar="S", help="local searches (method global)"
    )
    t.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="SPEC",
        help="a Monte-Carlo distribution as in morphquad montecarlo, e.g. "
        "'airframe.body_mass=scale_uniform:0.8,1.2' (repeat for more)",
    )
    t.add_argument("--seed", type=int, default=1, help="training seed (held-out: seed + 1)")
    t.add_argument(
        "--weight",
        action="append",
        default=[],
        metavar="NAME=W",
        help="penalty weight: saturation (rad per N m), effort (rad per N m) or noise (rad per "
        "unit of the start's noise-to-control gain)",
    )
    t.add_argument("--out", default="tune-out", help="output folder")
    t.add_argument("--json", action="store_true", help="print the result as JSON")


def _weights(items: list[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name.strip()] = float(value)
        except ValueError:
            sep = ""
        if not sep:
            raise ConfigError(
                "--weight", item, "NAME=W with a number W", "e.g. --weight saturation=0.1"
            ) from None
    return out


def main(args: Any) -> int:
    """Run ``morphquad tune``; see the module docstring."""
    from ..scenario import load_scenario
    from ..tuning import parse_params, tune

    sc = load_scenario(args.scenario)
    parse_params(sc, args.params)  # bad paths fail before any compilation
    weights = _weights(args.weight)
    res = tune(
        args.scenario,
        args.params,
        train=args.train,
        test=args.test,
        objective=args.objective,
        vary=args.vary or None,
        iterations=args.iterations,
        method=args.method,
        explore=args.explore,
        starts=args.starts,
        weights=weights,
        train_seed=args.seed,
        test_seed=args.seed + 1,
    )
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    written = []
    if all(len(p.axes) == 3 for p in res.params):
        written.append(res.write_scenario(out / f"{sc.name}-tuned.toml"))
    report = out / f"{sc.name}-tune.json"
    report.write_text(json.dumps(json_safe(res.as_dict()), indent=2) + "\n")
    written.append(report)
    if args.json:
        print(json.dumps(json_safe({**res.as_dict(), "written": [str(p) for p in written]})))
    else:
        print(res.table())
        print(
            f"held-out p95 attitude error: x{res.improvement:.3g} lower; {res.evaluations} "
            f"gradient and {res.forward_evaluations} forward evaluations, {res.seconds:.1f} s"
        )
        for p in written:
            print(f"wrote {p}")
    return 0
