"""Gain-tuning benchmark (not a test): writes benchmarks/results_tune.json and results_tune.md.

Run:  python benchmarks/bench_tune.py [--iterations K] [--train N] [--test M]
      [--global-budget G] [--quick] [--only all|position|per-axis]

``--only position`` runs one section alone: the differential evolution over the attitude gains
AND the position loop's gains (``controller.position_kp``, ``controller.position_kd``, bounds
a factor 10 around the scenario's 4 and 4), the same objective and constraints, its best design
on the held-out set by ``simulate_batch`` (p95 attitude error and RMS position error beside the
paper's gains), appended to the results as ``position_section``. ``--only per-axis`` reruns
the per-axis (9-gain) ``tune`` alone and replaces that row.

Case (issue 13's target): the paper's case 2 (pitch disturbance 8 sin(2t) rad/s^2, position
hold, X -> H morph over 1 s) on the ``lagged`` airframe (30 ms rotor lag) with sensor noise
(``benchmarks/tune-case2-lagged.toml``: 3 s at 1 kHz, the morph at 1-2 s instead of 7-8 s so
that the search fits in minutes), and a Monte-Carlo set over body mass (x0.8-1.2), body inertia
(x0.8-1.2), rotor lag (20-40 ms) and the disturbance phase (0-2 pi). Tuned: ``controller.kp``,
``controller.kd`` and ``controller.observer.bandwidth`` (all axes), bounds a factor 10 around
the paper's 100, 20, 50 (the bandwidth at most 500 rad/s). Objective: CVaR95 of the per-run RMS
attitude error over the training set; constraints: minimum disk margin over the envelope (11
shapes, 3 axes) and maximum noise-to-control gain no worse than the paper's gains.

Searches, all on the same training runs (same draws, same noise):

1. ``tune`` (its default: a shifted Halton exploration of the log-box, then projected Adam
   from the best 2 distinct points, with its stopping rule);
2. CMA-ES (``cma`` package, ``pip install cma``; else scipy's differential evolution) started
   at the paper's gains in the same log-box, infeasible designs scored above every feasible
   one (graded by the violation);
3. random search (log-uniform in the box, the same feasibility rule);
4. ``tune --method local`` (projected Adam from the paper's gains only, for reference);

the derivative-free searches get the same simulation budget as ``tune``: its forward
evaluations plus its gradient evaluations times the measured cost of one gradient over one
forward evaluation (only simulated, feasible designs count, as in ``tune``). Then, with its own
and much larger budget (``--global-budget`` simulations), a global derivative-free search
(scipy's differential evolution over the whole log-box): the evidence for the best ratio the
bounds and constraints allow. Every best design is evaluated on the held-out set (other seed),
beside the paper's gains on the same runs, with its loop figures over 91 shapes; the best one
and the paper's gains are also evaluated without sensor noise, without the disturbance and
without both (the same held-out runs otherwise): what the error is made of.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings
from pathlib import Path
from typing import Any

import jax
import numpy as np

HERE = Path(__file__).parent
SCENARIO = HERE / "tune-case2-lagged.toml"
PARAMS = ["controller.kp", "controller.kd", "controller.observer.bandwidth"]
AXIS_PARAMS = [f"{p}[{i}]" for p in PARAMS for i in range(3)]  # 9: kp, kd, w0 of each axis
POSITION_PARAMS = [*PARAMS, "controller.position_kp", "controller.position_kd"]  # 5: + position
VARY = {
    "airframe.body_mass": "scale_uniform:0.8,1.2",
    "airframe.body_inertia": "scale_uniform:0.8,1.2",
    "airframe.rotor_time_constant": "uniform:0.02,0.04",
    "disturbance.pitch.phase": "uniform:0,6.283185307179586",
}


def _forward_cost(runs: Any, ps: Any, z: np.ndarray) -> tuple[float, float]:
    """Seconds of one forward evaluation and one reverse-mode gradient (compiled, best of 2)."""
    from morphquad.tuning import evaluate, objective_and_gradient

    evaluate(runs, ps, np.exp(z))
    objective_and_gradient(runs, ps, z)
    fwd, grad = [], []
    for _ in range(2):
        t0 = time.perf_counter()
        evaluate(runs, ps, np.exp(z))
        fwd.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        objective_and_gradient(runs, ps, z)
        grad.append(time.perf_counter() - t0)
    return min(fwd), min(grad)


class _Scored:
    """Training objective of a design for the derivative-free searches (counts evaluations)."""

    def __init__(self, sc: Any, ps: Any, runs: Any, limits: tuple[float, float], bad: float):
        from morphquad.analysis import envelope_shapes

        self.sc, self.ps, self.runs, self.limits, self.bad = sc, ps, runs, limits, bad
        self.shapes = envelope_shapes(sc, 11)
        self.n, self.best, self.best_z = 0, np.inf, None
        self.seen: list[tuple[float, np.ndarray]] = []  # every simulated feasible design

    def __call__(self, z: Any) -> float:
        from morphquad.tuning import design_figures, evaluate

        z = np.asarray(z, float)
        fig = design_figures(self.sc, self.ps, np.exp(z), shapes=self.shapes)
        ok = fig.stable and fig.disk_margin >= self.limits[0] and fig.noise_gain <= self.limits[1]
        # infeasible: above every feasible value, graded by the violation (log ratios to the
        # bounds) so that CMA-ES sees a slope back to the feasible set (a flat penalty stopped
        # it in its first generation)
        excess = max(np.log(self.limits[0] / max(fig.disk_margin, 1e-9)), 0.0) + max(
            np.log(max(fig.noise_gain, 1e-9) / self.limits[1]), 0.0
        )
        value = self.bad * (1.0 + excess + (0.0 if fig.stable else 1.0))
        if ok:
            self.n += 1
            st = evaluate(self.runs, self.ps, np.exp(z))
            value = st["cvar95_att_err"] if st["failures"] == 0 else self.bad
            if st["failures"] == 0:
                self.seen.append((value, z.copy()))
        if value < min(self.best, self.bad):  # only feasible designs whose runs all succeed
            self.best, self.best_z = value, z.copy()
        return float(value)


def _cma(score: _Scored, z0: np.ndarray, lo: np.ndarray, hi: np.ndarray, budget: int) -> str:
    try:
        import cma
    except ImportError:
        from scipy.optimize import differential_evolution

        pop = 5
        differential_evolution(
            lambda z: score(z) if score.n < budget else score.bad,
            list(zip(lo, hi, strict=True)),
            popsize=pop,
            maxiter=max(1, budget // (pop * len(z0))),
            seed=1,
            polish=False,
            x0=z0,
        )
        return "scipy differential_evolution"
    es = cma.CMAEvolutionStrategy(
        z0.tolist(), 0.5, {"bounds": [lo.tolist(), hi.tolist()], "seed": 1, "verbose": -9}
    )
    while score.n < budget and not es.stop():
        xs = es.ask()
        es.tell(xs, [score(x) if score.n < budget else score.bad for x in xs])
    return f"CMA-ES (cma {cma.__version__}, sigma0 0.5 in log-space)"


def _random(score: _Scored, lo: np.ndarray, hi: np.ndarray, budget: int) -> None:
    rng = np.random.default_rng(3)
    tries = 0
    while score.n < budget and tries < 50 * budget:
        score(rng.uniform(lo, hi))
        tries += 1


def _de_global(score: _Scored, lo: np.ndarray, hi: np.ndarray, budget: int) -> str:
    """scipy's differential evolution over the whole box until ``budget`` feasible simulations."""
    from scipy import __version__ as scipy_version
    from scipy.optimize import differential_evolution

    pop = 15  # scipy's default population: 15 x dimension
    differential_evolution(
        lambda z: score(z) if score.n < budget else score.bad,
        list(zip(lo, hi, strict=True)),
        popsize=pop,
        maxiter=10_000,
        tol=0.0,
        seed=7,
        polish=False,
        init="sobol",
        callback=lambda *a, **k: score.n >= budget,
    )
    return f"differential evolution (scipy {scipy_version}, popsize {pop} x dim, Sobol init)"


