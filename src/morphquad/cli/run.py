"""``morphquad list``, ``check`` and ``run``: the command-line glue over :mod:`morphquad.runner`."""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError, ExitStatus
from ..runner import EXIT_DIVERGED, EXIT_OK, check_text, list_text, run_scenario

__all__ = ["main"]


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
        result, _, report = run_scenario(
            args.scenario, out, bool(args.plot), bool(getattr(args, "overwrite", False))
        )
        print(report)
        return EXIT_OK if result.status is ExitStatus.SUCCESS else EXIT_DIVERGED
    raise ConfigError("command", args.command, "one of list, check, run")
