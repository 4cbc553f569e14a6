"""Resumable studies keep no stale result and lose no work (issue 9).

Every study here is the built-in ``paper-external`` scenario cut to 0.2 s, 4 runs in chunks of 2,
so that all of them share one compiled chunk (a changed amplitude is a new value, not a new
program). Calls go through ``morphquad.cli.main`` in-process, as the command line does.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import pytest

from morphquad import cli
from morphquad.montecarlo import run_study, scenario_fingerprint, study
from morphquad.scenario import load_scenario

EXTERNAL = (resources.files("morphquad") / "scenarios" / "paper-external.toml").read_text()
# the recipe with a short duration: 0.2 s keeps each chunk cheap; the square wave
# starts at t0 = 0 with levels +-amplitude, so the amplitude acts from the first sample
SHORT = EXTERNAL.replace("duration = 12.0", "duration = 0.2")
assert SHORT != EXTERNAL and "amplitude = 2.0" in SHORT


def _study(tmp_path: Path, text: str, out: Path, *extra: str) -> int:
    src = tmp_path / "ext.toml"
    src.write_text(text)
    argv = ["montecarlo", str(src), "--runs", "4", "--chunk", "2", "--out", str(out)]
    return cli.main([*argv, "--no-progress", *extra])


def _snapshot(out: Path) -> dict[str, bytes]:
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def first(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The issue's first run: ``morphquad montecarlo ext.toml --runs 4 --out mcE``."""
    tmp = tmp_path_factory.mktemp("issue9")
    out = tmp / "mcE"
    assert _study(tmp, SHORT, out) == 0
    return tmp, out


def test_changed_amplitude_is_refused_naming_the_field(first, capsys):
    tmp, out = first
    before = _snapshot(out)
    capsys.readouterr()
    # the edit: amplitude = 2.0 -> 40.0 in [disturbance.roll]
    assert _study(tmp, SHORT.replace("amplitude = 2.0", "amplitude = 40.0"), out) == 2
    err = capsys.readouterr().err
    assert err.startswith("morphquad: error: out") and err.count("\n") == 1
    assert "another study" in err and "scenario.disturbance" in err and "--overwrite" in err
    assert "scenario.airframe" not in err  # only the field that changed is named
    assert _snapshot(out) == before  # nothing lost, nothing rewritten


def test_overwrite_recomputes_with_the_new_values(first, tmp_path, capsys):
    tmp, out = first
    copy = tmp_path / "mcE"
    copy.mkdir()
    for name, data in _snapshot(out).items():  # work on a copy: the other tests keep mcE
        (copy / name).parent.mkdir(parents=True, exist_ok=True)
        (copy / name).write_bytes(data)
    old = json.loads((copy / "summary.json").read_text())
    assert (
        _study(tmp, SHORT.replace("amplitude = 2.0", "amplitude = 40.0"), copy, "--overwrite") == 0
    )
    new = json.loads((copy / "summary.json").read_text())
    # a 20 times larger square wave: the observer's estimation error after each edge grows with
    # the step it has to track, so the result cannot be the old one
    assert new["est_rms"]["mean"] > 5 * old["est_rms"]["mean"]
    manifest = json.loads((copy / "manifest.json").read_text())
    assert manifest["fingerprint"] == scenario_fingerprint(
        load_scenario(tmp / "ext.toml")  # the file now holds the 40.0 version
    )


def test_same_command_reuses_the_study(first, capsys):
    tmp, out = first
    before = _snapshot(out)
    calls: list[int] = []
    real = study._serial

    def counting(task, todo):
        calls.extend(todo)
        yield from real(task, todo)

    mp = pytest.MonkeyPatch()
    mp.setattr(study, "_serial", counting)
    try:
        assert _study(tmp, SHORT, out) == 0
    finally:
        mp.undo()
    assert calls == []  # every chunk came from disk
    assert _snapshot(out)["manifest.json"] == before["manifest.json"]


def test_interrupt_saves_and_resume_completes(first, tmp_path, monkeypatch, capsys):
    tmp, ref = first
    out = tmp_path / "mcI"
    real = study._serial

    def one_then_ctrl_c(task, todo):
        for k, item in enumerate(real(task, todo)):
            yield item
            if k == 0:
                raise KeyboardInterrupt

    monkeypatch.setattr(study, "_serial", one_then_ctrl_c)
    assert _study(tmp, SHORT, out) == 130
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and "Traceback" not in err
    # 4 runs in chunks of 2: one chunk of 2 runs finished before Ctrl-C
    assert f"interrupted: 2 of 4 runs saved in {out}; rerun the same command to resume" in err
    assert sorted(p.name for p in (out / "chunks").iterdir()) == ["chunk_00000.npz"]
    assert not (out / "summary.json").exists()
    monkeypatch.setattr(study, "_serial", real)
    assert _study(tmp, SHORT, out) == 0
    # the resumed study equals the uninterrupted one (same seeds: exact)
    a = json.loads((out / "summary.json").read_text())
    b = json.loads((ref / "summary.json").read_text())
    assert a == b