def _row(
    name: str, held: dict[str, float], fig: Any, values: Any, start: dict[str, float]
) -> dict[str, Any]:
    return {
        "design": name,
        "values": [float(v) for v in values],
        "held_out": held,
        "p95_ratio_start_over_design": start["p95_att_err"] / held["p95_att_err"],
        "disk_margin": fig.disk_margin,
        "noise_gain": fig.noise_gain,
    }


def _budget_searches(ctx: dict[str, Any], budget: int, global_budget: int) -> dict[str, Any]:
    """CMA-ES, random search (``budget``) and differential evolution (``global_budget``)."""
    sc, ps, runs, limits, bad = ctx["sc"], ctx["ps"], ctx["runs"], ctx["limits"], ctx["bad"]
    lo, hi, z0 = ctx["lo"], ctx["hi"], ctx["z0"]
    out: dict[str, Any] = {}
    for key in ("cma", "random", "global"):
        t0 = time.perf_counter()
        score = _Scored(sc, ps, runs, limits, bad)
        if key == "cma":
            name = _cma(score, z0, lo, hi, budget)
        elif key == "random":
            _random(score, lo, hi, budget)
            name = "random search"
        else:
            name = _de_global(score, lo, hi, global_budget)
        out[key] = {"name": name, "score": score, "seconds": time.perf_counter() - t0}
        print(f"{name}: {score.n} feasible simulations, best {score.best:.6g}", flush=True)
    return out


