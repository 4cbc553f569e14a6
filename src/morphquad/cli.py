"""Command line: a thin layer over the library (every command is also a function)."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from typing import Any

import numpy as np

from .errors import MorphquadError


def airframe_report(name_or_path: str = "default", arms_deg: Sequence[float] | None = None) -> dict:
    """Mass properties, allocation matrix and authority for the X, H and given shapes.

    Returns a JSON-serialisable dict; ``morphquad airframe`` prints it.
    """
    from pathlib import Path

    import jax.numpy as jnp

    from .airframe import load_airframe, mass_properties
    from .allocation import effectiveness_matrix, hover_speeds, normalized_determinant

    af = load_airframe(name_or_path)
    shapes: dict[str, list[float]] = {"X": [45.0] * 4, "H": [0.0, 90.0, 0.0, 90.0]}
    if arms_deg is not None:
        shapes["given"] = check_arms_deg(af, arms_deg)
    path = Path(name_or_path)
    source = str(path.resolve()) if path.is_file() else f"built-in preset {str(name_or_path)!r}"
    out: dict[str, Any] = {"airframe": af.name, "source": source, "shapes": {}}
    for label, deg in shapes.items():
        theta = jnp.deg2rad(jnp.asarray(deg))
        mp = mass_properties(af, theta)
        m = effectiveness_matrix(af, theta)
        hover = hover_speeds(af, theta)
        wmax2 = float(af.rotor_speed_max) ** 2
        # authority: largest |tau| on each axis with all rotors within [0, omega_max^2]
        # while holding hover thrust (linear program solved in closed form per axis via
        # the feasible interval along M^-1 e_k).
        minv = np.linalg.inv(np.asarray(m))
        base = minv @ np.array([float(mp.mass) * 9.81, 0, 0, 0])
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
    from .errors import ConfigError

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


def _print_airframe(rep: dict) -> None:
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


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line ``morphquad: error: ...`` (exit 2)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", argparse.ArgumentDefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> Any:  # type: ignore[override]
        print(f"morphquad: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def _version() -> str:
    from . import __version__

    return f"morphquad {__version__}"


def build_parser() -> argparse.ArgumentParser:
    """The ``morphquad`` argument parser (each subcommand's block belongs to its module)."""
    p = _Parser(prog="morphquad", description=__doc__)
    p.add_argument("--version", action="version", version=_version(), help="print the version")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # -- airframe (airframe/)
    a = sub.add_parser("airframe", help="mass properties and allocation of an airframe")
    a.add_argument("airframe", nargs="?", default="default", help="preset name or TOML file")
    a.add_argument(
        "--arms-deg",
        nargs="*",
        type=float,
        default=None,
        metavar="DEG",
        help="4 arm angles (deg) of a shape to report besides X and H, within the airframe's "
        "arm limits, e.g. --arms-deg 0 45 45 45",
    )
    a.add_argument("--json", action="store_true", help="machine-readable output")
    # -- list / check / run (scenario/, runner.py)
    sub.add_parser("list", help="built-in airframes and scenarios")
    c = sub.add_parser("check", help="validate a scenario file without running it")
    c.add_argument("scenario", help="scenario name or TOML file")
    r = sub.add_parser("run", help="simulate a scenario, print metrics, save results")
    r.add_argument("scenario", help="scenario name or TOML file")
    r.add_argument(
        "--out",
        default="morphquad-out",
        help="output folder; the results are named after the scenario file (or the built-in "
        "name): NAME.nc, NAME.csv, figures",
    )
    r.add_argument("--plot", action="store_true", help="write figures (PNG and SVG)")
    r.add_argument(
        "--overwrite", action="store_true", help="replace results of an earlier run in --out"
    )
    # -- reproduce (reproduce/)
    rp = sub.add_parser("reproduce", help="reproduce every result of the paper")
    rp.add_argument("--out", default="reproduce-out", help="output folder")
    rp.add_argument("--no-progress", action="store_true", help="no progress display")
    rp.add_argument(
        "--quick", action="store_true", help="shorter runs (8.5 s instead of 15 s), same figures"
    )
    rp.add_argument("--overwrite", action="store_true", help="replace an earlier report in --out")
    # -- montecarlo (montecarlo/)
    mc = sub.add_parser("montecarlo", help="Monte-Carlo study of a scenario")
    mc.add_argument("scenario", help="scenario name or TOML file")
    mc.add_argument("--runs", type=int, default=100, help="number of runs")
    mc.add_argument(
        "--vary",
        action="append",
        default=[],
        metavar="SPEC",
        help="a parameter distribution, e.g. 'airframe.body_mass=normal:0.3,0.03' "
        "(--list-paths lists the paths; a run whose draw fails a validator is INVALID_PARAMETERS)",
    )
    mc.add_argument(
        "--list-paths", action="store_true", help="list the paths --vary accepts, then exit"
    )
    mc.add_argument("--seed", type=int, default=0, help="study seed (run i uses a hash of both)")
    mc.add_argument(
        "--chunk", type=int, default=None, help="runs per chunk (None: min(runs, 1024))"
    )
    mc.add_argument(
        "--out",
        default="montecarlo-out",
        help="output folder (resumable: rerun the same command to continue)",
    )
    mc.add_argument(
        "--overwrite",
        action="store_true",
        help="recompute when --out holds another study (or this one)",
    )
    mc.add_argument("--workers", type=int, default=None, help="local Dask cluster of N processes")
    mc.add_argument(
        "--scheduler",
        default=None,
        help="address of a running Dask scheduler, PROTOCOL://HOST:PORT (e.g. tcp://10.0.0.5:8786)",
    )
    mc.add_argument("--no-progress", action="store_true", help="no progress display")
    mc.add_argument(
        "--layout",
        choices=("auto", "scalar", "array"),
        default="auto",
        help="compiled layout of the batch: scalar is faster per step, slower to compile "
        "(auto: scalar from 2e7 drone-steps)",
    )
    return p


def enable_compilation_cache() -> str | None:
    """Turn on JAX's persistent compilation cache for the command line.

    A closed-loop model takes seconds to compile; with the cache a second ``morphquad run`` (or
    ``reproduce``) of the same model structure loads the compiled code instead. The folder is
    ``$MORPHQUAD_CACHE_DIR`` or ``~/.cache/morphquad/jax``; ``MORPHQUAD_CACHE_DIR=off`` disables
    it. Returns the folder in use (None when disabled).
    """
    import os
    from pathlib import Path

    import jax

    folder = os.environ.get(
        "MORPHQUAD_CACHE_DIR", str(Path.home() / ".cache" / "morphquad" / "jax")
    )
    if folder.lower() in ("off", "none", "0", ""):
        return None
    try:
        Path(folder).mkdir(parents=True, exist_ok=True)
    except OSError:
        return None  # read-only home: run without the cache
    jax.config.update("jax_compilation_cache_dir", folder)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1.0)
    return folder


