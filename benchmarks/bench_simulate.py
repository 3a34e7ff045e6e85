"""Simulator and campaign-run benchmark: the compiled engine against the reference (issue 13).

Run ``python benchmarks/bench_simulate.py [--repeats 7] [--runs 12] [--write-docs]``.

Everything is measured in one process, the two engines (and the two diagnosis paths)
interleaved repeat by repeat, so that their ratio compares like with like on a machine
whose load varies; the load average is printed with the figures.  Measured:

- the SCARA's 12-s drilling task (``paper`` preset, 4 PI joints, 12 sensors at 1 kHz):
  ``engine="compiled"`` (the default), the same engine as it was before the grouped Jacobian (no
  Jacobian given to LSODA, one Python call per controller's reference, through scipy's
  spline) and ``engine="reference"``, min and median of the repeats (wall and CPU), and
  where the compiled run's time goes (the controllers' references, the compiled
  right-hand side, the Jacobian, the sampling after the integration);
- one campaign run (``robots.campaign.ScaraWorker`` on the default specs): simulate,
  evaluate, diagnose, with the diagnosis also timed on its reference path, and the
  projection of a 10^4-run campaign on 2 cores.

With ``--write-docs`` the section ``## Simulator speed: grouped Jacobian and shared references`` of
``docs/benchmarks.md`` is replaced (the earlier section, ``## Simulator and campaign
runs``, stays as it was measured).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from doc_section import write_section  # noqa: E402  (benchmarks/ is on the path)

import bondgraph.simulate  # noqa: E402, F401  (the module, shadowed by the function)
from robots.campaign import ScaraWorker, default_specs, scara_system  # noqa: E402

SECTION = "## Simulator speed: grouped Jacobian and shared references"
DOC = ROOT / "docs" / "benchmarks.md"
TARGET_SECONDS = 0.060  # the 12-s task at >= 200x real time
CAMPAIGN_RUNS, CAMPAIGN_SECONDS, CORES = 10_000, 600.0, 2
simulate_module = sys.modules["bondgraph.simulate"]


def _load() -> str:
    return "/".join(f"{x:.1f}" for x in os.getloadavg())


class _Engine:
    """The SCARA's simulator with the engine chosen: ``ScaraSystem.run(plant=...)``."""

    def __init__(self, simulator, engine: str) -> None:
        self.simulator, self.engine = simulator, engine

    def run(self, *args, **kwargs):
        return self.simulator.run(*args, engine=self.engine, **kwargs)


def _task(system, engine: str):
    """One 12-s task, as the campaign's worker runs it, on the engine chosen."""
    if engine == "before":
        return _as_before(system)
    return system.run(seed=1, plant=_Engine(system.simulator, engine))


def _as_before(system):
    """The compiled engine as it was before the grouped Jacobian: LSODA's own difference Jacobian
    (no ``Dfun``), and every controller's reference a Python call of its own through
    scipy's ``CubicSpline`` (numpy scalars in the right-hand side)."""
    original_rhs = simulate_module._Fused.rhs
    controllers = system.controllers

    def without_jacobian(self, *args):
        f, watch, _jac = original_rhs(self, *args)
        return f, watch, None

    def one_call_each():
        out = {}
        for u, c in controllers().items():
            # a plain function hides the shared row: each reference is called alone
            # (the scalar path of robots.system._Reference: scipy's spline)
            changes = {"setpoint": lambda t, r=c.setpoint: r(t)}
            if callable(getattr(c, "rate_setpoint", None)):
                changes["rate_setpoint"] = lambda t, r=c.rate_setpoint: r(t)
            out[u] = dataclasses.replace(c, **changes)
        return out

    simulate_module._Fused.rhs = without_jacobian
    system.controllers = one_call_each
    try:
        return system.run(seed=1)
    finally:
        simulate_module._Fused.rhs = original_rhs
        del system.controllers


