"""``morphquad list``, ``check`` and ``run``: the command-line glue over :mod:`morphquad.runner`."""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError, ExitStatus
from ..runner import EXIT_DIVERGED, EXIT_OK, check_text, list_text, run_scenario

__all__ = ["main", "write_animation"]


def write_animation(result: Any, scenario: Any, path: str) -> Any:
    """The run's replay (``--animate PATH``: ``.html``, ``.gif`` or ``.mp4``, docs/replay.md).

    Args:
        result: the run's :class:`~morphquad.results.SimResult`.
        scenario: the scenario that was run (its name, its file or the Scenario): its
            airframe and world are drawn.
        path: the file to write.

    Returns:
        The written path.
    """
    if isinstance(scenario, str):
        import warnings

        from ..errors import ClearanceWarning
        from ..scenario import load_scenario

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ClearanceWarning)  # shown when the run loaded it
            scenario = load_scenario(scenario)
    return result.animate(path, scenario=scenario, option="--animate").path


def main(args: Any) -> int:
    """Run the ``list``, ``check`` or ``run`` command from an ``argparse`` namespace.

    Returns 0, or 3 for a run that diverged or produced NaN (its data is still saved).
    """
    if args.command == "list":
        print(list_text())
        return EXIT_OK
    if args.command == "check":
        print(check_text(args.scenario))
        return EXIT_OK
    if args.command == "run":
        out = args.out if args.out is not None else "morphquad-out"
        animate = getattr(args, "animate", None)
        if animate is not None:
            from ..replay import check_target

            check_target(animate)  # before the run
        result, _, report = run_scenario(
            args.scenario, out, bool(args.plot), bool(getattr(args, "overwrite", False))
        )
        print(report)
        if animate is not None:
            print(f"wrote {write_animation(result, args.scenario, animate)}")
        return EXIT_OK if result.status is ExitStatus.SUCCESS else EXIT_DIVERGED
    raise ConfigError("command", args.command, "one of list, check, run")
