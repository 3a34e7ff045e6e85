"""The ``scara-fdi`` command: the SCARA drilling robot's fault diagnosis, end to end.

Subcommands (``scara-fdi --help`` lists them, ``scara-fdi COMMAND --help`` details one):

``scara-fdi run [--preset P] [--out DIR] [--payload KG] [--seed S]``
    The main job (also ``scara-fdi`` alone): derive the ARRs of the SCARA's bond graph and
    print them, run the paper's three scenarios (healthy; a 0.6 A bias on joint 2's
    current sensor at t = 6 s; Ra2 + 2 ohm at t = 6 s), print the detection and isolation
    table, the fault estimates against the injected magnitudes and the comparison with the
    paper's decoupled ARRs, and write Figs. 4-13 as PNG files into ``./scara-fdi-out/``.
``scara-fdi scenario NAME [--preset P] [--json] ...``
    One scenario: its table, or with ``--json`` one JSON object on stdout
    (:func:`scenario_json`).
``scara-fdi fault SPEC [SPEC ...] [--preset P] [--json] ...``
    Inject the faults of the SPECs (:func:`parse_fault`) and diagnose the run.
``scara-fdi campaign [--runs N] [--seed S] [--honest] ...``
    A Monte-Carlo campaign (:mod:`robots.campaign`).
``scara-fdi monitor [SPEC ...] [--speed 10x] [--no-plot] [--t-end T] ...``
    Replay a simulated run (with the faults of the SPECs) through the online monitor
    (:mod:`bondgraph.monitor`) in real time or faster, with a live view of the normalised
    residuals and the verdict; events as JSON lines on stdout.

The forms without a subcommand keep working exactly: ``scara-fdi --scenario NAME [--json]``
and ``scara-fdi --fault SPEC [--fault SPEC ...] [--json]``, with ``--preset``,
``--payload``, ``--seed``, ``--out``, ``-q`` before them.

Progress goes to stderr (``-q`` silences it), never to stdout.  Errors print one line
``scara-fdi: error: ...`` and exit with status 2 (:mod:`bondgraph.cliutil`, shared with
the ``bondgraph`` command).

Examples
--------
>>> main(["--scenario", "flood", "--json"])
2
>>> main(["scenario", "flood"])
2
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, TextIO, TypeVar

import numpy as np

from bondgraph.cliutil import ArgumentParser, UsageError, report_error, run_command
from bondgraph.errors import BondGraphError
from bondgraph.faults import ActuatorFault, Fault, ParameterChange, SensorBias
from robots.report import format_expression, main_report, scenario_json, scenario_report
from robots.scenarios import FAULT_TIME, SCENARIOS, ScenarioResult, run_faults, run_scenario
from robots.system import ScaraSystem

__all__ = [
    "DEFAULT_OUT",
    "add_campaign_arguments",
    "campaign_main",
    "format_expression",
    "main",
    "monitor_main",
    "parse_fault",
    "scenario_json",
]

#: Where the main job writes its figures.
DEFAULT_OUT = "scara-fdi-out"

_PROG = "scara-fdi"
T = TypeVar("T")


_PRESET_HELP = (
    "parameter set: 'paper' (Table 2 as printed) or 'catalog' (fm, Jm / 1000, a full-size "
    "task); default: paper"
)
_FAULT_HELP = (
    "bias:SENSOR:VALUE@T, change:PARAM:DELTA@T, factor:PARAM:FACTOR@T, actuator:INPUT:OFFSET@T "
    "or actuator-gain:INPUT:GAIN@T, e.g. bias:q2:0.001@6, factor:K1:0.8@3, actuator:U2:-3@6"
)
_PAYLOAD_HELP = (
    "the true payload at the quill's tip in the plant, in kg (default: the middle of the "
    "declared range 0..1 kg); outside the range the diagnosis' assumptions break"
)
#: The options of the forms without a subcommand, with their defaults.
_LEGACY = {
    "scenario": None,
    "fault": None,
    "preset": "paper",
    "json": False,
    "out": None,
    "payload": None,
    "seed": 0,
    "quiet": False,
}


def _job_options(p: argparse.ArgumentParser, *, json: bool, out: bool, top: bool = False) -> None:
    """The options of the jobs (``--preset`` ... ``-q``).

    ``top``: the options of the forms without a subcommand, kept apart (``top_`` names, no
    defaults) so that :func:`_job` can tell them from a subcommand's.
    """

    def opt(*flags: str, default: object, **kw: Any) -> None:
        name = flags[-1].lstrip("-")
        p.add_argument(*flags, dest=f"top_{name}" if top else name,
                       default=None if top else default, **kw)

    opt("--preset", choices=["paper", "catalog"], default="paper", help=_PRESET_HELP)
    if json:
        opt("--json", action="store_true", default=False,
            help="print one JSON object on stdout instead of the table")
    if out:
        opt("--out", metavar="DIR", default=None,
            help=f"where to write the figures (default ./{DEFAULT_OUT}/)")
    opt("--payload", metavar="KG", type=float, default=None, help=_PAYLOAD_HELP)
    opt("--seed", metavar="S", type=int, default=0, help="seed of the sensor noise (default 0)")
    opt("-q", "--quiet", action="store_true", default=False, help="no progress on stderr")


def _parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    p = ArgumentParser(
        prog=_PROG,
        description="Model-based fault diagnosis of the SCARA drilling robot with bond graphs:\n"
        "ARRs, BG-LFT thresholds, the paper's fault scenarios, estimates and figures.",
        epilog="examples:\n"
        f"  {_PROG}                                  the main job (= {_PROG} run)\n"
        f"  {_PROG} scenario current-sensor --json\n"
        f"  {_PROG} fault bias:q2:0.001@6 actuator:U2:-3@6\n"
        f"  {_PROG} campaign --runs 100 --seed 1\n"
        f"\nthe forms without a subcommand still work: {_PROG} --scenario NAME [--json],\n"
        f"{_PROG} --fault SPEC [--fault SPEC ...] [--json], with the options above.\n"
        f"errors print one line '{_PROG}: error: ...' on stderr and exit with status 2.",
        formatter_class=fmt,
    )
    p.add_argument("--scenario", dest="top_scenario", choices=list(SCENARIOS),
                   help="run one scenario only and print its table (or JSON with --json)")
    p.add_argument("--fault", dest="top_fault", metavar="SPEC", action="append",
                   type=parse_fault,
                   help="inject a fault and diagnose the run (repeatable): " + _FAULT_HELP)
    _job_options(p, json=True, out=True, top=True)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    run = sub.add_parser(
        "run",
        help="the main job (also without a command): ARRs, the three scenarios, tables, "
        "Figs. 4-13",
        description="Derive and print the ARRs, run the paper's three scenarios, print the "
        "detection, isolation and estimation tables and the comparison with the paper's "
        "decoupled ARRs, and write Figs. 4-13 as PNG files.",
    )
    _job_options(run, json=False, out=True)
    scen = sub.add_parser(
        "scenario",
        help="one of the paper's scenarios: its table, or JSON",
        description="Simulate and diagnose one of the paper's scenarios (faults in joint 2 at "
        f"t = {FAULT_TIME:g} s): healthy, current-sensor (a 0.6 A bias on i2), resistance "
        "(Ra2 + 2 ohm).",
    )
    scen.add_argument("name", metavar="NAME", choices=list(SCENARIOS),
                      help="one of " + ", ".join(SCENARIOS))
    _job_options(scen, json=True, out=False)
    fault = sub.add_parser(
        "fault",
        help="inject faults given as SPECs and diagnose the run",
        description="Inject the faults and diagnose the run from the data alone. SPEC: "
        + _FAULT_HELP,
    )
    fault.add_argument("specs", metavar="SPEC", nargs="+", type=parse_fault, help="a fault")
    _job_options(fault, json=True, out=False)
    add_campaign_arguments(
        sub.add_parser(
            "campaign",
            help="a Monte-Carlo campaign (rates, delays, minimum detectable faults)",
            description="Monte-Carlo campaign of the SCARA diagnosis: healthy runs with "
            "parameters drawn inside their bounds, and the paper's faults over swept "
            "magnitudes and drawn onsets; rates, delays, minimum detectable faults. "
            "With --honest: the honest-plant study.",
        )
    )
    mon = sub.add_parser(
        "monitor",
        help="replay a simulated fault run through the online monitor, live",
        description="Simulate the drilling task with the faults of the SPECs (none: a "
        "healthy run) and replay it through the online monitor (bondgraph.monitor) block "
        "by block, in real time or --speed times faster, with a live view of |r|/a per ARR "
        "and the verdict (--no-plot: headless). Events (detected, isolated/ambiguous/"
        "unexplained, estimate) are printed as JSON lines on stdout. SPEC: " + _FAULT_HELP,
        epilog="examples:\n"
        f"  {_PROG} monitor bias:q2:0.001@6 --speed 10x\n"
        f"  {_PROG} monitor actuator:U2:-3@6 --speed max --no-plot --t-end 7.5",
        formatter_class=fmt,
    )
    mon.add_argument("specs", metavar="SPEC", nargs="*", type=parse_fault, help="a fault")
    mon.add_argument("--speed", default="1x", type=parse_speed, metavar="Nx",
                     help="replay speed: 1x (real time, default), 10x, ..., or max")
    mon.add_argument("--no-plot", action="store_true", help="headless: no live view")
    mon.add_argument("--t-end", type=float, default=None, metavar="T",
                     help="end of the run in seconds (default: the whole task)")
    mon.add_argument("--block", type=float, default=0.05, metavar="S",
                     help="seconds of samples per update and frame (default 0.05)")
    _job_options(mon, json=False, out=False)
    return p


def add_campaign_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of ``scara-fdi campaign`` to ``parser``.

    ``--runs N --seed S [--scheduler ADDR] [--out DIR] [--json] [--preset P]
    [--workers W] [--healthy H] [--format {csv,parquet}] [--honest] [--quiet]``.

    Parameters
    ----------
    parser : argparse.ArgumentParser

    Returns
    -------
    argparse.ArgumentParser
        ``parser``.

    Examples
    --------
    >>> p = add_campaign_arguments(argparse.ArgumentParser())
    >>> a = p.parse_args(["--runs", "4", "--json"])
    >>> a.runs, a.seed, a.json, a.out
    (4, 0, True, 'scara-fdi-campaign')
    """
    parser.add_argument("--runs", type=int, default=1000, help="number of runs (1000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of every draw (0)")
    parser.add_argument(
        "--scheduler",
        default=None,
        help="Dask scheduler address (tcp://host:8786); local processes if not",
    )
    parser.add_argument(
        "--out",
        default="scara-fdi-campaign",
        help="directory of the table and figures (./scara-fdi-campaign)",
    )
    parser.add_argument("--json", action="store_true", help="the report as JSON on stdout")
    parser.add_argument("--preset", choices=("paper", "catalog"), default="paper")
    parser.add_argument(
        "--workers", type=int, default=None, help="local worker processes (all cores)"
    )
    parser.add_argument(
        "--healthy",
        type=int,
        default=None,
        help="healthy runs (a fifth of --runs, at least 200 if it allows)",
    )
    parser.add_argument(
        "--format",
        choices=("csv", "parquet"),
        default="csv",
        help="table format (parquet needs pyarrow)",
    )
    parser.add_argument(
        "--honest",
        action="store_true",
        help="the honest-plant study instead: healthy runs inside the assumptions and with "
        "unmodelled effects (payload beyond its range, Coulomb friction, noise beyond the "
        "bounds, a discrete controller); --runs is then the number of runs per cell",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser

_SPEC = re.compile(
    r"^(?P<kind>bias|change|factor|actuator|actuator-gain):(?P<target>[A-Za-z_][A-Za-z0-9_]*)"
    r":(?P<value>[^@:]+)@(?P<time>[^@:]+)$"
)


def parse_fault(spec: str) -> Fault:
    """A fault from its command-line SPEC.

    ``bias:SENSOR:VALUE@T`` (a sensor bias), ``change:PARAM:DELTA@T`` and
    ``factor:PARAM:FACTOR@T`` (a parameter change), ``actuator:INPUT:OFFSET@T`` and
    ``actuator-gain:INPUT:GAIN@T`` (the plant receives ``GAIN * u`` or ``u + OFFSET``).

    Examples
    --------
    >>> parse_fault("bias:q2:0.001@6")
    SensorBias(sensor='q2', bias=0.001, at=6.0)
    >>> parse_fault("actuator-gain:U2:0.8@6")
    ActuatorFault(input='U2', offset=0.0, gain=0.8, at=6.0)
    >>> parse_fault("bias:q2@6")
    Traceback (most recent call last):
    ...
    argparse.ArgumentTypeError: bad fault SPEC 'bias:q2@6': use KIND:TARGET:VALUE@TIME ...
    """
    m = _SPEC.match(spec.strip())
    usage = (
        f"bad fault SPEC {spec!r}: use KIND:TARGET:VALUE@TIME with KIND one of bias, change, "
        "factor, actuator, actuator-gain (e.g. bias:q2:0.001@6)"
    )
    if m is None:
        raise argparse.ArgumentTypeError(usage)
    try:
        value, at = float(m["value"]), float(m["time"])
    except ValueError:
        raise argparse.ArgumentTypeError(usage) from None
    if not (math.isfinite(value) and math.isfinite(at)) or at < 0:
        raise argparse.ArgumentTypeError(
            f"bad fault SPEC {spec!r}: the value and the time must be finite, the time >= 0"
        )
    kind, target = m["kind"], m["target"]
    try:
        if kind == "bias":
            return SensorBias(target, value, at=at)
        if kind == "change":
            return ParameterChange(target, delta=value, at=at)
        if kind == "factor":
            return ParameterChange(target, factor=value, at=at)
        if kind == "actuator":
            return ActuatorFault(target, offset=value, at=at)
        return ActuatorFault(target, gain=value, at=at)
    except BondGraphError as exc:
        raise argparse.ArgumentTypeError(f"bad fault SPEC {spec!r}: {exc}") from None


class _Progress:
    """``[k/n] what ... 1.2 s`` lines on stderr; the timings are kept."""

    def __init__(self, total: int, stream: TextIO | None) -> None:
        self.total = total
        self.stream = stream
        self.count = 0
        self.timings: list[tuple[str, float]] = []

    def __call__(self, label: str, work: Callable[[], T]) -> T:
        self.count += 1
        if self.stream is not None:
            self.stream.write(f"[{self.count}/{self.total}] {label} ... ")
            self.stream.flush()
        start = time.perf_counter()
        try:
            value = work()
        except BaseException:
            if self.stream is not None:
                self.stream.write("failed\n")
                self.stream.flush()
            raise
        elapsed = time.perf_counter() - start
        self.timings.append((label, elapsed))
        if self.stream is not None:
            self.stream.write(f"{elapsed:.1f} s\n")
            self.stream.flush()
        return value

    def done(self) -> None:
        if self.stream is not None and self.timings:
            total = sum(t for _, t in self.timings)
            self.stream.write(f"[done] {total:.1f} s in all\n")
            self.stream.flush()


def parse_speed(text: str) -> float | None:
    """A replay speed: ``"10x"`` or ``"10"`` is 10, ``"realtime"`` 1, ``"max"`` None (no wait).

    Examples
    --------
    >>> parse_speed("10x"), parse_speed("realtime"), parse_speed("max")
    (10.0, 1.0, None)
    """
    t = text.strip().lower()
    if t == "max":
        return None
    if t in ("realtime", "real-time"):
        return 1.0
    try:
        v = float(t[:-1] if t.endswith("x") else t)
    except ValueError:
        v = math.nan
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a speed (10x, realtime or max)")
    return v


class _LiveView:
    """|r|/a of every ARR over the last seconds, and the verdict, in a matplotlib window."""

    def __init__(self, names: Sequence[str], span: float = 3.0) -> None:
        import matplotlib.pyplot as plt

        self.plt = plt
        self.names = list(names)
        self.span = span
        plt.ion()
        self.fig, self.ax = plt.subplots(figsize=(9, 4.5))
        self.ax.axhline(1.0, color="k", lw=0.8, ls="--")
        self.ax.set_xlabel("t (s)")
        self.ax.set_ylabel("|r| / a")
        self.ax.set_yscale("log")
        self.lines = {n: self.ax.plot([], [], lw=1, label=n)[0] for n in self.names}
        self.ax.legend(ncol=6, fontsize=7, loc="upper left")
        self.title = self.ax.set_title("monitoring: no alarm")
        self.t: list[float] = []
        self.q: dict[str, list[float]] = {n: [] for n in self.names}

    def add(self, block, verdict: str | None) -> None:
        keep = int(self.span / max(float(block.t[1] - block.t[0]), 1e-9)) \
            if len(block) > 1 else 3000
        self.t = (self.t + block.t.tolist())[-keep:]
        for n in self.names:
            a = np.maximum(block.thresholds[n], 1e-300)
            self.q[n] = (self.q[n] + (np.abs(block.residuals[n]) / a).tolist())[-keep:]
            self.lines[n].set_data(self.t, np.maximum(self.q[n], 1e-6))
        self.ax.set_xlim(max(0.0, self.t[-1] - self.span), max(self.t[-1], self.span))
        self.ax.set_ylim(1e-4, 1e2)
        if verdict:
            self.title.set_text(verdict)
        self.plt.pause(0.001)

    def close(self) -> None:
        self.plt.ioff()
        self.plt.show()


def monitor_main(args: argparse.Namespace, err: TextIO | None = None,
                 out: TextIO | None = None) -> int:
    """Run ``scara-fdi monitor`` with parsed ``args``: a simulated run replayed live.

    The run is simulated first (with the faults of ``args.specs``), then fed to
    :class:`bondgraph.monitor.Monitor` in blocks of ``args.block`` seconds, each block
    released when its last sample is due (``args.speed`` times real time; None: at once).
    Events go to ``out`` as JSON lines, the summary to ``err``.

    Examples
    --------
    >>> import io
    >>> args = _parser().parse_args(["monitor", "--speed", "max", "--no-plot", "--t-end",
    ...                              "0.05", "-q"])
    >>> monitor_main(args, out=io.StringIO())
    0
    """
    from bondgraph.monitor import Monitor
    from bondgraph.monitor.events import Verdict

    out = out or sys.stdout
    if args.t_end is not None and not args.t_end > 0:
        raise UsageError(f"--t-end must be positive, got {args.t_end}", f"{_PROG} monitor")
    if not args.block > 0:
        raise UsageError(f"--block must be positive, got {args.block}", f"{_PROG} monitor")
    faults = list(args.specs or [])
    progress = _Progress(6, err)
    system = _build_system(args.preset, progress, args.payload)
    what = ", ".join(map(_spec_text, faults)) or "no fault"
    run = progress(f"simulating the task ({what})",
                   lambda: system.run(faults, seed=args.seed, t_end=args.t_end))
    mon = progress("compiling the monitor", lambda: Monitor(system.arrs, dt=1.0 / system.rate))
    signals = run.signals()
    n = len(run.t)
    size = max(1, round(args.block * system.rate))
    view = None if args.no_plot else _LiveView(mon.names)
    verdict = None
    start = time.perf_counter()

    def replay() -> int:
        nonlocal verdict
        for a in range(0, n, size):
            block = {"t": run.t[a : a + size], **{k: v[a : a + size] for k, v in
                                                  signals.items()}}
            if args.speed is not None:  # wait until the block's last sample is due
                due = (float(block["t"][-1]) - float(run.t[0])) / args.speed
                time.sleep(max(0.0, due - (time.perf_counter() - start)))
            res = mon.update(block)
            for e in res.events:
                out.write(json.dumps(e.to_json(), allow_nan=False) + "\n")
                out.flush()
                if isinstance(e, Verdict):
                    verdict = f"{e.status}: {', '.join(e.faults) or 'no candidate'} " \
                              f"(alarm at {e.first_alarm_time:g} s)"
            if view is not None and len(res):
                view.add(res, verdict)
        mon.flush()
        return n

    pace = "as fast as possible" if args.speed is None else f"at {args.speed:g}x real time"
    progress(f"replaying {n} samples {pace}", replay)
    progress.done()
    if view is not None:
        view.close()
    return 0


def _spec_text(f: Fault) -> str:
    return f"{f.target} {f.magnitude:+g} at {f.at:g} s"


# -- the jobs ------------------------------------------------------------------------------


def _build_system(preset: str, progress: _Progress, payload: float | None = None):
    system = progress(
        f"building the SCARA model (preset {preset})",
        lambda: ScaraSystem(preset, payload=payload),
    )
    progress("deriving the ARRs and their BG-LFT thresholds", lambda: system.arrs)
    progress("compiling the simulator", lambda: system.simulator)
    return system


def _run_one(args: argparse.Namespace, err: TextIO | None, out: TextIO) -> int:
    faults = list(args.fault or [])
    faulty = bool(faults) or SCENARIOS[args.scenario] is not None
    progress = _Progress(4 + faulty, err)
    system = _build_system(args.preset, progress, args.payload)
    healthy = None
    if faulty:
        healthy = progress(
            "simulating the healthy run (for the tool-path deviation)",
            lambda: system.run([], seed=args.seed),
        )
    if faults:
        what = ", ".join(map(_spec_text, faults))
        res = progress(
            f"faults {what}: simulating and diagnosing",
            lambda: run_faults(
                system, faults, seed=args.seed, healthy=healthy, decoupled=not args.json
            ),
        )
    else:
        res = progress(
            f"scenario {args.scenario}: simulating and diagnosing",
            lambda: run_scenario(
                system, args.scenario, seed=args.seed, healthy=healthy, decoupled=not args.json
            ),
        )
    progress.done()
    if args.json:
        out.write(json.dumps(scenario_json(res), allow_nan=False) + "\n")
    else:
        scenario_report(system, res, out)
    return 0


def _main_job(args: argparse.Namespace, err: TextIO | None, out: TextIO) -> int:
    out_dir = Path(args.out if args.out is not None else DEFAULT_OUT)
    out_dir.mkdir(parents=True, exist_ok=True)  # fail before the work, not after it
    progress = _Progress(4 + len(SCENARIOS), err)
    system = _build_system(args.preset, progress, args.payload)
    healthy = progress(
        "scenario healthy: simulating and diagnosing",
        lambda: run_scenario(system, "healthy", seed=args.seed),
    )
    results: dict[str, ScenarioResult] = {"healthy": healthy}
    for name in (n for n in SCENARIOS if n != "healthy"):
        results[name] = progress(
            f"scenario {name}: simulating and diagnosing",
            lambda name=name: run_scenario(system, name, seed=args.seed, healthy=healthy.run),
        )
    write_figures = _lazy("write_figures")
    paths = progress(
        f"writing the figures to {out_dir}/", lambda: write_figures(results, system, out_dir)
    )
    progress.done()

    main_report(system, results, seed=args.seed, figures=paths, out_dir=out_dir, out=out)
    return 0


def campaign_main(args: argparse.Namespace) -> int:
    """Run ``scara-fdi campaign`` with parsed ``args``; returns the exit status.

    Writes the table (``campaign.csv``, or ``honest.csv`` with ``--honest``; ``.parquet``
    with ``--format parquet``) and the figures to ``--out``
    (:func:`robots.campaign.run_default_campaign`, :func:`robots.campaign.run_honest_study`),
    then prints the report as text or, with ``--json``, as JSON on stdout.  Errors (bad
    counts, a missing optional dependency) print one line ``scara-fdi: error: ...`` on
    stderr and give 2.

    Parameters
    ----------
    args : argparse.Namespace
        From a parser given the options by :func:`add_campaign_arguments`.

    Returns
    -------
    int

    Examples
    --------
    >>> args = add_campaign_arguments(argparse.ArgumentParser()).parse_args(["--runs", "0"])
    >>> campaign_main(args)
    2
    """
    campaign_text, run_default_campaign, run_honest_study = map(
        _lazy, ("campaign_text", "run_default_campaign", "run_honest_study")
    )
    try:
        if args.runs < 1:
            raise ValueError(f"--runs must be >= 1, got {args.runs}")
        if args.workers is not None and args.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {args.workers}")
        options = {
            "out": args.out,
            "fmt": args.format,
            "workers": args.workers,
            "scheduler": args.scheduler,
            "progress": not args.quiet,
        }
        if getattr(args, "honest", False):
            report = run_honest_study(args.runs, args.seed, args.preset, **options)
        else:
            report = run_default_campaign(
                args.runs, args.seed, args.preset, healthy=args.healthy, **options
            )
    except (ValueError, ImportError, OSError, BondGraphError) as exc:
        return report_error(_PROG, exc)
    print(json.dumps(report, indent=2) if args.json else campaign_text(report))
    return 0


def _job(args: argparse.Namespace) -> argparse.Namespace:
    """The parsed command line as one job: ``command`` and the options of the jobs.

    Without a subcommand the options given before it are the job's (the forms that keep
    working); after a subcommand they must follow it.
    """
    given = {k: getattr(args, f"top_{k}") for k in _LEGACY if getattr(args, f"top_{k}") is not None}
    if args.command is None:
        job = argparse.Namespace(**{**_LEGACY, **given})
        if job.fault and job.scenario is not None:
            raise UsageError("--fault and --scenario exclude each other", _PROG)
        one = job.scenario is not None or bool(job.fault)
        if job.json and not one:
            raise UsageError("--json needs --scenario or --fault (the main job prints tables)",
                             _PROG)
        if job.out is not None and one:
            raise UsageError("--out applies to the main job only (without --scenario/--fault)",
                             _PROG)
        job.command = "one" if one else "run"
        return job
    if given:
        opts = ", ".join("--" + k for k in given)
        raise UsageError(f"{opts}: give the options after the command {args.command!r}",
                         f"{_PROG} {args.command}")
    if args.command in ("campaign", "monitor"):
        return args
    job = argparse.Namespace(**{k: getattr(args, k, v) for k, v in _LEGACY.items()})
    job.command = "run"
    if args.command == "scenario":
        job.scenario, job.command = args.name, "one"
    elif args.command == "fault":
        job.fault, job.command = args.specs, "one"
    return job


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``scara-fdi``; returns the exit status.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default: ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 on a bad command line or a library error (one line on stderr).

    Examples
    --------
    >>> main(["--json"])
    2
    """
    out, err = sys.stdout, sys.stderr
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = _parser()

    def run(args: argparse.Namespace) -> int:
        job = _job(args)
        if job.command == "campaign":
            return campaign_main(job)
        if job.command == "monitor":
            return monitor_main(job, None if job.quiet else err, out)
        stream = None if job.quiet else err
        if job.command == "one":
            return _run_one(job, stream, out)
        return _main_job(job, stream, out)

    def parse() -> argparse.Namespace:
        args, extra = parser.parse_known_args(argv)
        if extra:  # argparse would blame the top level for a subcommand's stray arguments
            where = _PROG if args.command is None else f"{_PROG} {args.command}"
            raise UsageError(f"unrecognized arguments: {' '.join(extra)}", where)
        return args

    return run_command(_PROG, parse, run, errors=(BondGraphError, ValueError, OSError))


# imported on first use, not with this module (matplotlib alone costs ~0.3 s at start-up);
# still this module's attributes, as they were: robots.cli.write_figures and the rest
_LAZY = {
    "write_figures": "robots.figures",
    "campaign_text": "robots.campaign",
    "run_default_campaign": "robots.campaign",
    "run_honest_study": "robots.campaign",
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value


def _lazy(name: str) -> Any:
    """This module's ``name`` (a test may have replaced it), imported on first use."""
    return getattr(sys.modules[__name__], name)


if __name__ == "__main__":
    sys.exit(main())
