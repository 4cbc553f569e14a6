"""Gain tuning (morphquad.tuning, morphquad tune): paths, observer redesign, risk measures,
gradients (reverse == forward == central differences), projection, held-out evaluation, the
written scenario, and the CLI's errors."""

from __future__ import annotations

import tomllib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import morphquad as mq
from morphquad.cli import main
from morphquad.errors import ConfigError
from morphquad.observers import ESO, GPIObserver
from morphquad.tuning import (
    build_run_set,
    design_scenario,
    dumps,
    evaluate,
    objective_and_gradient,
    observer_leaves,
    parse_params,
    risk,
    tune,
    write_scenario,
)

ATT = ["controller.kp", "controller.kd", "controller.observer.bandwidth"]

# ------------------------------------------------------------------------------ fast tier


def test_paths_resolve_with_start_values_and_default_bounds():
    sc = mq.load_scenario("paper-case2")
    kp, kd1, w0 = parse_params(sc, "controller.kp,controller.kd[1],controller.observer.bandwidth")
    # start values: the scenario file's kp = 100, kd = 20, bandwidth = 50
    assert (kp.start, kd1.start, w0.start) == (100.0, 20.0, 50.0)
    assert kp.axes == (0, 1, 2) and kd1.axes == (1,)
    assert (kp.lower, kp.upper) == (10.0, 1000.0)  # the default: a factor 10 either side
    # the ZOH observer's bound: w0 dt <= 0.5 at dt = 1 ms -> 500 rad/s (below 10 x 50)
    assert w0.upper == pytest.approx(500.0)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ("controller.kq", "did you mean 'controller.kp'"),
        ("controller.kp[3]", "axis index 0, 1 or 2"),
        ("controller.kp,controller.kp[1]", "overlaps 'controller.kp'"),
        ("controller.position_observer.bandwidth", "ADRC position loop"),
        ("", "at least one tunable path"),
    ],
)
def test_bad_paths_name_the_path(params, match):
    with pytest.raises(ConfigError, match=match):
        parse_params(mq.load_scenario("paper-case2"), params)


def test_bounds_must_hold_the_start():
    sc = mq.load_scenario("paper-case2")
    with pytest.raises(ConfigError, match=r"bounds\['controller.kp'\].*start value 100"):
        parse_params(sc, ["controller.kp"], {"controller.kp": (200.0, 300.0)})
    with pytest.raises(ConfigError, match="bounds only for the tuned paths"):
        parse_params(sc, ["controller.kp"], {"controller.kd": (1.0, 30.0)})


@pytest.mark.parametrize(
    "obs",
    [
        GPIObserver(4, 50.0, 1e-3),
        GPIObserver(4, 50.0, 1e-3, "euler"),
        ESO(50.0, 1e-3),
        GPIObserver(2, 20.0, 5e-3),
    ],
    ids=["gpi4-zoh", "gpi4-euler", "eso", "gpi2-5ms"],
)
def test_observer_redesign_equals_with_bandwidth(obs):
    # independent computation: GPIObserver.with_bandwidth (numpy design, complex Ackermann)
    for w in (20.0, 50.0, 137.0):
        ours = jax.tree_util.tree_leaves(observer_leaves(obs, jnp.asarray(w)))
        ref = jax.tree_util.tree_leaves(obs.with_bandwidth(w))
        for a, b in zip(ours, ref, strict=True):
            # rtol 1e-10: the same formula evaluated in another order (binomial expansion of
            # (N + c I)^n instead of a product of factors), float64
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-10, atol=1e-12)


def test_observer_redesign_derivative_equals_central_difference():
    obs = GPIObserver(4, 50.0, 1e-3)
    w, h = 80.0, 1e-3

    def gain(x):
        return jax.tree_util.tree_leaves(observer_leaves(obs, x))[-1]

    d_ad = np.asarray(jax.jacfwd(gain)(jnp.asarray(w)))
    leaves = [jax.tree_util.tree_leaves(obs.with_bandwidth(x))[-1] for x in (w + h, w - h)]
    d_fd = (np.asarray(leaves[0]) - np.asarray(leaves[1])) / (2 * h)
    # rtol 1e-6: central-difference truncation (h^2 f''' / 6 ~ 1e-9 relative) and rounding
    # (eps |g| / h ~ 1e-13) of the numpy design; 1e-6 leaves room for both
    np.testing.assert_allclose(d_ad, d_fd, rtol=1e-6, atol=1e-9)