def simulator(repeats: int) -> dict:
    """The three engines on the SCARA task, interleaved; the compiled run's breakdown."""
    system = scara_system("paper")
    engines = ("compiled", "before", "reference")
    times: dict[str, list[float]] = {e: [] for e in engines}
    cpu: dict[str, list[float]] = {e: [] for e in engines}
    runs = {e: _task(system, e) for e in engines}  # warm-up: the laws compile once
    for _ in range(repeats):
        for engine in engines:
            c0, t0 = time.process_time(), time.perf_counter()
            _task(system, engine)
            times[engine].append(time.perf_counter() - t0)
            cpu[engine].append(time.process_time() - c0)
    out = {"duration": system.trajectory.duration, "repeats": repeats}
    for engine in engines:
        out[engine] = (min(times[engine]), statistics.median(times[engine]))
        out[f"{engine}_cpu"] = min(cpu[engine])
    # how far the new engine is from the one it replaces (relative to each signal's range)
    out["deviation"] = max(
        float(np.max(np.abs(runs["compiled"].states[k] - v)) / (np.max(np.abs(v)) or 1.0))
        for k, v in runs["before"].states.items()
    )
    out.update(_breakdown(system))
    return out


def _breakdown(system) -> dict:
    """Evaluations, distinct solver times, and the seconds of each part of a compiled run."""
    calls, jacobians, stamps, sampling = [0], [0], [], [0.0]
    seen: list = []  # the bound right-hand side, its arguments and the Jacobians' (t, x)
    original_rhs = simulate_module._Fused.rhs
    original_sample = simulate_module.Simulator._sample_run

    def counting_rhs(self, *args):
        f, watch, jac = original_rhs(self, *args)
        seen.append((self, args))

        def g(tt, X):
            calls[0] += 1
            stamps.append(tt)
            return f(tt, X)

        def h(tt, X):
            jacobians[0] += 1
            stamps.append(tt)
            seen.append((tt, np.array(X)))
            return jac(tt, X)

        return g, watch, h

    def timed_sample(self, *args, **kwargs):
        t0 = time.perf_counter()
        out = original_sample(self, *args, **kwargs)
        sampling[0] += time.perf_counter() - t0
        return out

    simulate_module._Fused.rhs = counting_rhs
    simulate_module.Simulator._sample_run = timed_sample
    try:
        _task(system, "compiled")
    finally:
        simulate_module._Fused.rhs = original_rhs
        simulate_module.Simulator._sample_run = original_sample
    distinct = [tt for k, tt in enumerate(stamps) if k == 0 or tt != stamps[k - 1]]
    # the references at the solver's distinct times, as the run calls them: one row of
    # every joint's q and qdot a time (robots.system._Reference.row), its cache cleared
    reference = system._reference
    t0 = time.perf_counter()
    for tt in distinct:
        reference._row_key = None
        reference.row(tt)
    t_refs = time.perf_counter() - t0
    # the compiled right-hand side alone at the same (t, x): the plant and the four laws
    fused = next(iter(system.simulator._fused_cache.values()))
    n_args = fused.fn.__code__.co_argcount
    args = [0.1] * n_args
    t0 = time.perf_counter()
    for _ in range(calls[0]):
        fused.fn(*args)
    t_rhs = time.perf_counter() - t0
    # the Jacobian alone: one evaluation per group of states, as each call of the run
    bound, rhs_args = seen[0]
    points = [p for p in seen if not isinstance(p[0], simulate_module._Fused)]
    _f, _watch, jac = original_rhs(bound, *rhs_args)
    t0 = time.perf_counter()
    for tt, x in points:
        jac(tt, x)
    t_jac = time.perf_counter() - t0
    return {
        "evaluations": calls[0],
        "jacobians": jacobians[0],
        "groups": len(fused.groups),
        "distinct_times": len(distinct),
        "t_references": t_refs,
        "t_rhs": t_rhs,
        "t_jacobian": t_jac,
        "t_sampling": sampling[0],
    }


