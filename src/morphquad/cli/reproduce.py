"""``morphquad reproduce``: the command-line glue over :func:`morphquad.reproduce.reproduce`.

``--animate FILE`` also writes the replay (docs/replay.md) of the key case,
:data:`ANIMATED_CASE` (Fig. 8: disturbances on roll and pitch, set-point changes and the morph),
flown again with GPI-ADRC and with the PD baseline, the two runs overlaid in one page.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["ANIMATED_CASE", "animate_key_case", "main"]

ANIMATED_CASE = "paper-case3"
"""The case ``--animate`` shows: GPI-ADRC and PD through the same morph and disturbances."""


def animate_key_case(path: str, quick: bool = False) -> Any:
    """Fly :data:`ANIMATED_CASE` with GPI-ADRC and with PD; write both into one replay.

    Args:
        path: ``.html``, ``.gif`` or ``.mp4``.
        quick: each run lasts ``QUICK_DURATION`` s (as ``reproduce --quick``).

    Returns:
        The written path.
    """
    from ..replay import animate
    from ..reproduce.runs import QUICK_DURATION, paper_scenario
    from ..sim import simulate

    sc, _ = paper_scenario(ANIMATED_CASE)
    if quick:
        sc = sc.replace(duration=min(sc.duration, QUICK_DURATION))
    pd = sc.replace(controller=dataclasses.replace(sc.controller, attitude="pd"))
    runs = [simulate(sc), simulate(pd)]
    labels = [f"{ANIMATED_CASE} GPI-ADRC", f"{ANIMATED_CASE} PD"]
    rep = animate(runs, path, scenario=[sc, pd], labels=labels, option="--animate")
    return rep.path


def main(args: Any) -> int:
    """``morphquad reproduce``: ``args.out`` (folder), ``args.no_progress``, optional ``args.quick``.

    With ``args.animate`` (a file) the key case's replay is written too (:func:`animate_key_case`).
    """
    from ..reproduce import reproduce

    animate = getattr(args, "animate", None)
    if animate is not None:
        from ..replay import check_target

        check_target(animate)  # before the runs
    rep = reproduce(
        args.out,
        progress=not getattr(args, "no_progress", False),
        quick=getattr(args, "quick", False),
    )
    print(f"wrote {len(rep.figures)} figure files, report.md and report.json to {rep.out_dir}")
    for c in rep.claims:
        print(f"- {c['id']}: {c['verdict']} ({c['measured']})")
    print(f"total {rep.total_seconds:.0f} s")
    if animate is not None:
        print(f"wrote {animate_key_case(animate, bool(getattr(args, 'quick', False)))}")
    return 0