def test_risk_measures_against_numpy():
    x = jnp.asarray(np.random.default_rng(0).uniform(0, 1, 40))
    # numpy.percentile's default (linear interpolation) is the definition of p95
    assert float(risk(x, "p95")) == pytest.approx(np.percentile(np.asarray(x), 95), rel=1e-14)
    # CVaR95 of 40 values: the mean of the worst ceil(0.05 * 40) = 2
    assert float(risk(x, "cvar95")) == pytest.approx(np.sort(np.asarray(x))[-2:].mean(), rel=1e-14)
    assert float(risk(x, "mean")) == pytest.approx(float(np.mean(np.asarray(x))), rel=1e-14)
    g = np.asarray(jax.grad(lambda v: risk(v, "cvar95"))(x))
    top = np.argsort(np.asarray(x))[-2:]
    expected = np.zeros(40)
    expected[top] = 0.5  # exact: d mean(top 2) / dx_i = 1/2 on the top two
    np.testing.assert_array_equal(g, expected)
    with pytest.raises(ConfigError, match="objective"):
        risk(x, "p99")


def test_toml_writer_round_trips_every_builtin_scenario():
    from importlib import resources

    for name in mq.list_scenarios():
        text = (resources.files("morphquad") / "scenarios" / f"{name}.toml").read_text()
        data = tomllib.loads(text)
        assert tomllib.loads(dumps(data)) == data, name  # exact: the same table read back


def test_written_scenario_round_trips(tmp_path):
    sc = mq.load_scenario("paper-case2")
    ps = parse_params(sc, ATT)
    values = (123.456, 17.5, 64.25)
    path = write_scenario("paper-case2", ps, values, tmp_path / "sub" / "tuned.toml")
    back = mq.load_scenario(path)
    ctrl = back.controller
    assert (ctrl.kp, ctrl.kd, ctrl.observer.bandwidth) == values  # exact: repr of a float
    assert back.name == "paper-case2-tuned"
    # everything else is the source's (exact: the tables read back)
    from importlib import resources

    src = tomllib.loads(
        (resources.files("morphquad") / "scenarios" / "paper-case2.toml").read_text()
    )
    new = tomllib.loads(path.read_text())
    for key in ("name", "description"):
        src.pop(key), new.pop(key)
    src["controller"].update(kp=values[0], kd=values[1])
    src["controller"]["observer"]["bandwidth"] = values[2]
    assert new == src
    design = design_scenario(sc, ps, values).controller
    assert (design.kp, design.kd, design.observer.bandwidth) == values


def test_written_scenario_keeps_a_relative_airframe_path(tmp_path):
    src = tmp_path / "a" / "s.toml"
    src.parent.mkdir()
    (src.parent / "af.toml").write_text(_lagged_text())
    src.write_text('name = "s"\nduration = 0.1\nairframe = "af.toml"\n[controller]\nkp = 90.0\n')
    ps = parse_params(mq.load_scenario(src), ["controller.kp"])
    out = write_scenario(src, ps, [80.0], tmp_path / "b" / "c" / "t.toml")
    assert tomllib.loads(out.read_text())["airframe"] == "../../a/af.toml"
    assert mq.load_scenario(out).controller.kp == 80.0


def _lagged_text() -> str:
    from importlib import resources

    return (resources.files("morphquad") / "presets" / "lagged.toml").read_text()


def test_per_axis_values_build_a_design_and_a_file(tmp_path):
    sc = mq.load_scenario("paper-case2")
    ps = parse_params(sc, ["controller.kp[1]", "controller.observer.bandwidth[1]"])
    design = design_scenario(sc, ps, [150.0, 70.0])
    roll, pitch, _ = mq.sim.build_model(design).controller.attitude
    assert (roll.kp, pitch.kp) == (100.0, 150.0)  # only pitch changes
    assert pitch.observer.bandwidth == 70.0 and roll.observer.bandwidth == 50.0
    # the file holds them in [controller.pitch] (tests/test_tune_axes.py: the round trip)
    back = mq.load_scenario(write_scenario("paper-case2", ps, [150.0, 70.0], tmp_path / "t.toml"))
    assert back.controller.axes == design.controller.axes


def test_design_figures_per_axis_are_the_analysis_figures_of_each_axis():
    from morphquad.analysis import analyze, envelope_shapes
    from morphquad.tuning import design_figures

    sc = mq.load_scenario("paper-case2")
    ps = parse_params(sc, ATT)
    shapes = envelope_shapes(sc, 5)
    fig = design_figures(sc, ps, [100.0, 20.0, 50.0], shapes=shapes)
    # expected: an independent analyze of the same design (the scenario's own gains)
    env = analyze(sc, arm_angles=shapes)
    dm, noise = env.field("disk_margin"), env.field("noise_to_control")
    assert fig.axis_disk_margin == tuple(float(x) for x in dm.min(axis=0))
    assert fig.axis_noise_gain == tuple(float(x) for x in noise.max(axis=0))
    assert fig.disk_margin == min(fig.axis_disk_margin)
    # with b_mode = "inertia" the three axes' loops are the same at equal gains (b / b0 = 1):
    # the minimum over the axes is a tie, which is why the tuner constrains each axis
    # (rtol 1e-9: the same loop built from each axis's inertia, equal up to rounding)
    np.testing.assert_allclose(fig.axis_disk_margin, fig.axis_disk_margin[0], rtol=1e-9)


