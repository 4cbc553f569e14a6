"""Every Python block and shell command of README.md and docs/*.md runs as written.

The rule (also in docs/decisions.md, "Documentation that runs"):

1. What runs. Fenced blocks tagged ``python``, ``bash``, ``sh`` or ``console``. In ``bash``/``sh``
   blocks every line that is not blank or a comment is one command (a trailing ``\\`` joins
   lines). In ``console`` blocks a line ``$ command`` is a command and the lines up to the next
   ``$`` are its expected output: that text (whitespace collapsed) must appear in what the command
   prints. Other blocks (``toml``, untagged equations) are not code. A Markdown file is one
   session, run in document order in its own temporary directory, which holds a copy of the
   repository's ``src/`` and ``examples/`` (the docs speak from the repository root): Python
   blocks run one after the other in one fresh interpreter and namespace (later blocks use the
   names of earlier ones, as in a notebook; warnings are errors, as in the suite), and shell
   commands run with ``bash -c`` there, with the virtual environment's ``bin`` first on
   ``PATH`` and ``MORPHQUAD_CACHE_DIR=off``.
2. Exit status. A command must exit with 0; a ``console`` command may fail only when the output
   it shows is an error (contains ``error:``), and then it must fail.
3. Installs are checked, not run. In a command made of ``&&``-joined parts, the leading parts
   ``python3 -m venv .venv``, ``. .venv/bin/activate`` and ``pip install ...`` are the install;
   it must be exactly the install of one of the README's quick-start commands (which
   tests/test_readme.py ties to the package and to CI), and the parts after it run as written.
   ``python -m pytest`` after an install is the test suite itself: it is not run from inside the
   suite (test_readme.py checks it is CI's command).
4. Fast and slow. A step is slow (pytest marker ``slow``) when it compiles much: a shell command
   running ``morphquad airframe``, ``run``, ``montecarlo`` or ``reproduce`` (each a fresh process
   that compiles JAX programs: 5 to 15 s of CPU for ``airframe``, up to many minutes for
   ``reproduce``), unless the output it shows is an error (it stops while reading its input), or
   a Python block calling ``simulate_batch``, ``run_study`` or ``reproduce``. A Python block
   after a slow one in the same file is slow too (it may use its names). So ``morphquad list``,
   ``check``, the error examples and the Python blocks, a single ``simulate`` included (one
   interpreter per file), are fast. The fast test of a file runs its steps in order without the
   slow ones; the slow test runs every step in order.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
VENV_BIN = Path(sys.executable).parent
FENCE = re.compile(r"^```([\w-]*)[^\n]*\n(.*?)^```[ \t]*$", re.S | re.M)
SHELL = {"bash", "sh", "console"}
SLOW_SHELL = re.compile(
    r"\bmorphquad\s+(airframe|run|montecarlo|reproduce|gap|gap-study|analyze|tune)\b"
)
SLOW_PYTHON = re.compile(r"\b(simulate_batch|run_study|reproduce|gap_study|tune)\(")
INSTALL_PART = re.compile(r"python3 -m venv \.venv|\. \.venv/bin/activate|pip install .*")
TIMEOUT_FAST, TIMEOUT_SLOW = 300, 7200  # s


@dataclass(frozen=True)
class Step:
    """One Python block or one shell command of a document."""

    doc: str  # file name relative to the repository root
    line: int  # line of the block (Python) or the command (shell) in the file, 1-based
    kind: str  # "python" or "shell"
    code: str  # the block, or the command after the checked install parts
    expected: str | None  # console output shown after the command, whitespace collapsed
    slow: bool
    install: str | None = None  # the install parts of the command, checked against the README

    def where(self) -> str:
        return f"{self.doc}:{self.line}"


def _collapse(text: str) -> str:
    return " ".join(text.split())


def _split_install(command: str) -> tuple[str | None, str]:
    """(install parts or None, the rest) of a ``&&``-joined command."""
    parts = [p.strip() for p in command.split("&&")]
    n = 0
    while n < len(parts) and INSTALL_PART.fullmatch(parts[n]):
        n += 1
    if n == 0 or not any(p.startswith("pip install") for p in parts[:n]):
        return None, command
    return " && ".join(parts[:n]), " && ".join(parts[n:])


def _shell_commands(body: str, lang: str) -> list[tuple[int, str, str | None]]:
    """(line offset in the block, command, expected output) of a shell block."""
    out: list[tuple[int, str, str | None]] = []
    lines = body.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].rstrip()
        start = i
        i += 1
        if lang == "console":
            if not line.startswith("$ "):
                continue
            command = line[2:]
            shown: list[str] = []
            while i < len(lines) and not lines[i].startswith("$ "):
                shown.append(lines[i])
                i += 1
            out.append((start, command, _collapse("\n".join(shown)) or None))
            continue
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        while line.endswith("\\") and i < len(lines):
            line = line[:-1] + " " + lines[i].strip()
            i += 1
        out.append((start, line, None))
    return out


def doc_steps(path: Path) -> list[Step]:
    text = path.read_text()
    doc = str(path.relative_to(ROOT))
    steps: list[Step] = []
    python_slow = False
    for m in FENCE.finditer(text):
        lang, body = m.group(1).lower(), m.group(2)
        first = text.count("\n", 0, m.start(2)) + 1
        if lang == "python":
            python_slow = python_slow or bool(SLOW_PYTHON.search(body))
            steps.append(Step(doc, first, "python", body, None, python_slow))
        elif lang in SHELL:
            for offset, command, expected in _shell_commands(body, lang):
                install, rest = _split_install(command)
                shows_error = expected is not None and "error:" in expected
                slow = bool(SLOW_SHELL.search(rest)) and not shows_error
                steps.append(Step(doc, first + offset, "shell", rest, expected, slow, install))
    return steps


def readme_installs() -> set[str]:
    """Install parts of the README's quick-start commands."""
    text = (ROOT / "README.md").read_text()
    section = re.search(r"^## Quick start\n(.*?)(?=^## )", text, re.S | re.M)
    assert section, "README.md has no '## Quick start' section"
    installs = set()
    for body in re.findall(r"^```bash\n(.*?)^```", section.group(1), re.S | re.M):
        install, _ = _split_install(body.strip())
        assert install, f"quick-start command without an install: {body!r}"
        installs.add(install)
    return installs