def _floor(sc: Any, ps: Any, n: int, seed: int, designs: dict[str, Any]) -> dict[str, Any]:
    """Held-out p95 of each design with and without the sensor noise and the disturbance."""
    import equinox as eqx

    from morphquad.config.scenario import SensorNoise
    from morphquad.tuning import build_run_set, evaluate

    n0 = sc.noise
    quiet = SensorNoise(0.0, 0.0, 0.0, 0.0)
    calm = eqx.tree_at(lambda d: d.pitch.amplitude, sc.disturbance, 0.0)
    cases = {
        "everything": sc,
        "no sensor noise": sc.replace(noise=quiet),
        "no disturbance": sc.replace(disturbance=calm),
        "neither": sc.replace(noise=quiet, disturbance=calm),
        "no disturbance, position/velocity noise only": sc.replace(
            disturbance=calm, noise=SensorNoise(n0.position, n0.velocity, 0.0, 0.0)
        ),
        "no disturbance, angle/rate noise only": sc.replace(
            disturbance=calm, noise=SensorNoise(0.0, 0.0, n0.angle, n0.rate)
        ),
    }
    out: dict[str, Any] = {}
    for case, variant in cases.items():
        held = build_run_set(variant, n, seed, VARY)
        out[case] = {d: evaluate(held, ps, v)["p95_att_err"] for d, v in designs.items()}
    return out


def _run_tune(args: Any, method: str, progress: Any, params: Any = PARAMS, explore: int = 0) -> Any:
    from morphquad.tuning import tune

    return tune(
        SCENARIO,
        params,
        train=args.train,
        test=args.test,
        vary=VARY,
        iterations=args.iterations,
        objective="cvar95",
        method=method,
        explore=explore or args.explore,
        starts=args.starts,
        callback=progress,
    )


def _held_out_batch(design: Any, n: int, seed: int) -> dict[str, float]:
    """Held-out figures by ``simulate_batch`` (the Monte-Carlo path): p95 attitude and position."""
    import morphquad as mq

    b = mq.montecarlo.simulate_batch(design, n, seed=seed, vary=VARY, summary_only=True)
    att, pos = np.asarray(b.metrics["att_rmse"]), np.asarray(b.metrics["pos_rmse"])
    return {
        "p95_att_err": float(np.percentile(att, 95)),
        "rms_pos_err": float(np.sqrt(np.mean(pos**2))),
        "p95_pos_err": float(np.percentile(pos, 95)),
        "failures": int(np.sum(~np.asarray(b.ok))),
    }


