"""One self-contained HTML page from a replay payload: inline data, inline script, no network.

The page (``docs/replay.md``) holds the payload as JSON in ``<script type="application/json"
id="mq-data">`` and the viewer (``viewer.js`` of this package, Canvas 2D) inline; it loads
nothing at view time. :func:`payload_from_html` reads the payload back (for tests and tools).
"""

from __future__ import annotations

import html as _html
import json
import re
from importlib import resources
from pathlib import Path
from typing import Any

from ..errors import ConfigError

__all__ = ["page", "payload_from_html", "write_html"]

_TEMPLATE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<meta name="generator" content="morphquad @VERSION@">
<title>@TITLE@</title>
<style>
body{font:13px sans-serif;margin:8px;background:#fafafa;color:#222}
#mq-view{display:block;background:#f4f5f7;touch-action:none;cursor:grab}
#mq-controls{display:flex;gap:10px;align-items:center;flex-wrap:wrap;margin:6px 0}
#mq-time{flex:1;min-width:200px}
#mq-plots{display:flex;gap:4px}
.mq-plot{border:1px solid #ddd;cursor:crosshair}
#mq-info{margin-top:4px;color:#444;font-size:12px}
</style></head><body>
<canvas id="mq-view" width="800" height="500"></canvas>
<div id="mq-controls">
<button id="mq-play">play</button>
<input id="mq-time" type="range" min="0" max="1" step="0.001" value="0">
<span id="mq-tlabel"></span>
<label>speed <select id="mq-speed"><option>0.1</option><option>0.25</option><option>0.5</option>
<option selected>1</option><option>2</option><option>4</option></select></label>
<label>view <select id="mq-viewsel"><option value="">free</option><option value="chase">chase</option>
<option value="top">top</option><option value="side">side</option><option value="front">front</option>
<option value="iso">iso</option></select></label>
<label><input id="mq-follow" type="checkbox"> follow</label>
<label>runs <select id="mq-layout"><option value="overlay">overlaid</option>
<option value="side">side by side</option></select></label>
<label>f channel <select id="mq-channel"><option value="0">roll</option><option value="1">pitch</option>
<option value="2">yaw</option></select></label>
</div>
<div id="mq-plots"></div>
<div id="mq-info"></div>
<pre id="mq-status" hidden></pre>
<script type="application/json" id="mq-data">@DATA@</script>
<script>
@SCRIPT@
</script>
</body></html>
"""

_DATA_RE = re.compile(r'<script type="application/json" id="mq-data">(.*?)</script>', re.S)


def _script() -> str:
    """The viewer's code, its indentation and comment lines dropped (about a third smaller)."""
    text = resources.files(__package__).joinpath("viewer.js").read_text(encoding="utf-8")
    lines = (line.strip() for line in text.splitlines())
    return "\n".join(line for line in lines if line and not line.startswith("//"))


def page(payload: dict[str, Any]) -> str:
    r"""The HTML page of a payload (:func:`~morphquad.replay.payload.build_payload`).

    The JSON is written compactly with ``</`` escaped as ``<\\/`` so that no value can close the
    data's ``<script>`` element.
    """
    from ..version import __version__

    data = json.dumps(payload, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    return (
        _TEMPLATE.replace("@VERSION@", __version__)
        .replace("@TITLE@", _html.escape(str(payload.get("title", "morphquad replay"))))
        .replace("@SCRIPT@", _script())
        .replace("@DATA@", data)
    )


def write_html(payload: dict[str, Any], path: str | Path) -> Path:
    """Write the page of ``payload`` to ``path`` (``.html``); returns the path."""
    path = Path(path)
    if path.suffix.lower() not in (".html", ".htm"):
        raise ConfigError("path", str(path), "a file name ending in .html", "e.g. replay.html")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(page(payload), encoding="utf-8")
    return path


def payload_from_html(text_or_path: str | Path) -> dict[str, Any]:
    """The payload embedded in a replay page (the page's text or its file).

    Raises:
        ConfigError: the text holds no replay payload.
    """
    text = str(text_or_path)
    if "<html" not in text[:200]:
        text = Path(text_or_path).read_text(encoding="utf-8")
    m = _DATA_RE.search(text)
    if m is None:
        raise ConfigError(
            "page", text[:60], "a page written by morphquad's replay", "write it with animate()"
        )
    payload: dict[str, Any] = json.loads(m.group(1))
    return payload