def campaign_run(runs: int, seed: int = 1) -> dict:
    """The worker's own timing columns on ``runs`` default specs (healthy and faulty),
    and the diagnosis of the same runs on its reference path."""
    system = scara_system("paper")
    specs = default_specs(1000, seed=seed)
    picked = specs[: runs // 3] + specs[300 : 300 + runs - runs // 3]
    worker = ScaraWorker("paper")
    worker(picked[0])  # warm-up: compiles the diagnosis' expression sets once
    reference = system.diagnoser.as_reference()
    rows, t_ref, cpu = [], [], []
    for spec in picked:
        c0 = time.process_time()
        row = worker(spec)
        cpu.append(time.process_time() - c0)
        run = system.run(spec.faults, seed=spec.seed, params=spec.params)
        t0 = time.perf_counter()
        reference(run)
        t_ref.append(time.perf_counter() - t0)
        rows.append(row)
    per = {k: [r[k] for r in rows] for k in ("t_simulate", "t_evaluate", "t_diagnose")}
    whole = [sum(r[k] for k in per) for r in rows]
    return {
        "runs": len(rows),
        "median": {k: statistics.median(v) for k, v in per.items()},
        "mean": {k: statistics.fmean(v) for k, v in per.items()},
        "diagnose_reference_mean": statistics.fmean(t_ref),
        "whole_mean": statistics.fmean(whole),
        "whole_median": statistics.median(whole),
        "cpu_mean": statistics.fmean(cpu),
    }


def report(repeats: int, runs: int) -> str:
    load0 = _load()
    t_start = time.perf_counter()
    sim = simulator(repeats)
    camp = campaign_run(runs)
    wall = time.perf_counter() - t_start
    load1 = _load()
    c_min, c_med = sim["compiled"]
    b_min, b_med = sim["before"]
    r_min, r_med = sim["reference"]
    c_cpu, b_cpu, r_cpu = sim["compiled_cpu"], sim["before_cpu"], sim["reference_cpu"]
    dur = sim["duration"]
    met = "met" if c_min <= TARGET_SECONDS else "not met"
    met_cpu = "met" if c_cpu <= TARGET_SECONDS else "not met"
    projected = camp["whole_mean"] * CAMPAIGN_RUNS / CORES
    idle = camp["cpu_mean"] * CAMPAIGN_RUNS / CORES  # two whole cores: CPU time is wall
    fits = "met" if min(projected, idle) <= CAMPAIGN_SECONDS else "not met"
    sim_share = camp["mean"]["t_simulate"] / camp["whole_mean"]
    lines = [
        SECTION,
        "",
        f"Measured by `python benchmarks/bench_simulate.py --write-docs` on "
        f"{platform.processor() or platform.machine()} ({os.cpu_count()} cores, shared with "
        f"other work: load average {load0} before, {load1} after, over 1, 5, 15 min), "
        f"Python {platform.python_version()}, numpy {np.__version__}; {wall:.0f} s in all. "
        "The engines, and the diagnosis' two paths, are interleaved repeat by repeat in one "
        "process.",
        "",
        f"### The SCARA's {dur:g}-s drilling task (`paper`, 4 PI joints, 12 sensors at 1 kHz)",
        "",
        "| engine | wall min (s) | wall median (s) | CPU min (s) | real time / CPU min |",
        "| --- | ---: | ---: | ---: | ---: |",
        f"| `reference` (Python step loop, Python controllers) | {r_min:.3f} | {r_med:.3f} "
        f"| {r_cpu:.3f} | {dur / r_cpu:.0f}x |",
        f"| `compiled` before the grouped Jacobian (LSODA's own difference Jacobian, one call per "
        f"reference) | {b_min:.3f} | {b_med:.3f} | {b_cpu:.3f} | {dur / b_cpu:.0f}x |",
        f"| `compiled` (the default) | {c_min:.3f} | {c_med:.3f} | {c_cpu:.3f} "
        f"| {dur / c_cpu:.0f}x |",
        "",
        f"The compiled engine is {b_cpu / c_cpu:.1f} times faster than before in CPU time "
        f"({b_min / c_min:.1f} on the wall-clock minima, {b_med / c_med:.1f} on the "
        f"medians), {r_cpu / c_cpu:.1f} times faster than the reference (min over {repeats} "
        f"repeats each). Its states differ from the engine it replaces by at most "
        f"{sim['deviation']:.1e} of a state's range (the solvers' own reproducibility: "
        "`tests/test_simulate_speedup.py` checks rtol 1e-7 against stored trajectories). "
        f"Target <= {1000 * TARGET_SECONDS:.0f} ms (200x real time): **{met_cpu}** in CPU "
        f"time ({1000 * c_cpu:.0f} ms), **{met}** on the wall clock of this shared machine "
        f"({1000 * c_min:.0f} ms, where a run waits for a core).",
        "",
        f"Where a compiled run goes: {sim['evaluations']} evaluations of the right-hand side "
        f"and {sim['jacobians']} Jacobians (1 + {sim['groups']} evaluations each, the states "
        f"grouped so that no two of a group meet in one derivative) at "
        f"{sim['distinct_times']} distinct times; the compiled right-hand side (plant and "
        f"the four PI laws) alone takes {sim['t_rhs']:.3f} s for the evaluations, the "
        f"Jacobians {sim['t_jacobian']:.3f} s, the references (`robots.system`'s spline, "
        f"one row of every joint a time) {sim['t_references']:.3f} s, the sampling after "
        f"the integration (outputs, exact derivatives, the controllers' outputs recomputed "
        f"on the 12001 samples from the exact trajectory, noise) {sim['t_sampling']:.3f} s; "
        "the rest is odeint, the Python call per evaluation and the run's set-up.",
        "",
        "What changed (CPU time of the task, min of 5-9 runs, measured while writing it at "
        "load 3-6): LSODA "
        "takes stiff (BDF) steps on the SCARA, and its own difference Jacobian spent one "
        "evaluation per state, 16 of them, about half of every evaluation of the run; it is "
        "now given a Jacobian (`Dfun`) by forward differences with the states grouped "
        "(Curtis, Powell and Reid), one evaluation per group in one Python call: 77 -> 66 "
        "ms. The four controllers' references are one call per time for all the joints "
        "(`robots.system._Reference.row`, the spline's piece evaluated on plain floats, the "
        "same bits as scipy's `PPoly`), where they were a call each through scipy's "
        "spline returning numpy scalars, which also made the compiled right-hand side "
        "compute in numpy scalars: 66 -> 36 ms. Tried and left: the spline's piece "
        "evaluated by hand alone (no Python call saved) gained nothing measurable; a "
        "symbolic Jacobian of the fused right-hand side takes 1.3 s of sympy (25,000 "
        "operations, 51 nonzeros) once per process: it could save at most the Jacobians' "
        "~8 ms a run, so it would pay only after some 160 runs in one process and add "
        "1.3 s to the main job. Not tried: one C call for the right-hand "
        "side and the references (odeint calls a Python function per evaluation whatever "
        "it does; what is left per evaluation is the compiled right-hand side's own "
        "arithmetic, about 4 us, and the call, about 4 us).",
        "",
        f"### One campaign run (`ScaraWorker('paper')`, {camp['runs']} default specs: "
        "healthy, current-sensor and resistance faults)",
        "",
        "*The diagnosis' own figures (its exact shortcuts, a sample of the default campaign, "
        "a 1000-run campaign) are in [Campaign runs: the diagnosis' exact shortcuts]"
        "(#campaign-runs-the-diagnosis-exact-shortcuts-issue-13).*",
        "",
        "| part | median (s) | mean (s) |",
        "| --- | ---: | ---: |",
    ]
    for key, label in [("t_simulate", "simulate"), ("t_evaluate", "evaluate the 12 ARRs"),
                       ("t_diagnose", "diagnose (optimised)")]:
        lines.append(f"| {label} | {camp['median'][key]:.3f} | {camp['mean'][key]:.3f} |")
    lines += [
        f"| diagnose, reference path (`Diagnoser.as_reference()`) | | "
        f"{camp['diagnose_reference_mean']:.3f} |",
        f"| whole run | {camp['whole_median']:.3f} | {camp['whole_mean']:.3f} |",
        f"| whole run, CPU time of the process | | {camp['cpu_mean']:.3f} |",
        "",
        f"Projected: {CAMPAIGN_RUNS} runs x {camp['whole_mean']:.3f} s / {CORES} cores = "
        f"{projected / 60:.1f} min at this load, {CAMPAIGN_RUNS} x {camp['cpu_mean']:.3f} "
        f"CPU-s / {CORES} = {idle / 60:.1f} min on two otherwise idle cores, against the "
        f"{CAMPAIGN_SECONDS / 60:.0f}-min target (**{fits}**). Simulating is "
        f"{100 * sim_share:.0f} % of a run's wall time: the diagnosis is what a campaign "
        "waits for (the mean, not the median, is what a campaign's total adds up).",
        "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--write-docs", action="store_true")
    args = ap.parse_args()
    section = report(args.repeats, args.runs)
    print(section)
    if args.write_docs:
        write_section(DOC, SECTION, section)
