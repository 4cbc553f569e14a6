"""See it fly: a self-contained 3-D replay of one or more runs, in the browser (docs/replay.md).

- :func:`animate`: the runs (with their airframe and world) as a :class:`Replay`, written to
  ``.html`` (one self-contained page, no network at view time), ``.gif`` or ``.mp4``
  (matplotlib's writers); ``SimResult.animate`` calls it.
- :class:`Replay`: the payload and the page; shows itself in a notebook (``_repr_html_``).
- :mod:`.payload`: the log decimated to a frame rate (:func:`build_payload`, :data:`PRECISION`),
  :mod:`.html`: the page (:func:`write_html`, :func:`payload_from_html`), :mod:`.video`: GIF/MP4.

The library's frames are kept in the data (NED world, FRD body, SI units); the viewer draws in
a z-up frame ``(x, -y, -z)`` of NED (x north, y west, z up), so up is up on the screen.
"""

from __future__ import annotations

import html as _html
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ..errors import ConfigError
from .html import page, payload_from_html, write_html
from .payload import FIELDS, FORMAT, PRECISION, WALL_VIEW, build_payload
from .video import Camera, write_video

__all__ = [
    "FIELDS",
    "FORMAT",
    "PRECISION",
    "WALL_VIEW",
    "Camera",
    "Replay",
    "animate",
    "build_payload",
    "check_target",
    "page",
    "payload_from_html",
    "write_html",
    "write_video",
]


class Replay:
    """A replay of one or more runs: the payload, the page, and where it was written.

    Args:
        payload: :func:`build_payload`'s dict.
        path: the file it was written to (None: not written).
    """

    def __init__(self, payload: dict[str, Any], path: Path | None = None) -> None:
        self.payload = payload
        self.path = path

    @property
    def html(self) -> str:
        """The self-contained HTML page."""
        return page(self.payload)

    def save(self, path: str | Path, option: str = "path", **video: Any) -> Path:
        """Write to ``path``: ``.html``, ``.gif`` or ``.mp4`` (``video``: :func:`write_video`'s camera)."""
        path = Path(path)
        suffix = path.suffix.lower()
        if suffix in (".html", ".htm"):
            self.path = write_html(self.payload, path)
        elif suffix in (".gif", ".mp4"):
            self.path = write_video(self.payload, path, option=option, **video)
        else:
            raise ConfigError(
                option, str(path), "a file ending in .html, .gif or .mp4", "e.g. replay.html"
            )
        return self.path

    def _repr_html_(self) -> str:
        """The page in a sandboxed ``<iframe srcdoc>`` (Jupyter shows it inline)."""
        doc = _html.escape(self.html, quote=True)
        return (
            f'<iframe srcdoc="{doc}" style="width:100%;height:780px;border:0" '
            'sandbox="allow-scripts"></iframe>'
        )

    def __repr__(self) -> str:
        runs = ", ".join(r["label"] for r in self.payload["runs"])
        where = f", path={str(self.path)!r}" if self.path is not None else ""
        return f"Replay({runs}; {self.payload['runs'][0]['n']} frames at {self.payload['fps']:g} fps{where})"