def _workdir(tmp_path: Path) -> Path:
    """A directory that looks like the repository root to the docs' commands."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc")
    for name in ("src", "examples"):
        shutil.copytree(ROOT / name, tmp_path / name, ignore=ignore)
    return tmp_path


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = f"{VENV_BIN}{os.pathsep}{env.get('PATH', '')}"
    env["VIRTUAL_ENV"] = str(VENV_BIN.parent)
    env["MORPHQUAD_CACHE_DIR"] = "off"
    env["MPLBACKEND"] = "Agg"
    return env


def _run_shell(step: Step, cwd: Path, timeout: float) -> None:
    if step.install is not None:
        assert step.install in readme_installs(), (
            f"{step.where()}: install {step.install!r} is not one of the README's quick-start "
            f"installs {sorted(readme_installs())}"
        )
    if not step.code:
        return
    if step.install is not None and shlex.split(step.code) == ["python", "-m", "pytest"]:
        return  # the suite itself (rule 3); tests/test_readme.py checks it is CI's command
    proc = subprocess.run(
        ["bash", "-c", f"set -euo pipefail\n{step.code}"],
        cwd=cwd,
        env=_env(),
        capture_output=True,
        text=True,
        timeout=timeout,
    )
    output = proc.stdout + proc.stderr
    report = f"{step.where()}: `{step.code}` exited with {proc.returncode}:\n{output[-4000:]}"
    shows_error = step.expected is not None and "error:" in step.expected
    if shows_error:
        assert proc.returncode != 0, report
    else:
        assert proc.returncode == 0, report
    if step.expected is not None:
        assert step.expected in _collapse(output), (
            f"{step.where()}: `{step.code}` did not print what the doc shows:\n"
            f"shown: {step.expected}\nprinted: {_collapse(output)[-4000:]}"
        )


# A fresh interpreter per document runs its Python blocks one by one in one namespace (the
# module __main__, as for a script), so that they see what a reader's Python sees (no float64
# unless a block asks, as the suite's conftest does) and warnings are errors as in the suite.
# Protocol: the test writes "<length> <where>\n<code>" to its stdin; the worker answers one
# line on fd 3: "ok", or "error <length>\n<traceback>".
_WORKER = r"""
import os, sys, traceback, warnings
# the reference vehicle's propellers overlap in its H shape (it keeps the paper's geometry): a
# reader sees that ClearanceWarning, the blocks must still run (matched by its text: naming the
# class in -W would import morphquad before the first block)
warnings.filterwarnings("ignore", message=r"airframe '.*propellers overlap", category=UserWarning)
reply = os.fdopen(int(sys.argv[1]), "w")
ns = sys.modules["__main__"].__dict__
while True:
    head = sys.stdin.readline()
    if not head:
        break
    n, where = head.rstrip("\n").split(" ", 1)
    code = sys.stdin.read(int(n))
    try:
        exec(compile(code, where, "exec"), ns)
    except BaseException:
        tb = traceback.format_exc()
        reply.write(f"error {len(tb)}\n{tb}")
    else:
        reply.write("ok\n")
    reply.flush()
    sys.stdout.flush()
    sys.stderr.flush()