def _check_outputs(args: Any) -> None:
    """Refuse an unusable ``--out`` (and an earlier report without ``--overwrite``) up front."""
    from pathlib import Path

    from .errors import ConfigError
    from .results import check_output_dir

    if args.command not in ("run", "reproduce", "montecarlo") or getattr(args, "list_paths", False):
        return
    out = check_output_dir(args.out)
    if args.command == "reproduce" and not args.overwrite:
        earlier = [p for p in ("report.json", "report.md") if (Path(out) / p).exists()]
        if earlier:
            raise ConfigError(
                "--out",
                str(out),
                "a folder without an earlier report",
                f"it holds {', '.join(earlier)} of an earlier reproduce; add --overwrite to "
                "replace it, or choose another --out",
            )


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``morphquad`` command.

    Returns the exit status: 0 success, 2 an error (one line ``morphquad: error: ...`` on
    stderr), 3 a run that diverged, 130 interrupted (Ctrl-C).
    """
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # --help, --version, or a usage error already printed
        return int(stop.code or 0) if not isinstance(stop.code, str) else 2
    try:
        _check_outputs(args)
    except MorphquadError as exc:
        print(f"morphquad: error: {exc}", file=sys.stderr)
        return 2
    if args.command in ("run", "reproduce", "montecarlo"):
        enable_compilation_cache()
    try:
        if args.command == "airframe":
            rep = airframe_report(args.airframe, args.arms_deg)
            if args.json:
                print(json.dumps(rep, indent=2))
            else:
                _print_airframe(rep)
            return 0
        if args.command in ("list", "check", "run"):
            from .runner import main as runner_main

            return int(runner_main(args))
        if args.command == "reproduce":
            from .reproduce import main as reproduce_main

            return int(reproduce_main(args))
        if args.command == "montecarlo":
            if args.list_paths:
                from .montecarlo import list_vary_paths
                from .scenario import load_scenario

                print("\n".join(list_vary_paths(load_scenario(args.scenario))))
                return 0
            from .montecarlo import main as montecarlo_main

            return int(montecarlo_main(args))
    except MorphquadError as exc:
        print(f"morphquad: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("morphquad: interrupted (Ctrl-C); nothing more was saved", file=sys.stderr)
        return 130
    return 1


if __name__ == "__main__":
    sys.exit(main())