def _position_section(args: Any) -> dict[str, Any]:
    """Differential evolution over the attitude and position gains (``--only position``)."""
    import morphquad as mq
    from morphquad.analysis import envelope_shapes
    from morphquad.tuning import build_run_set, design_figures, design_scenario, parse_params

    t_all, load = time.perf_counter(), os.getloadavg()
    sc = mq.load_scenario(SCENARIO)
    floor = {"controller.position_kp": (4.0, 40.0), "controller.position_kd": (4.0, 40.0)}
    ps = parse_params(sc, POSITION_PARAMS, floor if args.position_floor else None)
    runs = build_run_set(sc, args.train, 1, VARY)
    z0 = np.log([p.start for p in ps])
    lo, hi = np.log([p.lower for p in ps]), np.log([p.upper for p in ps])
    fig11 = design_figures(sc, ps, np.exp(z0), shapes=envelope_shapes(sc, 11))
    limits = (fig11.disk_margin - 1e-9, fig11.noise_gain * (1 + 1e-9))  # tune's "start"
    from morphquad.tuning import evaluate

    train0 = evaluate(runs, ps, np.exp(z0))["cvar95_att_err"]
    score = _Scored(sc, ps, runs, limits, 10 * train0)
    t0 = time.perf_counter()
    name = _de_global(score, lo, hi, args.global_budget)
    de_s = time.perf_counter() - t0
    best = np.exp(score.best_z) if score.best_z is not None else np.exp(z0)
    held_pos = _position_held(sc, ps, score, np.exp(z0), args.train)
    full = envelope_shapes(sc, 91)
    rows = []
    designs = [("paper gains (start)", np.exp(z0)), (name, best)]
    if held_pos is not None:
        designs.append(
            (
                "the same search's best with training RMS position error <= the paper's "
                f"(of its {POSITION_SCREEN} best designs)",
                held_pos,
            )
        )
    for label, v in designs:
        fig = design_figures(sc, ps, v, shapes=full)
        held = _held_out_batch(design_scenario(sc, ps, v), args.test, 2)
        rows.append(
            {
                "design": label,
                "values": [float(x) for x in v],
                "held_out": held,
                "disk_margin": fig.disk_margin,
                "noise_gain": fig.noise_gain,
            }
        )
    for r in rows:
        r["p95_ratio_start_over_design"] = (
            rows[0]["held_out"]["p95_att_err"] / r["held_out"]["p95_att_err"]
        )
    return {
        "command": "python benchmarks/bench_tune.py --only position"
        + (" --position-floor" if args.position_floor else "")
        + f" --train {args.train} --test {args.test} --global-budget {args.global_budget}",
        "params": POSITION_PARAMS,
        "bounds": {p.path: [p.lower, p.upper] for p in ps},
        "search": name,
        "test_runs": args.test,
        "train_runs": args.train,
        "feasible_simulations": score.n,
        "train_objective": {"start": train0, "best": score.best},
        "de_seconds": de_s,
        "designs": rows,
        "total_seconds": time.perf_counter() - t_all,
        "load_average_at_start": load,
        "load_average_at_end": os.getloadavg(),
    }


POSITION_SCREEN = 20  # the differential evolution's best designs screened for position error


def _position_held(sc: Any, ps: Any, score: _Scored, start: Any, n: int) -> Any:
    """The best of the search's ``POSITION_SCREEN`` best designs whose training RMS position
    error (``simulate_batch``, the training runs) is no larger than the start's; None if none."""
    from morphquad.tuning import design_scenario

    limit = _held_out_batch(design_scenario(sc, ps, start), n, 1)["rms_pos_err"]
    for _, z in sorted(score.seen, key=lambda t: t[0])[:POSITION_SCREEN]:
        v = np.exp(z)
        if _held_out_batch(design_scenario(sc, ps, v), n, 1)["rms_pos_err"] <= limit:
            return v
    return None