"""


class _PythonSession:
    """One interpreter for the Python blocks of one document."""

    def __init__(self, cwd: Path) -> None:
        self.log = (cwd / ".python-blocks.log").open("w+")
        read_fd, write_fd = os.pipe()
        self.proc = subprocess.Popen(
            [
                sys.executable,
                "-W",
                "error",
                "-c",
                _WORKER,
                str(write_fd),
            ],
            cwd=cwd,
            env=_env(),
            stdin=subprocess.PIPE,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            text=True,
            pass_fds=(write_fd,),
        )
        os.close(write_fd)
        self.replies = os.fdopen(read_fd)

    def run(self, step: Step) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"{len(step.code)} {step.where()}\n{step.code}")
        self.proc.stdin.flush()
        head = self.replies.readline()
        if head.startswith("error "):
            tb = self.replies.read(int(head.split()[1]))
            self.log.seek(0)
            pytest.fail(
                f"{step.where()}: the block raised\n{tb}\noutput:\n{self.log.read()[-4000:]}"
            )
        assert head == "ok\n", f"{step.where()}: the interpreter died ({head!r})"

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        self.proc.wait(timeout=60)
        self.replies.close()
        self.log.close()


def run_doc(doc: str, tmp_path: Path, include_slow: bool) -> None:
    steps = [s for s in doc_steps(ROOT / doc) if include_slow or not s.slow]
    cwd = _workdir(tmp_path)
    timeout = TIMEOUT_SLOW if include_slow else TIMEOUT_FAST
    python = _PythonSession(cwd) if any(s.kind == "python" for s in steps) else None
    try:
        for step in steps:
            if step.kind == "python":
                assert python is not None
                python.run(step)
            else:
                _run_shell(step, cwd, timeout)
    finally:
        if python is not None:
            python.close()


def _docs_with(slow: bool) -> list[str]:
    """The docs with at least one fast (or slow) step."""
    return [str(p.relative_to(ROOT)) for p in DOCS if any(s.slow == slow for s in doc_steps(p))]


HEAVY_FAST = {
    "docs/tutorial.md",
    "docs/extending.md",
    "docs/model.md",
    "docs/vehicles.md",
    "docs/replay.md",
    "docs/tuning.md",
    "docs/morphgap.md",
}
"""Docs whose fast steps alone take 8-20 s (each compiles a closed loop): their fast test runs
with the slow ones, to keep the default run under the README's five minutes; the slow test
reruns every step of them anyway."""


@pytest.mark.parametrize(
    "doc",
    [pytest.param(d, marks=pytest.mark.slow) if d in HEAVY_FAST else d for d in _docs_with(False)],
)
def test_doc_runs_fast_steps(doc, tmp_path):
    run_doc(doc, tmp_path, include_slow=False)


@pytest.mark.slow
@pytest.mark.parametrize("doc", _docs_with(slow=True))
def test_doc_runs_every_step(doc, tmp_path):
    run_doc(doc, tmp_path, include_slow=True)


def _scenario_examples() -> list[tuple[str, str]]:
    """``toml`` blocks that are whole scenario files (a top-level ``duration``)."""
    out = []
    for path in DOCS:
        for m in FENCE.finditer(path.read_text()):
            if m.group(1).lower() == "toml" and re.search(r"^duration\s*=", m.group(2), re.M):
                out.append((str(path.relative_to(ROOT)), m.group(2)))
    return out


@pytest.mark.parametrize(("doc", "text"), _scenario_examples())
def test_scenario_examples_load(doc, text, tmp_path):
    # not code, but a file a user copies: it must be a valid scenario as shown
    import morphquad as mq

    path = tmp_path / "example.toml"
    path.write_text(text)
    sc = mq.load_scenario(path)
    assert sc.duration > 0


def test_repository_cites_only_itself():
    # the docs, code, scenario files and tests point into docs/ (docs/paper-notes.md), never to
    # notes outside the repository; the strings are split so that this file does not match itself
    outside = ("NOTES" + ".md", "/work/" + "shared", "shared/" + "paper")
    suffixes = {".py", ".md", ".toml", ".txt", ".cfg", ".json", ".sh"}
    hits = []
    files = [ROOT / "README.md", ROOT / "CHANGELOG.md", ROOT / "pyproject.toml"]
    for top in ("src", "docs", "tests", "examples", "benchmarks", ".ci"):
        files += [f for f in (ROOT / top).rglob("*") if f.suffix in suffixes or f.name == "run"]
    for f in files:
        if not f.is_file() or "__pycache__" in f.parts:
            continue
        for n, line in enumerate(f.read_text(errors="replace").splitlines(), 1):
            if any(s in line for s in outside):
                hits.append(f"{f.relative_to(ROOT)}:{n}: {line.strip()}")
    assert not hits, "cite docs/paper-notes.md instead:\n" + "\n".join(hits)


# ------------------------------------------------------------------------------ the rule itself


def test_every_doc_with_code_is_collected():
    # a doc whose blocks all drop out of both lists would silently go untested
    with_code = {str(p.relative_to(ROOT)) for p in DOCS if doc_steps(p)}
    assert with_code <= set(_docs_with(False)) | set(_docs_with(True))
    assert {"README.md", "docs/tutorial.md", "docs/extending.md"} <= with_code
    assert "docs/scenario-reference.md" in {doc for doc, _ in _scenario_examples()}


def test_install_parts_are_recognised():
    install, rest = _split_install(
        'python3 -m venv .venv && . .venv/bin/activate && pip install ".[all]" && morphquad list'
    )
    assert install == 'python3 -m venv .venv && . .venv/bin/activate && pip install ".[all]"'
    assert rest == "morphquad list"
    assert _split_install("morphquad list && morphquad check hover") == (
        None,
        "morphquad list && morphquad check hover",
    )


def test_console_blocks_pair_commands_with_output():
    body = "$ morphquad check x.toml\nmorphquad: error: bad\n  key\n$ morphquad list\n"
    assert _shell_commands(body, "console") == [
        (0, "morphquad check x.toml", "morphquad: error: bad key"),
        (3, "morphquad list", None),
    ]
    assert _shell_commands("# comment\nmorphquad a \\\n  --b\n\n", "bash") == [
        (1, "morphquad a  --b", None)
    ]


def test_slow_steps_are_the_compiling_ones():
    steps = doc_steps(ROOT / "README.md")
    quick = [s for s in steps if s.install is not None]
    assert [s.slow for s in quick] == [True, False]  # reproduce; the suite itself is not run
    assert all(not s.slow for s in steps if s.kind == "python")
    tutorial = {s.code.split("#")[0].strip(): s.slow for s in doc_steps(ROOT / "docs/tutorial.md")}
    assert tutorial["morphquad airframe"] and tutorial["morphquad run hover --out out --plot"]
    assert not tutorial["morphquad airframe typo.toml"]  # shows an error: stops at reading
    assert not tutorial["morphquad list"] and not tutorial["morphquad check my_hover.toml"]