def test_tune_checks_options_before_simulating():
    with pytest.raises(ConfigError, match="test_seed.*other than train_seed"):
        tune("paper-case2", ["controller.kp"], train_seed=3, test_seed=3)
    with pytest.raises(ConfigError, match="weights.*'noize'"):
        tune("paper-case2", ["controller.kp"], weights={"noize": 1.0})
    with pytest.raises(ConfigError, match="gradient"):
        tune("paper-case2", ["controller.kp"], gradient="central")
    with pytest.raises(ConfigError, match="method: got 'grid'"):
        tune("paper-case2", ["controller.kp"], method="grid")
    with pytest.raises(ConfigError, match="starts: got 0"):
        tune("paper-case2", ["controller.kp"], starts=0)


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (["--params", "controller.kq"], ["controller.kq", "did you mean 'controller.kp'"]),
        (["--params", "controller.kp", "--weight", "noise"], ["--weight", "'noise'"]),
        (["--params", "controller.kp", "--objective", "p99"], ["--objective", "p99"]),
    ],
)
def test_cli_errors_name_the_parameter(argv, names, capsys):
    assert main(["tune", "paper-case2", *argv]) == 2
    err = capsys.readouterr().err
    assert "error:" in err and all(n in err for n in names)


# ------------------------------------------------------------------------------ slow tier
# One tiny problem for every simulated test (one compilation of each gradient mode): the
# paper's case 2 on 0.4 s (the 8 sin(2t) pitch disturbance is ramping up), a deliberately bad
# attitude design (kp 25, kd 4: the paper's are 100, 20), 3 runs with the body mass varied.

VARY = {"airframe.body_mass": "scale_uniform:0.9,1.1"}
TINY = ["controller.kp", "controller.kd"]


@pytest.fixture(scope="module")
def tiny():
    import dataclasses

    sc = mq.load_scenario("paper-case2")
    sc = sc.replace(duration=0.4, controller=dataclasses.replace(sc.controller, kp=25.0, kd=4.0))
    ps = parse_params(sc, TINY)
    runs = build_run_set(sc, 3, 1, VARY)
    return sc, ps, runs


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_gradient_reverse_equals_forward_equals_central_differences(tiny):
    sc, ps, runs = tiny
    z = np.log([30.0, 5.0])
    f_r, g_r, _ = objective_and_gradient(runs, ps, z, "mean", mode="reverse")
    f_f, g_f, _ = objective_and_gradient(runs, ps, z, "mean", mode="forward")
    # the same primal computation in two compiled programs: equal to rounding
    assert f_r == pytest.approx(f_f, rel=1e-12)
    # rtol 1e-9: two exact derivatives of one float64 program in different orders (400 steps of
    # a scan, reverse accumulation against forward tangents) differ by rounding only
    np.testing.assert_allclose(g_r, g_f, rtol=1e-9)
    h = 1e-5
    fd = []
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        up = objective_and_gradient(runs, ps, z + e, "mean")[0]
        down = objective_and_gradient(runs, ps, z - e, "mean")[0]
        fd.append((up - down) / (2 * h))
    # rtol 1e-5: central differences in log-space with h = 1e-5 (truncation h^2 ~ 1e-10,
    # rounding eps |f| / h ~ 1e-11 relative); no rotor saturates at this design (a kink of the
    # clipping inside +-h would be the only larger error), checked below
    np.testing.assert_allclose(g_r, fd, rtol=1e-5)
    assert np.all(objective_and_gradient(runs, ps, z, "mean")[2]["sat_time"] == 0)


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_tune_improves_a_bad_design_by_an_independent_simulation(tiny, tmp_path):
    sc, ps, _ = tiny
    bounds = {"controller.kp": (10.0, 400.0), "controller.kd": (2.0, 12.0)}
    res = tune(
        sc,
        TINY,
        train=3,
        test=3,
        vary=VARY,
        iterations=8,
        objective="mean",
        learning_rate=0.3,
        bounds=bounds,
        min_disk_margin=None,
        max_noise_gain=None,
    )
    # projection: every iterate inside the box (exact: clipping in log-space)
    for rec in res.history:
        for v, p in zip(rec["values"], res.params, strict=True):
            lo, hi = bounds[p.path]
            assert lo * (1 - 1e-12) <= v <= hi * (1 + 1e-12)
    assert res.tuned[1] == pytest.approx(12.0, rel=1e-9)  # kd pushed onto its upper bound

    # independent check: simulate_batch (the Monte-Carlo path, its own accumulator) of the
    # training runs (seed 1, the same vary), start against tuned
    def mean_att(design):
        b = mq.montecarlo.simulate_batch(design, 3, seed=1, vary=VARY, summary_only=True)
        assert np.all(b.ok)
        return float(np.mean(b.metrics["att_rmse"]))

    start, tuned = mean_att(sc), mean_att(res.scenario)
    assert tuned < 0.75 * start  # a margin: 25 % lower (measured 0.55 of the start)
    # the training objective of tune is that same mean (RMS attitude error of successful runs)
    assert res.train_start == pytest.approx(start, rel=1e-9)
    assert res.train_tuned == pytest.approx(tuned, rel=1e-9)
    # held-out: both designs on the same runs (seed 2), evaluated again from scratch
    held = build_run_set(sc, 3, res.test_seed, VARY)
    assert res.test_seed != res.train_seed
    assert evaluate(held, res.params, res.start) == res.test_start
    assert evaluate(held, res.params, res.tuned) == res.test_tuned
    # and written as a scenario file is not possible for a Scenario object without a source
    with pytest.raises(ConfigError, match="source"):
        res.write_scenario(tmp_path / "t.toml")


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_cli_tune_writes_the_design_and_the_report(tiny, tmp_path, capsys):
    import json
    from importlib import resources

    # the tiny problem as a file (the same model structure: the compiled gradient is reused)
    text = (resources.files("morphquad") / "scenarios" / "paper-case2.toml").read_text()
    text = text.replace("\nduration = 15.0", "\nduration = 0.4")
    text = text.replace("\nkp = 100.0", "\nkp = 25.0").replace("\nkd = 20.0", "\nkd = 4.0")
    src = tmp_path / "tiny.toml"
    src.write_text(text)
    argv = ["tune", str(src), "--params", "controller.kp,controller.kd", "--train", "3"]
    argv += [
        "--test",
        "3",
        "--iterations",
        "2",
        "--vary",
        "airframe.body_mass=scale_uniform:0.9,1.1",
    ]
    assert main([*argv, "--out", str(tmp_path / "out")]) == 0
    out = capsys.readouterr().out
    assert "held-out p95 attitude error" in out and "wrote" in out
    report = json.loads((tmp_path / "out" / "paper-case2-tune.json").read_text())
    tuned = mq.load_scenario(tmp_path / "out" / "paper-case2-tuned.toml").controller
    # the file holds the reported values (exact: repr of a float)
    assert [tuned.kp, tuned.kd] == [p["tuned"] for p in report["params"]]
    assert report["test"]["seed"] == 2 and report["train"]["seed"] == 1