def check_target(path: str | Path, option: str = "--animate") -> Path:
    """Refuse an animation file that cannot be written, before any run (the CLI's ``--animate``).

    Accepts ``.html``/``.htm`` anywhere writable, ``.gif`` where matplotlib is installed and
    ``.mp4`` where matplotlib's ffmpeg writer and the ``ffmpeg`` program are. An existing file
    is replaced (the option names it explicitly).

    Raises:
        ConfigError: another suffix, a missing writer, or a folder that cannot be written,
            naming ``option`` and the fix.
    """
    import importlib.util
    import shutil

    from ..config.validators import check_str

    path = Path(check_str(str(path), option))
    suffix = path.suffix.lower()
    if suffix not in (".html", ".htm", ".gif", ".mp4"):
        raise ConfigError(
            option, str(path), "a file ending in .html, .gif or .mp4", "e.g. --animate replay.html"
        )
    if suffix in (".gif", ".mp4") and importlib.util.find_spec("matplotlib") is None:
        raise ConfigError(
            option, str(path), f"matplotlib for {suffix}", "pip install 'morphquad[plot]', or write .html"
        )  # fmt: skip
    if suffix == ".mp4" and shutil.which("ffmpeg") is None:
        raise ConfigError(
            option, str(path), "an .mp4 writer: matplotlib's ffmpeg writer needs the ffmpeg program",
            "install ffmpeg (e.g. apt-get install ffmpeg) or write .gif or .html instead",
        )  # fmt: skip
    if path.is_dir():
        raise ConfigError(option, str(path), "a file name", "it is a folder; add a file name")
    parent = path.parent
    while not parent.exists() and parent.parent != parent:
        parent = parent.parent
    if not parent.is_dir() or not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(
            option, str(path), "a file in a folder this process can write",
            f"{parent} is not a writable folder; choose another path",
        )  # fmt: skip
    return path


def _geometry(scenario: Any, airframe: Any, world: Any, n: int) -> tuple[list[Any], Any]:
    """The airframe of each of ``n`` runs and the world, from the scenario(s) or as given."""
    if isinstance(scenario, str):
        raise ConfigError(
            "scenario", scenario, "a Scenario object (the one that was run)",
            f"pass scenario=morphquad.load_scenario({scenario!r})",
        )  # fmt: skip
    scs = list(scenario) if isinstance(scenario, list | tuple) else [scenario] * n
    if airframe is None:
        if scenario is None:
            raise ConfigError(
                "airframe", None, "the vehicle that flew the run (a result does not hold it)",
                "pass scenario=the Scenario that was run, or airframe=... (and world=...)",
            )  # fmt: skip
        airframe = [sc.airframe for sc in scs]
    if world is None and scenario is not None:
        world = getattr(scs[0], "world", None)
    return (list(airframe) if isinstance(airframe, list | tuple) else [airframe] * n), world


def animate(
    results: Any | Sequence[Any],
    path: str | Path | None = None,
    *,
    scenario: Any = None,
    airframe: Any = None,
    world: Any = None,
    labels: Sequence[str] | None = None,
    fps: float = 30.0,
    layout: str = "overlay",
    title: str = "",
    wall_view: float = WALL_VIEW,
    option: str = "path",
    **video: Any,
) -> Replay:
    """A replay of one or more runs; written to ``path`` when given.

    Args:
        results: a :class:`~morphquad.results.SimResult` or a sequence of them.
        path: ``.html`` (self-contained page), ``.gif`` or ``.mp4``; None: not written (show
            the returned :class:`Replay` in a notebook, or call :meth:`Replay.save`).
        scenario: the :class:`~morphquad.sim.Scenario` that was run (or one per run): its
            airframe and world are drawn.
        airframe: the airframe (or one per run), instead of the scenario's.
        world: the world, instead of the scenario's (None with no scenario: no obstacles).
        labels: a label per run.
        fps: frames per second of the replay.
        layout: ``"overlay"`` or ``"side"`` (several runs; switchable in the page).
        title: the page's title.
        wall_view: half size (m) of the drawn part of each wall around its opening.
        option: the option named in errors (``--animate`` on the command line).
        **video: camera of a ``.gif``/``.mp4`` (:func:`write_video`: az, el, dist, fov, size,
            follow).

    Returns:
        The :class:`Replay` (its ``path`` set when written).

    Raises:
        ConfigError: no airframe known (pass ``scenario=`` or ``airframe=``), a bad option, or
            an unsupported file type or missing video writer (with the fix).
    """
    n = len(results) if isinstance(results, list | tuple) else 1
    afs, world = _geometry(scenario, airframe, world, n)
    payload = build_payload(
        results, afs, world, labels=labels, fps=fps, layout=layout, title=title, wall_view=wall_view
    )
    rep = Replay(payload)
    if path is not None:
        rep.save(path, option=option, **video)
    return rep