def _position_markdown(sec: dict[str, Any]) -> str:
    b = sec["bounds"]
    pkp, pkd = b["controller.position_kp"], b["controller.position_kd"]
    floor = " --position-floor" in sec["command"]
    lines = [
        "",
        "## Attitude and position gains (differential evolution, `--only position"
        + (" --position-floor`: no weaker position loop)" if floor else "`)"),
        "",
        f"Command: `{sec['command']}`. Tuned {', '.join(sec['params'])} (attitude bounds as "
        f"above; position kp {pkp[0]:g}-{pkp[1]:g} 1/s^2, kd {pkd[0]:g}-{pkd[1]:g} 1/s); the "
        "same objective "
        f"(training CVaR95 of the RMS attitude error) and constraints; {sec['search']}, "
        f"{sec['feasible_simulations']} feasible simulations in {sec['de_seconds']:.0f} s. "
        f"Held-out figures by `simulate_batch` (the same {sec['test_runs']} runs, seed 2, for "
        "every design).",
        "",
        "| design | kp | kd | w0 | position kp | position kd | held-out p95 att. err. (mrad) | "
        "paper/design | held-out RMS pos. err. (mm) | p95 pos. err. (mm) | min disk margin | "
        "max noise-to-control (1/s^2) | failures |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sec["designs"]:
        v, h = r["values"], r["held_out"]
        lines.append(
            f"| {r['design']} | "
            + " | ".join(f"{x:.4g}" for x in v)
            + f" | {1e3 * h['p95_att_err']:.3f} | {r['p95_ratio_start_over_design']:.2f} | "
            f"{1e3 * h['rms_pos_err']:.2f} | {1e3 * h['p95_pos_err']:.2f} | "
            f"{r['disk_margin']:.4f} | {r['noise_gain']:.5g} | {h['failures']} |"
        )
    t = sec["train_objective"]
    lines += [
        "",
        f"Training objective (CVaR95, mrad): paper {1e3 * t['start']:.3f}, best "
        f"{1e3 * t['best']:.3f}. Section {sec['total_seconds']:.0f} s; load average "
        f"{sec['load_average_at_start'][0]:.1f} at the start, "
        f"{sec['load_average_at_end'][0]:.1f} at the end.",
        "",
    ]
    return "\n".join(lines)


def _only(args: Any, progress: Any) -> None:
    """``--only position`` / ``--only per-axis``: one section, merged into the results.

    The results are read again just before writing, so that the two sections can run at once.
    """
    if args.only == "position":
        key = "position_section_floor" if args.position_floor else "position_section"
        update = {key: _position_section(args)}
    else:
        axis = _run_tune(args, "global", progress, AXIS_PARAMS, args.axis_explore)
        row = _row(
            "tune, per-axis (9 gains: kp, kd, w0 of roll, pitch, yaw)",
            axis.test_tuned,
            axis.figures_tuned,
            axis.tuned,
            axis.test_start,
        )
        update = {"per_axis": _per_axis_record(args, axis), "row": row}
    out = json.loads((HERE / "results_tune.json").read_text())
    if "row" in update:
        row = update.pop("row")
        out["designs"] = [r for r in out["designs"] if not r["design"].startswith("tune, per-axis")]
        out["designs"].append(row)
        out["best_ratio_any_search"] = max(r["p95_ratio_start_over_design"] for r in out["designs"])
    out.update(update)
    _write("results_tune_quick" if args.quick else "results_tune", out)


def _per_axis_record(args: Any, axis: Any) -> dict[str, Any]:
    return {
        "params": AXIS_PARAMS,
        "values": list(axis.tuned),
        "explore": args.axis_explore,
        "gradient_evaluations": axis.evaluations,
        "forward_evaluations": axis.forward_evaluations,
        "iterations_run": sum(
            1 for r in axis.history if r.get("phase") == "local" and r["iteration"] > 0
        ),
        "accepted_steps": sum(
            1
            for r in axis.history
            if r.get("phase") == "local" and r["iteration"] > 0 and r["accepted"]
        ),
        "seconds": axis.seconds,
        "train_objective": axis.train_tuned,
        "history": axis.history,
    }


def main() -> None:
    """Run the searches and write the results."""
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=30)
    ap.add_argument("--explore", type=int, default=32)
    ap.add_argument("--starts", type=int, default=2)
    ap.add_argument("--train", type=int, default=8)
    ap.add_argument("--test", type=int, default=32)
    ap.add_argument("--global-budget", type=int, default=600)
    ap.add_argument(
        "--axis-explore", type=int, default=64, help="exploration of the 9-gain per-axis tune"
    )
    ap.add_argument("--no-per-axis", action="store_true", help="skip the per-axis tune")
    ap.add_argument("--quick", action="store_true", help="a smoke test: 2+2 runs, tiny budgets")
    ap.add_argument("--only", choices=("all", "position", "per-axis"), default="all")
    ap.add_argument(
        "--position-floor",
        action="store_true",
        help="with --only position: position gains bounded below by the scenario's (x1-x10)",
    )
    args = ap.parse_args()
    if args.quick:
        args.iterations, args.train, args.test, args.explore, args.global_budget = 2, 2, 2, 2, 6
    jax.config.update("jax_enable_x64", True)
    warnings.simplefilter("ignore")  # the lagged preset's propeller-overlap warning
    import morphquad as mq
    from morphquad.analysis import envelope_shapes
    from morphquad.tuning import build_run_set, design_figures

    load = os.getloadavg()
    t_all = time.perf_counter()

    def progress(rec: dict[str, Any]) -> None:
        print(
            f"start {rec['start']} iteration {rec['iteration']}: objective "
            f"{rec['objective']:.6g}, values {[round(v, 4) for v in rec['values']]}, "
            f"{rec['seconds']:.0f} s",
            flush=True,
        )

    if args.only != "all":
        _only(args, progress)
        return

    res = _run_tune(args, "global", progress)
    sc = mq.load_scenario(SCENARIO)
    ps = res.params
    runs = build_run_set(sc, args.train, res.train_seed, VARY)
    z0 = np.log(res.start)
    fwd_s, grad_s = _forward_cost(runs, ps, z0)
    budget = max(1, int(round(res.forward_evaluations + res.evaluations * grad_s / fwd_s)))
    fig11 = design_figures(sc, ps, res.start, shapes=envelope_shapes(sc, 11))
    ctx = {
        "sc": sc,
        "ps": ps,
        "runs": runs,
        "z0": z0,
        "lo": np.log([p.lower for p in ps]),
        "hi": np.log([p.upper for p in ps]),
        "limits": (fig11.disk_margin - 1e-9, fig11.noise_gain * (1 + 1e-9)),  # tune's "start"
        "bad": 10 * res.train_start,
    }
    local = _run_tune(args, "local", progress)
    found = _budget_searches(ctx, budget, args.global_budget)
    held = build_run_set(sc, args.test, res.test_seed, VARY)
    full = envelope_shapes(sc, 91)
    rows = [
        _row("paper gains (start)", res.test_start, res.figures_start, res.start, res.test_start),
        _row(
            "tune (default: explore + multi-start)",
            res.test_tuned,
            res.figures_tuned,
            res.tuned,
            res.test_start,
        ),
    ]
    for key in ("cma", "random"):
        rows.append(_scored_row(found[key], res, held, ps, sc, full))
    rows.append(
        _row(
            "tune --method local (paper gains only)",
            local.test_tuned,
            local.figures_tuned,
            local.tuned,
            res.test_start,
        )
    )
    rows.append(_scored_row(found["global"], res, held, ps, sc, full))
    best = min(rows[1:], key=lambda r: r["held_out"]["p95_att_err"])
    floor = _floor(
        sc, ps, args.test, res.test_seed, {"paper gains": res.start, best["design"]: best["values"]}
    )
    out = _summary(args, res, local, found, rows, floor, fwd_s, grad_s, budget)
    out.update(
        total_seconds=time.perf_counter() - t_all,
        load_average_at_start=load,
        load_average_at_end=os.getloadavg(),
        machine=f"{platform.machine()} {platform.system()}, {os.cpu_count()} cores, JAX "
        f"{jax.__version__} {jax.default_backend()}, float64; shared with other jobs (load above)",
    )
    name = "results_tune_quick" if args.quick else "results_tune"
    _write(name, out)
    if not args.no_per_axis:  # an extra row, written when it is done (no equal-budget rivals)
        axis = _run_tune(args, "global", progress, AXIS_PARAMS, args.axis_explore)
        row = _row(
            "tune, per-axis (9 gains: kp, kd, w0 of roll, pitch, yaw)",
            axis.test_tuned,
            axis.figures_tuned,
            axis.tuned,
            res.test_start,
        )
        out["designs"].append(row)
        out["per_axis"] = _per_axis_record(args, axis)
        out["best_ratio_any_search"] = max(r["p95_ratio_start_over_design"] for r in out["designs"])
        out["total_seconds"] = time.perf_counter() - t_all
        out["load_average_at_end"] = os.getloadavg()
        _write(name, out)