def test_truncated_chunk_is_reported_and_recomputed(first, tmp_path, capsys):
    tmp, ref = first
    out = tmp_path / "mcT"
    assert _study(tmp, SHORT, out) == 0
    chunk = out / "chunks" / "chunk_00001.npz"
    data = chunk.read_bytes()
    chunk.write_bytes(data[: len(data) // 2])  # a crash mid-write on a non-atomic writer
    capsys.readouterr()
    assert _study(tmp, SHORT, out) == 0
    err = capsys.readouterr().err
    assert "chunk_00001.npz is truncated or corrupt" in err and "recomputing chunk 1" in err
    assert (out / "metrics.csv").read_text() == (ref / "metrics.csv").read_text()


def test_failed_vary_leaves_no_manifest(first, tmp_path, capsys):
    tmp, ref = first
    before = _snapshot(ref)
    for spec, msg in [
        ("airframe.body_mas=normal:0.3,0.03", "airframe.body_mas"),  # typo in the path
        ("airframe.body_mass=norml:0.3,0.03", "norml"),  # typo in the distribution
        ("disturbance.roll.amplitud=uniform:1,2", "disturbance.roll.amplitud"),
        ("controller.position_observer.bandwidth=uniform:5,10", "adrc"),  # PD position loop
    ]:
        assert _study(tmp, SHORT, tmp_path / "new", "--vary", spec) == 2, spec
        err = capsys.readouterr().err
        assert err.startswith("morphquad: error:") and msg in err, err
        assert err.count("\n") == 1
        # a folder holding a study: refused (as another study, or for the path), and even
        # --overwrite keeps the old study when the new one fails before its first chunk
        for extra in ((), ("--overwrite",)):
            assert _study(tmp, SHORT, ref, "--vary", spec, *extra) == 2, spec
            capsys.readouterr()
    assert not (tmp_path / "new").exists()  # not even the folder
    assert _snapshot(ref) == before  # the existing study is untouched


def test_fingerprint_covers_every_value_of_a_run(tmp_path):
    import morphquad as mq

    base = load_scenario("paper-external")
    fp = scenario_fingerprint(base)
    assert "name" not in fp and "description" not in fp  # cannot change a run
    assert scenario_fingerprint(base.replace(name="x", description="y")) == fp
    changed = {
        "initial": base.replace(initial=mq.sim.InitialConditions(pos_w=(0.0, 0.0, -1.0))),
        "noise": base.replace(noise=mq.sim.SensorNoise(angle=1e-3)),
        "limits": base.replace(limits=mq.sim.DivergenceLimits(rate=50.0)),
        "seed": base.replace(seed=1),
    }
    for field, sc in changed.items():
        new = scenario_fingerprint(sc)
        assert [k for k in fp if fp[k] != new[k]] == [field]
    # the contents of an airframe file the scenario points to (same file name, new mass)
    preset = (resources.files("morphquad") / "presets" / "default.toml").read_text()
    frame = tmp_path / "frame.toml"
    frame.write_text(preset)
    text = SHORT.replace('airframe = "default"', 'airframe = "frame.toml"')
    src = tmp_path / "s.toml"
    src.write_text(text)
    a = scenario_fingerprint(load_scenario(src))
    body = "mass = 0.30                        # kg"  # the [body] mass line of the preset
    assert preset.count(body) == 1
    frame.write_text(preset.replace(body, "mass = 0.31"))
    b = scenario_fingerprint(load_scenario(src))
    assert {k for k in a if a[k] != b[k]} == {"airframe", "controller_airframe"}


def test_library_refusals_name_seed_vary_and_version(first, monkeypatch):
    import morphquad
    from morphquad.errors import ConfigError

    tmp, out = first
    (tmp / "ext.toml").write_text(SHORT)  # the study that mcE holds
    sc = load_scenario(tmp / "ext.toml")
    kw = dict(chunk_size=2, progress=False, figures=False, scenario_source=str(tmp / "ext.toml"))
    with pytest.raises(ConfigError, match=r"seed \(0 -> 1\)"):
        run_study(sc, 4, out, seed=1, **kw)
    with pytest.raises(ConfigError, match="vary"):
        run_study(sc, 4, out, vary={"airframe.body_mass": "normal:0.3,0.01"}, **kw)
    with pytest.raises(ConfigError, match="layout"):
        run_study(sc, 4, out, layout="array", **kw)
    monkeypatch.setattr(morphquad.version, "__version__", "9.9.9")
    with pytest.raises(ConfigError, match="morphquad_version"):
        run_study(sc, 4, out, **kw)
    with pytest.raises(TypeError, match="load_scenario"):
        run_study("paper-external", 4, out, **kw)  # type: ignore[arg-type]


def test_unreadable_manifest_is_refused_not_reused(first, tmp_path, capsys):
    tmp, ref = first
    out = tmp_path / "mcM"
    out.mkdir()
    (out / "manifest.json").write_text('{"format": "morphq')  # truncated by a crash
    assert _study(tmp, SHORT, out) == 2
    err = capsys.readouterr().err
    assert "manifest.json (unreadable" in err and "--overwrite" in err
    assert (out / "manifest.json").read_text() == '{"format": "morphq'