@pytest.mark.slow  # compile-heavy (the README's test command stays under 5 min)
def test_per_axis_tune_from_the_paper_gains_takes_feasible_steps():
    # kp, kd, w0 of each axis (9 values) from the paper's gains, where the three axes' loop
    # figures tie: every step used to fail the constraints (the tied minimum over the axes has
    # no derivative); with one constraint per axis the search must move and stay feasible
    from morphquad.analysis import analyze, envelope_shapes

    sc = mq.load_scenario("paper-case2")
    sc = sc.replace(duration=0.6)
    axis_params = [f"{p}[{i}]" for p in ATT for i in range(3)]
    res = tune(sc, axis_params, train=2, test=2, vary=VARY, method="local", iterations=2)
    steps = [r for r in res.history if r.get("phase") == "local" and r["iteration"] > 0]
    assert any(r["accepted"] for r in steps)
    # feasibility by an independent analyze of the tuned scenario at the constraint's shapes;
    # expected bounds: the start design's own figures (the defaults "no worse than the start")
    shapes = envelope_shapes(sc, 11)
    before, after = analyze(sc, arm_angles=shapes), analyze(res.scenario, arm_angles=shapes)
    assert np.all(after.field("stable"))
    # 1e-9: the tuner's own slack on the start's figures (tune() loosens each bound by it)
    assert after.field("disk_margin").min() >= before.field("disk_margin").min() - 1e-9
    noise_max = before.field("noise_to_control").max() * (1 + 1e-9)
    assert after.field("noise_to_control").max() <= noise_max

    # the objective by an independent simulate_batch of the training runs (seed 1, the same
    # vary): CVaR95 of 2 runs is the worse run's RMS attitude error
    def cvar(design):
        b = mq.montecarlo.simulate_batch(design, 2, seed=1, vary=VARY, summary_only=True)
        assert np.all(b.ok)
        return float(np.max(b.metrics["att_rmse"]))

    start, tuned = cvar(sc), cvar(res.scenario)
    assert tuned <= start
    # rel 1e-9: the tuner's objective is the same quantity, accumulated by its own code
    assert res.train_start == pytest.approx(start, rel=1e-9)
    assert res.train_tuned == pytest.approx(tuned, rel=1e-9)