NOTES = "Notes (written by hand after the run)."


def _write(name: str, out: dict[str, Any]) -> None:
    """Write the json and the markdown; notes written by hand in the old markdown are kept."""
    md = HERE / f"{name}.md"
    old = md.read_text() if md.exists() else ""
    notes = old[old.index(NOTES) :] if NOTES in old else ""
    (HERE / f"{name}.json").write_text(json.dumps(out, indent=2, default=float) + "\n")
    md.write_text(_markdown(out) + ("\n" + notes if notes else ""))
    print(_markdown(out), flush=True)


def _scored_row(
    found: dict[str, Any], res: Any, held: Any, ps: Any, sc: Any, full: Any
) -> dict[str, Any]:
    from morphquad.tuning import design_figures, evaluate

    score = found["score"]
    v = res.start if score.best_z is None else np.exp(score.best_z)
    fig = design_figures(sc, ps, v, shapes=full)
    return _row(found["name"], evaluate(held, ps, v), fig, v, res.test_start)


def _summary(
    args: Any,
    res: Any,
    local: Any,
    found: dict[str, Any],
    rows: list[dict[str, Any]],
    floor: dict[str, Any],
    fwd_s: float,
    grad_s: float,
    budget: int,
) -> dict[str, Any]:
    sims = {k: v["score"].n for k, v in found.items()}
    return {
        "case": "paper case 2, lagged airframe, sensor noise, 3 s (morph 1-2 s), 1 kHz",
        "params": PARAMS,
        "vary": VARY,
        "train_runs": args.train,
        "test_runs": args.test,
        "train_seed": res.train_seed,
        "test_seed": res.test_seed,
        "objective": "cvar95 of the per-run RMS attitude error (rad)",
        "iterations": args.iterations,
        "explore": args.explore,
        "starts": args.starts,
        "tune_gradient_evaluations": res.evaluations,
        "tune_forward_evaluations": res.forward_evaluations,
        "tune_iterations_run": sum(
            1 for r in res.history if r.get("phase") == "local" and r["iteration"] > 0
        ),
        "tune_seconds": res.seconds,
        "local_gradient_evaluations": local.evaluations,
        "local_forward_evaluations": local.forward_evaluations,
        "local_seconds": local.seconds,
        "forward_eval_s": fwd_s,
        "gradient_eval_s": grad_s,
        "equal_budget_forward_evals": budget,
        "global_budget_forward_evals": args.global_budget,
        "seconds": {k: v["seconds"] for k, v in found.items()},
        "feasible_simulations": sims,
        "train_objective": {
            "start": res.train_start,
            "tune": res.train_tuned,
            "tune_local": local.train_tuned,
            **{k: v["score"].best for k, v in found.items()},
        },
        "designs": rows,
        "floor_p95_att_err": floor,
        "target": ">= 3.5x lower held-out p95 attitude error than the paper's gains, at no higher "
        "noise-to-control gain and no lower disk margin, <= 50 iterations, <= 10 min on 2 cores",
        "met_3p5x": rows[1]["p95_ratio_start_over_design"] >= 3.5,
        "best_ratio_any_search": max(r["p95_ratio_start_over_design"] for r in rows),
        "command": "python benchmarks/bench_tune.py"
        + f" --iterations {args.iterations} --explore {args.explore} --starts {args.starts}"
        + f" --train {args.train} --test {args.test} --global-budget {args.global_budget}",
        "history": res.history,
    }


