"""The README's quick start stays runnable and in step with CI."""

from __future__ import annotations

import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def quick_start_commands() -> list[str]:
    text = (ROOT / "README.md").read_text()
    match = re.search(r"^## Quick start\n(.*?)(?=^## )", text, re.S | re.M)
    assert match, "README.md has no '## Quick start' section"
    return [b.strip() for b in re.findall(r"^```bash\n(.*?)^```", match.group(1), re.S | re.M)]


def test_quick_start_has_exactly_two_bash_commands():
    blocks = quick_start_commands()
    assert len(blocks) == 2
    for block in blocks:
        assert "\n" not in block  # each block is one command line
        assert block.startswith("python3 -m venv .venv && . .venv/bin/activate && pip install")


def test_first_command_runs_the_main_job():
    first = quick_start_commands()[0]
    # the main job is the paper reproduction (issue 4), which needs the plotting and io extras
    assert first.endswith("&& morphquad reproduce --out reproduce-out")
    assert 'pip install ".[all]"' in first
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["morphquad"] == "morphquad.cli:main"


def test_test_command_is_verbatim_in_ci():
    second = quick_start_commands()[1]
    assert second.endswith("python -m pytest")
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert second in ci_lines


def test_ci_runs_the_slow_tests_too():
    # the README's command leaves out tests marked slow (pyproject addopts); CI must run them
    ci_lines = [line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()]
    assert "python -m pytest -m slow" in ci_lines
    opts = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["pytest"]["ini_options"]
    assert "-m 'not slow'" in opts["addopts"]
    assert any(m.startswith("slow:") for m in opts["markers"])
