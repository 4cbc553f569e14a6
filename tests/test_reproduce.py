"""Tests of the figures (plotting.py) and of ``morphquad reproduce`` (reproduce.py)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from morphquad.errors import ExitStatus
from morphquad.plotting import plot_run
from morphquad.results import SimResult


def _fake_result(n: int = 50) -> SimResult:
    t = np.arange(n) * 0.01
    z3 = np.zeros((n, 3))
    data = {
        "pos_w": np.c_[np.sin(t), np.cos(t), -t],
        "pos_ref": z3,
        "euler": z3 + 0.01,
        "attitude_sp": z3,
        "arm_angle": np.full((n, 4), np.deg2rad(45.0)),
        "rotor_speed": np.full((n, 4), 1200.0),
    }
    return SimResult(t=t, data=data, status=ExitStatus.SUCCESS, scenario="fake")


def test_plot_run_writes_png_and_svg(tmp_path: Path) -> None:
    paths = plot_run(_fake_result(), tmp_path)
    assert {p.suffix for p in paths} == {".png", ".svg"}
    for p in paths:
        assert p.is_file() and p.stat().st_size > 1000