def _markdown(out: dict[str, Any]) -> str:
    sims, secs = out["feasible_simulations"], out["seconds"]
    lines = [
        "# Tuning benchmark",
        "",
        f"Command: `{out['command']}`. Case: {out['case']}; tuned {', '.join(out['params'])}; "
        f"Monte-Carlo over {', '.join(out['vary'])}; {out['train_runs']} training runs (seed "
        f"{out['train_seed']}), {out['test_runs']} held-out runs (seed {out['test_seed']}), the "
        "same held-out runs for every design.",
        "",
        "| design | kp (1/s^2) | kd (1/s) | w0 (rad/s) | held-out p95 att. err. (mrad) | paper/design | "
        "min disk margin | max noise-to-control (1/s^2) | failures |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in out["designs"]:
        v, h = r["values"], r["held_out"]
        lines.append(
            f"| {r['design']} | {v[0]:.4g} | {v[1]:.4g} | {v[2]:.4g} | {1e3 * h['p95_att_err']:.3f} "
            f"| {r['p95_ratio_start_over_design']:.2f} | {r['disk_margin']:.4f} | "
            f"{r['noise_gain']:.5g} | {h['failures']} |"
        )
    if "per_axis" in out:
        pa = out["per_axis"]
        vals = ", ".join(f"{p} {v:.4g}" for p, v in zip(pa["params"], pa["values"], strict=True))
        lines += [
            "",
            f"Per-axis row (its kp, kd, w0 columns are roll's): {vals}; {pa['forward_evaluations']}"
            f" forward and {pa['gradient_evaluations']} gradient evaluations ({pa['explore']} "
            f"explored) in {pa['seconds']:.0f} s, training objective "
            f"{1e3 * pa['train_objective']:.3f} mrad"
            + (
                f"; {pa['accepted_steps']} of {pa['iterations_run']} local iterations accepted."
                if "accepted_steps" in pa
                else "."
            ),
        ]
    t = out["train_objective"]
    lines += [
        "",
        f"Equal budget: `tune` ran {out['tune_forward_evaluations']} forward and "
        f"{out['tune_gradient_evaluations']} gradient evaluations ({out['tune_iterations_run']} "
        f"local iterations of at most {out['iterations']}) in {out['tune_seconds']:.0f} s; one "
        f"gradient costs {out['gradient_eval_s']:.2f} s, one forward evaluation "
        f"{out['forward_eval_s']:.2f} s, so CMA-ES and random search got "
        f"{out['equal_budget_forward_evals']} feasible forward evaluations each (they used "
        f"{sims['cma']} in {secs['cma']:.0f} s and {sims['random']} in {secs['random']:.0f} s). "
        f"`tune --method local`: {out['local_forward_evaluations']} forward and "
        f"{out['local_gradient_evaluations']} gradient evaluations in {out['local_seconds']:.0f} s.",
        f"Global search, its own budget: {sims['global']} feasible forward evaluations in "
        f"{secs['global']:.0f} s.",
        f"Training objective (CVaR95, mrad): paper {1e3 * t['start']:.3f}, tune "
        f"{1e3 * t['tune']:.3f}, CMA-ES {1e3 * t['cma']:.3f}, random {1e3 * t['random']:.3f}, "
        f"tune local {1e3 * t['tune_local']:.3f}, global DE {1e3 * t['global']:.3f}.",
        "",
        "What the held-out p95 attitude error (mrad) is made of: the same held-out runs without "
        "sensor noise, without the pitch disturbance, without both.",
        "",
    ]
    floor = out["floor_p95_att_err"]
    names = list(next(iter(floor.values())))
    lines += ["| case | " + " | ".join(names) + " |", "|---" * (len(names) + 1) + "|"]
    for case, vals in floor.items():
        lines.append(f"| {case} | " + " | ".join(f"{1e3 * vals[n]:.3f}" for n in names) + " |")
    lines += [
        "",
        f"Target met by tune (>= 3.5x): {out['met_3p5x']}; best ratio of any search "
        f"{out['best_ratio_any_search']:.2f}. Whole script {out['total_seconds']:.0f} s; load "
        f"average {out['load_average_at_start'][0]:.1f} at the start, "
        f"{out['load_average_at_end'][0]:.1f} at the end ({out['machine']}).",
        "",
    ]
    for key in ("position_section", "position_section_floor"):
        if key in out:
            lines.append(_position_markdown(out[key]))
    return "\n".join(lines)


if __name__ == "__main__":
    main()
