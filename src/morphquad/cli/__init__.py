"""Command line: a thin layer over the library (every command is also a function).

``main`` parses the arguments and hands each command to its module: :mod:`.airframe`
(``airframe``), :mod:`.run` (``list``, ``check``, ``run``), :mod:`.montecarlo` and
:mod:`.reproduce`. The command line computes in float64 (the reference accuracy): it turns on
``jax_enable_x64`` first thing, before any array is built; the library itself leaves JAX's
configuration to its user.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import warnings
from collections.abc import Sequence
from typing import Any

from ..errors import MorphquadError
from .airframe import airframe_report, check_arms_deg

__all__ = [
    "airframe_report",
    "build_parser",
    "check_arms_deg",
    "enable_compilation_cache",
    "enable_float64",
    "main",
]


_COMMANDS = {
    "airframe": "airframe",
    "list": "run",
    "check": "run",
    "run": "run",
    "reproduce": "reproduce",
    "montecarlo": "montecarlo",
    "gap": "gap",
    "analyze": "analyze",
    "gap-study": "gap_study",
    "tune": "tune",
}
"""The module of this package that runs each command (its ``main(args) -> int``)."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line ``morphquad: error: ...`` (exit 2)."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", argparse.ArgumentDefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> Any:
        print(f"morphquad: error: {message} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def _version() -> str:
    from .. import version

    return f"morphquad {version.__version__}"


def build_parser() -> argparse.ArgumentParser:
    """The ``morphquad`` argument parser (each subcommand's block belongs to its module)."""
    p = _Parser(prog="morphquad", description=(__doc__ or "").splitlines()[0])
    p.add_argument("--version", action="version", version=_version(), help="print the version")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    _add_airframe(sub)
    _add_list_check_run(sub)
    _add_reproduce(sub)
    _add_montecarlo(sub)
    _add_gap(sub)
    _add_analyze(sub)
    _add_gap_study(sub)
    _add_tune(sub)
    return p


def _add_airframe(sub: argparse._SubParsersAction[_Parser]) -> None:
    """The ``airframe`` subcommand (cli/airframe.py)."""
    a = sub.add_parser(
        "airframe", help="mass properties, allocation and propeller clearance of an airframe"
    )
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
    a.add_argument(
        "--strict",
        action="store_true",
        help="refuse (exit 2) an airframe whose propellers overlap each other, an arm or the "
        "body in a reachable shape (default: a warning)",
    )
    a.add_argument(
        "--plot",
        default=None,
        metavar="DIR",
        help="write the figures into DIR: airframe-shapes (X, H and the given shape, propeller "
        "discs at their real size) and airframe-overlap-map (smallest propeller clearance over "
        "two arm angles), PNG and SVG",
    )
    a.add_argument(
        "--grid",
        type=int,
        default=7,
        metavar="N",
        help="grid points per arm of the reachable-shape clearance check (N^4 shapes)",
    )


def _add_list_check_run(sub: argparse._SubParsersAction[_Parser]) -> None:
    """The ``list``, ``check`` and ``run`` subcommands (cli/run.py over runner.py)."""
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
    r.add_argument(
        "--animate",
        default=None,
        metavar="FILE",
        help="also write a 3-D replay: .html (one self-contained page, opens offline), .gif or "
        ".mp4 (matplotlib; .mp4 needs ffmpeg); docs/replay.md",
    )


def _add_reproduce(sub: argparse._SubParsersAction[_Parser]) -> None:
    """The ``reproduce`` subcommand (cli/reproduce.py)."""
    rp = sub.add_parser("reproduce", help="reproduce every result of the paper")
    rp.add_argument("--out", default="reproduce-out", help="output folder")
    rp.add_argument("--no-progress", action="store_true", help="no progress display")
    rp.add_argument(
        "--quick", action="store_true", help="shorter runs (8.5 s instead of 15 s), same figures"
    )
    rp.add_argument("--overwrite", action="store_true", help="replace an earlier report in --out")
    rp.add_argument(
        "--animate",
        default=None,
        metavar="FILE",
        help="also write the 3-D replay of the key case, paper-case3 flown with GPI-ADRC and "
        "with PD (overlaid): .html, .gif or .mp4; docs/replay.md",
    )


def _add_analyze(sub: argparse._SubParsersAction[_Parser]) -> None:
    """The ``analyze`` subcommand (cli/analyze.py)."""
    from .analyze import add_parser

    add_parser(sub)


def _add_tune(sub: argparse._SubParsersAction[_Parser]) -> None:
    """The ``tune`` subcommand (cli/tune.py)."""
    from .tune import add_parser

    add_parser(sub)


def _add_gap(sub: argparse._SubParsersAction[_Parser]) -> None:
    """The ``gap`` subcommand (cli/gap.py)."""
    g = sub.add_parser(
        "gap",
        help="plan, fly and judge a gap traversal (a scenario with [plan] and [[world.walls]])",
    )
    g.add_argument("scenario", help="scenario name (gap-slot, gap-window, ...) or TOML file")
    g.add_argument(
        "--out",
        default="morphquad-out",
        help="output folder: NAME.nc, NAME.csv, NAME-gap.json (plan and metrics), figures",
    )
    g.add_argument(
        "--plot",
        action="store_true",
        help="write NAME-gap.png/.svg: top and side views with the footprint at real size at "
        "the wall and at the closest approach, clearance and arm angles over time",
    )
    g.add_argument(
        "--overwrite", action="store_true", help="replace results of an earlier run in --out"
    )
    g.add_argument("--json", action="store_true", help="print the plan and metrics as JSON")
    g.add_argument(
        "--animate",
        default=None,
        metavar="FILE",
        help="also write a 3-D replay: .html (one self-contained page, opens offline), .gif or "
        ".mp4 (matplotlib; .mp4 needs ffmpeg); docs/replay.md",
    )


def _add_gap_study(sub: argparse._SubParsersAction[_Parser]) -> None:
    """The ``gap-study`` subcommand (cli/gap_study.py)."""
    g = sub.add_parser(
        "gap-study",
        help="success rate (95 %% Wilson interval) against opening width and disturbance level "
        "for PD, ESO-ADRC and GPI-ADRC over a Monte-Carlo set (docs/gap-study.md)",
    )
    g.add_argument(
        "--out",
        default="gap-study-out",
        help="output folder (default: %(default)s)",
    )
    g.add_argument("--airframe", default="default", help="preset name or TOML file")
    g.add_argument("--runs", type=int, default=None, help="runs per cell (default 50)")
    g.add_argument(
        "--widths",
        dest="widths_mm",
        nargs="+",
        type=float,
        default=None,
        metavar="MM",
        help="opening widths (mm) (default 260 280 300 320 340 360)",
    )
    g.add_argument(
        "--levels",
        nargs="+",
        type=float,
        default=None,
        metavar="RAD_S2",
        help="disturbance levels: amplitudes of the roll and pitch sines (rad/s^2) (default 0 2 8)",
    )
    g.add_argument(
        "--controllers", nargs="+", choices=("pd", "eso", "gpi"), default=None, help="(default all)"
    )
    g.add_argument(
        "--kind",
        choices=("vertical_slot", "horizontal_slot", "window"),
        default="vertical_slot",
        help="the opening",
    )
    g.add_argument(
        "--fixed-width",
        dest="fixed_width_mm",
        type=float,
        default=None,
        metavar="MM",
        help="width of the success-against-level panel (default: the middle flown width)",
    )
    g.add_argument("--seed", type=int, default=0, help="study seed (the same draws in every cell)")
    g.add_argument(
        "--quick",
        action="store_true",
        help="smoke run: widths 260 300 340 mm, levels 0 and 8 rad/s^2, 8 runs per cell",
    )
    g.add_argument("--no-progress", action="store_true", help="no line per finished cell")


def _add_montecarlo(sub: argparse._SubParsersAction[_Parser]) -> None:
    """The ``montecarlo`` subcommand (cli/montecarlo.py)."""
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
        "(auto: scalar from 2e7 drone-steps on the CPU back end, array on a GPU)",
    )
    mc.add_argument(
        "--animate",
        default=None,
        metavar="FILE",
        help="fly the worst runs again alone (failed first, then by position RMSE) and write "
        "their 3-D replay side by side: .html, .gif or .mp4; docs/replay.md",
    )
    mc.add_argument(
        "--animate-worst",
        type=int,
        default=3,
        metavar="K",
        help="how many of the worst runs --animate shows",
    )


