"""``morphquad reproduce``: the command-line glue over :func:`morphquad.reproduce.reproduce`."""

from __future__ import annotations

from typing import Any

__all__ = ["main"]


def main(args: Any) -> int:
    """``morphquad reproduce``: ``args.out`` (folder), ``args.no_progress``, optional ``args.quick``."""
    from ..reproduce import reproduce

    rep = reproduce(
        args.out,
        progress=not getattr(args, "no_progress", False),
        quick=getattr(args, "quick", False),
    )
    print(f"wrote {len(rep.figures)} figure files, report.md and report.json to {rep.out_dir}")
    for c in rep.claims:
        print(f"- {c['id']}: {c['verdict']} ({c['measured']})")
    print(f"total {rep.total_seconds:.0f} s")
    return 0