def enable_float64() -> None:
    """Compute in float64 (``jax_enable_x64``), as every command does; call before building arrays."""
    import jax

    jax.config.update("jax_enable_x64", True)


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

    from ..errors import ConfigError
    from ..results import check_output_dir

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


def _show_warning(
    message: Warning | str,
    category: type[Warning],
    filename: str,
    lineno: int,
    file: Any = None,
    line: str | None = None,
) -> None:
    """Print a warning as ``morphquad: warning: ...`` on stderr (no source line)."""
    print(f"morphquad: warning: {message}", file=sys.stderr if file is None else file)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``morphquad`` command.

    Returns the exit status: 0 success, 2 an error (one line ``morphquad: error: ...`` on
    stderr), 3 a run that diverged, 130 interrupted (Ctrl-C).
    """
    enable_float64()
    try:
        args = build_parser().parse_args(argv)
    except SystemExit as stop:  # --help, --version, or a usage error already printed
        return int(stop.code or 0) if not isinstance(stop.code, str) else 2
    try:
        _check_outputs(args)
    except MorphquadError as exc:
        print(f"morphquad: error: {exc}", file=sys.stderr)
        return 2
    if args.command in ("run", "reproduce", "montecarlo", "airframe", "check", "gap", "tune"):
        enable_compilation_cache()
    try:
        with warnings.catch_warnings():
            # morphquad's warnings (e.g. overlapping propellers at load) as one clean line each
            # (the filters are left as they are: Python's default shows each one once)
            warnings.showwarning = _show_warning
            # each command's module is imported only when it runs (montecarlo, reproduce are heavy)
            module = importlib.import_module(f".{_COMMANDS[args.command]}", __name__)
            return int(module.main(args))
    except MorphquadError as exc:
        print(f"morphquad: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("morphquad: interrupted (Ctrl-C); nothing more was saved", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
