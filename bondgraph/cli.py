"""The ``bondgraph`` command line: ARRs, generated code and quick simulations of a model.

A model is named ``MODULE:FACTORY``: ``MODULE`` is a dotted module name importable from the
current directory (which is put on ``sys.path``) or the path of a ``.py`` file, and
``FACTORY`` a callable of that module that takes no arguments and returns a
:class:`~bondgraph.model.BondGraph`.

``bondgraph arrs MODULE:FACTORY [--json | --latex]``
    The ARRs (residual r, threshold a), the fault signature matrix with Mb and Ib, and the
    elements no ARR monitors.  ``--json`` prints the stable JSON schema (see
    :func:`arrs_to_json`); :func:`parse_expression` reads its expression strings back.
``bondgraph codegen MODULE:FACTORY --target {c,octave,python,fmu,fmu-plant} --out DIR [--tau T]``
    The residuals and thresholds as C99, Octave/MATLAB or standalone Python source, carrying
    the state-variable derivative filter of time constant ``T``.
``bondgraph simulate MODULE:FACTORY --t-end T --input NAME=VALUE ... [--out FILE.csv]``
    A run with constant inputs, written as CSV or summarised.
``bondgraph monitor MODULE:FACTORY --input FILE [--rate HZ] [--map SIGNAL=COLUMN ...]``
    A robot log (CSV, Parquet, ROS 2 bag) streamed through the online monitor
    (:mod:`bondgraph.monitor`): residuals, bounds and alarms to ``--out``, events as JSON
    lines on stdout.  ``--opcua opc.tcp://HOST:PORT --nodes map.toml`` reads a live OPC UA
    server instead (:mod:`bondgraph.monitor.opcua`).
``bondgraph isolability MODULE:FACTORY [--faults F ...] [--bank | --structural] [--json]``
    The isolability matrix over the ARRs, the ARR bank or the structure
    (:mod:`bondgraph.isolability`).
``bondgraph sensors MODULE:FACTORY --candidates FILE [--faults F ...] [--json]``
    The cheapest added sensors that isolate the faults (:mod:`bondgraph.placement`).

Errors (a bad command line, an unusable ``MODULE:FACTORY``, a factory that does not
return a bond graph, any :class:`~bondgraph.errors.BondGraphError` or
:class:`~codegen.errors.CodegenError`) print one line ``bondgraph: error: ...`` on stderr
and exit with status 2 (:mod:`bondgraph.cliutil`); a bad command line ends with
``(see bondgraph [COMMAND] --help)``.

Examples
--------
>>> main(["arrs", "examples/dc_motor.py:dc_motor_joint"])  # doctest: +ELLIPSIS
2 ARR(s) of dc_motor_joint
<BLANKLINE>
ARR1 (on je)
  r = -K*omega(t) - La*Derivative(i(t), t) - Ra*i(t) + U(t)
...
Not monitored: none
0
"""

from __future__ import annotations

import argparse
import csv
import importlib
import importlib.util
import json
import os
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import sympy as sp

from bondgraph.arr import ARRSet
from bondgraph.cliutil import ArgumentParser, CLIError, run_command
from bondgraph.elements import t as time_symbol
from bondgraph.errors import BondGraphError
from bondgraph.model import BondGraph
from codegen.errors import CodegenError

__all__ = [
    "CLIError",
    "arrs_to_json",
    "arrs_to_text",
    "compile_codegen",
    "load_factory",
    "main",
    "parse_expression",
]

PROG = "bondgraph"


# --------------------------------------------------------------------------------------
# Loading a model
# --------------------------------------------------------------------------------------


def _import_file(path: Path) -> ModuleType:
    name = path.stem
    if not name.isidentifier():
        name = "bondgraph_cli_model"
    loaded = sys.modules.get(name)
    if loaded is not None:
        known = getattr(loaded, "__file__", None)
        if known and Path(known).resolve() == path.resolve():
            return loaded  # already imported (e.g. from examples/ on sys.path)
        name = f"bondgraph_cli_{name}"  # never replace an unrelated module
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        raise CLIError(f"cannot import {str(path)!r} as a Python module")
    module = importlib.util.module_from_spec(spec)
    folder = str(path.resolve().parent)
    if folder not in sys.path:  # sibling imports of the model file
        sys.path.insert(0, folder)
    sys.modules[name] = module  # dataclasses and pickling look the module up
    try:
        spec.loader.exec_module(module)
    except BaseException:
        sys.modules.pop(name, None)
        raise
    return module


def load_factory(spec: str) -> BondGraph:
    """Import ``MODULE:FACTORY``, call the factory and return its bond graph.

    Parameters
    ----------
    spec : str
        ``MODULE:FACTORY`` with ``MODULE`` a dotted module name importable from the current
        directory, or a path to a ``.py`` file.

    Returns
    -------
    BondGraph

    Raises
    ------
    CLIError
        A malformed spec, a module that cannot be imported, a missing or non-callable
        factory, a factory that fails or returns something other than a BondGraph.

    Examples
    --------
    >>> load_factory("examples/dc_motor.py:dc_motor_joint")
    BondGraph('dc_motor_joint': 13 elements, 12 bonds)
    """
    module_name, sep, factory_name = spec.rpartition(":")
    if not sep or not module_name or not factory_name:
        raise CLIError(f"{spec!r} is not MODULE:FACTORY (e.g. examples/dc_motor.py:dc_motor_joint)")
    if not factory_name.isidentifier():
        raise CLIError(f"{spec!r}: the factory {factory_name!r} is not a Python name")
    path = Path(module_name)
    try:
        if module_name.endswith(".py") or os.sep in module_name or "/" in module_name:
            if not path.is_file():
                raise CLIError(f"{spec!r}: no such file {module_name!r}")
            module = _import_file(path)
        else:
            cwd = os.getcwd()
            if cwd not in sys.path:
                sys.path.insert(0, cwd)
            module = importlib.import_module(module_name)
    except CLIError:
        raise
    except ModuleNotFoundError as exc:
        raise CLIError(f"{spec!r}: cannot import module {module_name!r}: {exc}") from exc
    except Exception as exc:
        raise CLIError(
            f"{spec!r}: importing {module_name!r} failed: {type(exc).__name__}: {exc}"
        ) from exc
    factory = getattr(module, factory_name, None)
    if factory is None:
        raise CLIError(f"{spec!r}: module {module_name!r} has no attribute {factory_name!r}")
    if not callable(factory):
        raise CLIError(f"{spec!r}: {factory_name!r} is not callable")
    try:
        bg = factory()
    except BondGraphError:
        raise
    except Exception as exc:
        raise CLIError(
            f"{spec!r}: calling {factory_name}() failed: {type(exc).__name__}: {exc}"
        ) from exc
    if not isinstance(bg, BondGraph):
        raise CLIError(f"{spec!r}: {factory_name}() returned {type(bg).__name__}, not a BondGraph")
    return bg


# --------------------------------------------------------------------------------------
# ARRs as text, LaTeX and JSON
# --------------------------------------------------------------------------------------


def arrs_to_text(arrs: ARRSet) -> str:
    """A readable listing: every ARR, the signature table, the unmonitored elements.

    Parameters
    ----------
    arrs : ARRSet

    Returns
    -------
    str
    """
    lines = [f"{len(arrs)} ARR(s) of {arrs.model}", ""]
    for a in arrs:
        lines.append(f"{a.name} (on {a.junction})")
        lines.append(f"  r = {a.residual}")
        lines.append(f"  a = {a.threshold}")
        if a.threshold_low != -a.threshold or a.threshold_high != a.threshold:
            lines.append(f"  {a.threshold_low} <= r <= {a.threshold_high}")
        if a.first_order:
            lines.append("  (first-order bound)")
        lines.append("")
    lines.append("Fault signature matrix (Mb: detectable, Ib: isolable)")
    lines.append(arrs.signature.table())
    lines.append("")
    lines.append("Not monitored: " + (", ".join(arrs.unmonitored) or "none"))
    if arrs.non_redundant_sensors:
        lines.append("Sensors without an ARR: " + ", ".join(arrs.non_redundant_sensors))
    return "\n".join(lines)


def _arrs_to_latex(arrs: ARRSet) -> str:
    body = [rf"% ARRs of {arrs.model}"]
    for a in arrs:
        body.append(rf"\[ {a.to_latex()} \]")
    body.append(r"% fault signature matrix with M_b (detectable) and I_b (isolable)")
    body.append(rf"\[ {arrs.signature.to_latex()} \]")
    return "\n".join(body)


def arrs_to_json(arrs: ARRSet) -> dict[str, Any]:
    """The ARR set in the stable JSON schema (``docs/cli.md``).

    ``{"model", "arrs": [{"name", "residual", "threshold", "signals", "parameters",
    "sensitive_to"}], "signature": {"faults", "arrs", "matrix", "detectable",
    "isolable"}}``.  Each ARR also carries ``"junction"``, ``"threshold_low"``,
    ``"threshold_high"`` (the interval form), ``"values"`` (a number for every parameter
    and bound symbol) and ``"first_order"``; the top level ``"unmonitored"`` and
    ``"non_redundant_sensors"``.  Expressions are ``str(expr)``: read them back with
    :func:`parse_expression`.

    Parameters
    ----------
    arrs : ARRSet

    Returns
    -------
    dict
        Plain JSON-serialisable data.

    Examples
    --------
    >>> doc = arrs_to_json(load_factory("examples/dc_motor.py:dc_motor_joint").arrs())
    >>> doc["arrs"][0]["residual"]
    '-K*omega(t) - La*Derivative(i(t), t) - Ra*i(t) + U(t)'
    >>> doc["signature"]["matrix"][0]
    [1, 1, 1, 1, 0, 0, 0, 0, 1, 1]
    """
    sig = arrs.signature
    out_arrs = []
    for a in arrs:
        out_arrs.append(
            {
                "name": a.name,
                "residual": str(a.residual),
                "threshold": str(a.threshold),
                "signals": list(a.signals),
                "parameters": [str(p) for p in a.parameters],
                "sensitive_to": list(a.sensitive_to),
                "junction": a.junction,
                "threshold_low": str(a.threshold_low),
                "threshold_high": str(a.threshold_high),
                "values": {str(k): float(v) for k, v in a.values.items()},
                "first_order": bool(a.first_order),
            }
        )
    return {
        "model": arrs.model,
        "arrs": out_arrs,
        "signature": {
            "faults": list(sig.fault_names),
            "arrs": list(sig.arrs),
            "matrix": [list(row) for row in sig.matrix],
            "detectable": dict(sig.detectable),
            "isolable": dict(sig.isolable),
        },
        "unmonitored": list(arrs.unmonitored),
        "non_redundant_sensors": list(arrs.non_redundant_sensors),
    }


def parse_expression(text: str, arr: Mapping[str, Any]) -> sp.Expr:
    """Read an expression string of :func:`arrs_to_json` back into sympy.

    Plain ``sympy.sympify`` misreads these strings: sympy's own names (``N``, ``I``, ``E``,
    ``S``, ``Q``, ``O``, ``beta``, ``gamma`` ...) shadow parameters and signals of the same
    name, and the library's time symbol is ``Symbol("t", real=True)``.  This passes
    ``sympify`` a ``locals`` mapping built from the ARR record: ``t`` the real time symbol,
    each name of ``"signals"`` a ``Function``, each name of ``"parameters"`` and of
    ``"values"`` a ``Symbol``.

    Parameters
    ----------
    text : str
        ``"residual"``, ``"threshold"``, ``"threshold_low"`` or ``"threshold_high"``.
    arr : mapping
        The ARR's JSON record (its ``"signals"``, ``"parameters"``, ``"values"``).

    Returns
    -------
    sympy.Expr
        Equal (``==``) to the library's expression.

    Examples
    --------
    >>> rec = {"signals": ["omega"], "parameters": ["N"], "values": {}}
    >>> parse_expression("N**2*Derivative(omega(t), t)", rec)
    N**2*Derivative(omega(t), t)
    """
    names: dict[str, Any] = {"t": time_symbol}
    for name in list(arr.get("parameters", ())) + list(arr.get("values", {})):
        names[name] = sp.Symbol(name)
    for name in arr.get("signals", ()):
        names[name] = sp.Function(name)
    return sp.sympify(text, locals=names)


# --------------------------------------------------------------------------------------
# codegen
# --------------------------------------------------------------------------------------


def compile_codegen(arrs: ARRSet, tau: float | None = None):
    """The ARR set's ExpressionSet and the derivative filter the generated code carries.

    The filter is ``StateVariableFilter(tau, order)`` with ``order = max(2, m + 1)`` for the
    highest derivative order ``m`` of the residuals; the derivative noise bounds are the
    sensor bounds times the filter's gains ``||h_{s^k F}||_1``.

    Parameters
    ----------
    arrs : ARRSet
    tau : float, optional
        Filter time constant (s); default :data:`codegen.filters.DEFAULT_TAU`.

    Returns
    -------
    (ExpressionSet, StateVariableFilter)
    """
    from bondgraph.evaluation import compile_arrs
    from codegen.filters import DEFAULT_TAU, StateVariableFilter

    max_order = max((k for a in arrs for k in a.derivative_orders.values()), default=0)
    est = StateVariableFilter(tau=DEFAULT_TAU if tau is None else tau, order=max(2, max_order + 1))
    gains = {k: est.noise_gain(k) for k in range(max_order + 1)}
    return compile_arrs(arrs, gains), est


# --------------------------------------------------------------------------------------
# Sub-commands
# --------------------------------------------------------------------------------------


def _cmd_arrs(args: argparse.Namespace) -> int:
    arrs = load_factory(args.model).arrs()
    if args.json:
        print(json.dumps(arrs_to_json(arrs), indent=2))
    elif args.latex:
        print(_arrs_to_latex(arrs))
    else:
        print(arrs_to_text(arrs))
    return 0


def _cmd_codegen(args: argparse.Namespace) -> int:
    from codegen import write_target

    if args.target in ("fmu", "fmu-plant"):  # FMI export: bondgraph/fmi.py
        from bondgraph.fmi import run_fmu_target

        return run_fmu_target(args, load_factory(args.model), compile_codegen)

    if args.tau is not None and not args.tau > 0:
        raise CLIError(f"--tau must be positive, got {args.tau}")
    arrs = load_factory(args.model).arrs()
    es, est = compile_codegen(arrs, args.tau)
    paths = write_target(args.target, es, args.out, estimator=est)
    print(
        f"{arrs.model}: {len(arrs)} ARR(s) as {args.target}, filter tau = {est.tau:g} s, "
        f"order {est.order}"
    )
    for p in paths:
        print(p)
    return 0


def _parse_inputs(items: Sequence[str]) -> dict[str, float]:
    out: dict[str, float] = {}
    for item in items:
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise CLIError(f"--input {item!r} is not NAME=VALUE")
        try:
            out[name] = float(value)
        except ValueError:
            raise CLIError(f"--input {item!r}: {value!r} is not a number") from None
    return out


def _cmd_simulate(args: argparse.Namespace) -> int:
    from bondgraph.simulate import simulate

    if not args.t_end > 0:
        raise CLIError(f"--t-end must be positive, got {args.t_end}")
    if not args.rate > 0:
        raise CLIError(f"--rate must be positive, got {args.rate}")
    bg = load_factory(args.model)
    inputs = _parse_inputs(args.input or [])
    run = simulate(bg, t_end=args.t_end, inputs=inputs, rate=args.rate, seed=args.seed)
    measured = sorted(run.measured)
    given = [n for n in sorted(run.inputs) if n not in run.measured]
    if args.out is not None:
        out = Path(args.out)
        if out.parent and not out.parent.exists():
            out.parent.mkdir(parents=True, exist_ok=True)
        with out.open("w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["t", *measured, *given])
            cols = [run.t] + [run.measured[n] for n in measured] + [run.inputs[n] for n in given]
            for row in zip(*cols, strict=True):
                w.writerow([repr(float(v)) for v in row])
        print(f"{run.model}: {len(run.t)} samples, columns t, {', '.join(measured + given)}")
        print(out)
        return 0
    print(repr(run))
    width = max((len(n) for n in measured + given), default=4)
    print(f"  {'signal':<{width}} {'first':>12} {'last':>12} {'min':>12} {'max':>12}")
    for kind, names, data in (("", measured, run.measured), (" (input)", given, run.inputs)):
        for n in names:
            y = data[n]
            print(
                f"  {n:<{width}} {y[0]:12.6g} {y[-1]:12.6g} {y.min():12.6g} {y.max():12.6g}{kind}"
            )
    return 0


def _parse_map(items: Sequence[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        name, sep, column = item.partition("=")
        if not sep or not name.strip() or not column.strip():
            raise CLIError(f"--map {item!r} is not SIGNAL=COLUMN (or SIGNAL=/topic.field)")
        out[name.strip()] = column.strip()
    return out


def _parse_persistence(text: str | None):
    if text is None:
        return None
    k, sep, n = text.partition("/")
    try:
        return (int(k), int(n)) if sep else None
    except ValueError:
        pass
    raise CLIError(f"--persistence {text!r} is not K/N (K alarms in N samples)")


def _cmd_monitor(args: argparse.Namespace) -> int:
    if args.opcua is not None:
        from bondgraph.monitor.opcua import run_cli

        return run_cli(args, load_factory(args.model).arrs(),
                       _parse_persistence(args.persistence))
    if args.nodes is not None or args.duration is not None:
        raise CLIError("--nodes and --duration go with --opcua")
    from bondgraph.monitor import Monitor
    from bondgraph.monitor.sources import read_blocks, sample_time, stream

    if args.tau is not None and not args.tau > 0:
        raise CLIError(f"--tau must be positive, got {args.tau}")
    arrs = load_factory(args.model).arrs()
    mapping = _parse_map(args.map or [])
    if not args.block >= 1:
        raise CLIError(f"--block must be at least 1, got {args.block}")
    signals = sorted({n for a in arrs for n in a.signals})  # what the ARRs read
    blocks = read_blocks(args.input, signals, mapping=mapping, rate=args.rate,
                         block=args.block)
    first = next(blocks, None)
    if first is None:
        raise CLIError(f"{args.input!r} holds no sample")
    dt = sample_time(first[1]["t"], args.rate)
    mon = Monitor(arrs, dt=dt, tau=args.tau, persistence=_parse_persistence(args.persistence),
                  diagnose=not args.no_diagnosis)
    names = mon.names
    counts = dict.fromkeys(names, 0)
    events: list[dict[str, Any]] = []
    out_fh = None
    writer = None
    if args.out is not None:
        out = Path(args.out)
        if out.parent and not out.parent.exists():
            out.parent.mkdir(parents=True, exist_ok=True)
        out_fh = out.open("w", newline="")
        writer = csv.writer(out_fh)
        writer.writerow(["t", *(f"{a}_{q}" for a in names for q in ("r", "lo", "hi", "alarm"))])

    def on_block(block) -> None:
        for a in names:
            counts[a] += int(block.alarms[a].sum())
        if writer is not None:
            cols = [block.t]
            for a in names:
                cols += [block.residuals[a], block.lower[a], block.upper[a],
                         block.alarms[a].astype(int)]
            for row in zip(*cols, strict=True):
                # the alarm (every fourth column after t) as 0/1, the numbers exactly
                writer.writerow(
                    [str(int(v)) if j and j % 4 == 0 else repr(float(v))
                     for j, v in enumerate(row)]
                )

    def on_event(e) -> None:
        record = e.to_json()
        events.append(record)
        print(json.dumps(record), flush=True)

    def chained():
        yield first
        yield from blocks

    try:
        fed = stream(mon, chained(), gaps=args.gaps, on_block=on_block, on_event=on_event)
    finally:
        if out_fh is not None:
            out_fh.close()
    verdicts = [e for e in events if e["event"] in ("isolated", "ambiguous", "unexplained")]
    summary = {
        "event": "end",
        "model": arrs.model,
        "samples": fed,
        "dt": dt,
        "alarms": counts,
        # the last verdict; without one, "detected" (no diagnosis, or not yet) or "healthy"
        "verdict": verdicts[-1]["event"] if verdicts else
        ("detected" if any(counts.values()) else "healthy"),
        "gaps": sum(e["event"] == "gap" for e in events),
    }
    if args.json:
        print(json.dumps(summary))
    else:
        fired = ", ".join(f"{a} ({c})" for a, c in counts.items() if c) or "none"
        print(f"{arrs.model}: {fed} samples at {1 / dt:g} Hz, alarms: {fired}, verdict: "
              f"{summary['verdict']}", file=sys.stderr)
        if args.out is not None:
            print(args.out, file=sys.stderr)
    return 0


# --------------------------------------------------------------------------------------
# Parser and entry point
# --------------------------------------------------------------------------------------

_MODEL_HELP = (
    "the model: MODULE:FACTORY, MODULE a dotted module importable from the current "
    "directory or a path to a .py file, FACTORY a function taking no arguments that "
    "returns a BondGraph"
)


def _parser() -> argparse.ArgumentParser:
    fmt = argparse.RawDescriptionHelpFormatter
    p = ArgumentParser(
        prog=PROG,
        description="Model-based fault diagnosis with bond graphs: ARRs with BG-LFT "
        "thresholds, fault signatures, generated code, simulation.",
        epilog="examples:\n"
        "  bondgraph arrs examples/dc_motor.py:dc_motor_joint\n"
        "  bondgraph arrs examples/dc_motor.py:dc_motor_joint --json\n"
        "  bondgraph codegen examples/dc_motor.py:dc_motor_joint --target c --out gen/\n"
        "  bondgraph simulate examples/dc_motor.py:dc_motor_joint --t-end 2 --input U=24\n"
        "\nerrors print one line 'bondgraph: error: ...' on stderr and exit with status 2.",
        formatter_class=fmt,
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    a = sub.add_parser(
        "arrs",
        help="derive and print the ARRs, thresholds and fault signature matrix",
        description="Derive the ARRs of the model (residual r, BG-LFT threshold a), the "
        "fault signature matrix with Mb (detectable) and Ib (isolable), and the elements "
        "that no ARR monitors.",
        epilog="examples:\n"
        "  bondgraph arrs examples/dc_motor.py:dc_motor_joint\n"
        "  bondgraph arrs mypkg.models:two_tanks --latex\n"
        "  bondgraph arrs examples/dc_motor.py:dc_motor_joint --json > arrs.json\n"
        "\nJSON: {model, arrs: [{name, residual, threshold, signals, parameters,\n"
        "sensitive_to, junction, threshold_low, threshold_high, values, first_order}],\n"
        "signature: {faults, arrs, matrix, detectable, isolable}, unmonitored,\n"
        "non_redundant_sensors}; read expressions back with\n"
        "bondgraph.cli.parse_expression(text, record) (docs/cli.md).",
        formatter_class=fmt,
    )
    a.add_argument("model", metavar="MODULE:FACTORY", help=_MODEL_HELP)
    form = a.add_mutually_exclusive_group()
    form.add_argument("--json", action="store_true", help="print JSON (the stable schema)")
    form.add_argument("--latex", action="store_true", help="print LaTeX")
    a.set_defaults(run=_cmd_arrs)

    c = sub.add_parser(
        "codegen",
        help="write the residuals and thresholds as C, Octave or Python source",
        description="Compile the model's ARR set (residuals r_ARRk, bounds lo_ARRk, hi_ARRk, "
        "a_ARRk) and write it as source code carrying the state-variable derivative filter "
        "F(s) = 1/(tau s + 1)^n, n = max(2, highest derivative order + 1).",
        epilog="examples:\n"
        "  bondgraph codegen examples/dc_motor.py:dc_motor_joint --target c --out gen/\n"
        "  bondgraph codegen examples/dc_motor.py:dc_motor_joint --target python "
        "--out gen/ --tau 0.02",
        formatter_class=fmt,
    )
    c.add_argument("model", metavar="MODULE:FACTORY", help=_MODEL_HELP)
    c.add_argument(
        "--target", required=True, choices=["c", "octave", "python", "fmu", "fmu-plant"],
        help="fmu: the residual generator as a Co-Simulation FMU; fmu-plant: the bond graph's "
        "state equations as a Model-Exchange FMU (docs/fmi.md)",
    )
    c.add_argument("--fmi", type=int, choices=[2, 3], default=2, help="FMI version (fmu targets)")
    c.add_argument("--dt", type=float, default=1e-3, metavar="DT",
                   help="sample time of the fmu target in seconds (default 0.001)")
    c.add_argument("--out", required=True, metavar="DIR", help="output directory (created)")
    c.add_argument(
        "--tau",
        type=float,
        default=None,
        metavar="T",
        help="filter time constant in seconds (default 0.01)",
    )
    c.set_defaults(run=_cmd_codegen)

    s = sub.add_parser(
        "simulate",
        help="simulate with constant inputs; write a CSV or print a summary",
        description="Simulate the model from rest with constant inputs and sample its "
        "sensors (with bounded noise when they have an error bound). With --out, write "
        "a CSV with columns t, the measured signals, then the inputs; otherwise print the "
        "first, last, min and max of each signal.",
        epilog="examples:\n"
        "  bondgraph simulate examples/dc_motor.py:dc_motor_joint --t-end 2 --input U=24\n"
        "  bondgraph simulate examples/dc_motor.py:dc_motor_joint --t-end 5 --input U=24 "
        "--rate 500 --out run.csv",
        formatter_class=fmt,
    )
    s.add_argument("model", metavar="MODULE:FACTORY", help=_MODEL_HELP)
    s.add_argument("--t-end", type=float, required=True, metavar="T", help="end time (s)")
    s.add_argument(
        "--input",
        action="append",
        metavar="NAME=VALUE",
        help="a constant input (repeat for several)",
    )
    s.add_argument(
        "--rate", type=float, default=1000.0, metavar="R", help="sampling rate in Hz (default 1000)"
    )
    s.add_argument("--seed", type=int, default=0, help="seed of the sensor noise (default 0)")
    s.add_argument("--out", default=None, metavar="FILE.csv", help="write the samples as CSV")
    s.set_defaults(run=_cmd_simulate)

    m = sub.add_parser(
        "monitor",
        help="stream a robot log (CSV, Parquet, ROS 2 bag) through the online monitor",
        description="Read the log block by block and feed it to the online monitor "
        "(bondgraph.monitor.Monitor, derivative-free filter): it gives the residuals, "
        "bounds and alarms batch evaluation gives on the whole file, and diagnoses a "
        "fault on detection. Events (detected, isolated/ambiguous/unexplained, estimate, "
        "gap) are printed as JSON lines on stdout; --out writes t and <ARR>_r, <ARR>_lo, "
        "<ARR>_hi, <ARR>_alarm per sample.",
        epilog="examples:\n"
        "  bondgraph monitor examples/dc_motor.py:dc_motor_joint --input run.csv "
        "--out results.csv\n"
        "  bondgraph monitor examples/dc_motor.py:dc_motor_joint --input log.parquet "
        "--map i=current --map omega=speed\n"
        "  bondgraph monitor examples/dc_motor.py:dc_motor_joint --input bag/ "
        "--map U=/cmd.data --map i=/motor.effort[0] --map omega=/motor.velocity[0]\n"
        "  bondgraph monitor examples/dc_motor.py:dc_motor_joint --opcua "
        "opc.tcp://plc:4840 --nodes map.toml --json\n"
        "\nCSV and Parquet: a column t (or --rate) and one column per signal (named as "
        "the signal, or\n--map SIGNAL=COLUMN); ROS 2 bags (sqlite3, MCAP): --map "
        "SIGNAL=/topic.field for every signal.",
        formatter_class=fmt,
    )
    m.add_argument("model", metavar="MODULE:FACTORY", help=_MODEL_HELP)
    src = m.add_mutually_exclusive_group(required=True)
    src.add_argument("--input", metavar="FILE",
                     help="the log: .csv, .parquet, or a ROS 2 bag (directory, .db3, .mcap)")
    src.add_argument("--opcua", metavar="opc.tcp://HOST:PORT",
                     help="a live OPC UA server (the [opcua] extra): subscribe to the "
                     "signals' variables, publish the results (docs/monitor.md)")
    m.add_argument("--nodes", metavar="MAP.toml",
                   help="with --opcua: the node id of every signal, where to publish")
    m.add_argument("--duration", type=float, default=None, metavar="S",
                   help="with --opcua: stop after S seconds (default: run until interrupted)")
    m.add_argument("--rate", type=float, default=None, metavar="HZ",
                   help="sampling rate (default: from the first two time stamps)")
    m.add_argument("--map", action="append", metavar="SIGNAL=COLUMN",
                   help="the column (CSV, Parquet) or /topic.field (bag) of a signal")
    m.add_argument("--out", default=None, metavar="FILE.csv",
                   help="write t, <ARR>_r, <ARR>_lo, <ARR>_hi, <ARR>_alarm per sample")
    m.add_argument("--json", action="store_true", help="print the summary as a JSON line")
    m.add_argument("--gaps", choices=["error", "skip"], default="error",
                   help="a NaN or a time-stamp jump: an error (default), or a reported gap "
                   "after which the filters restart")
    m.add_argument("--tau", type=float, default=None, metavar="T",
                   help="filter time constant in seconds (default 10 sample periods)")
    m.add_argument("--persistence", default=None, metavar="K/N",
                   help="an alarm needs K raw alarms in N samples (default off)")
    m.add_argument("--no-diagnosis", action="store_true",
                   help="detection only: no diagnosis on alarm")
    m.add_argument("--block", type=int, default=1000, metavar="N",
                   help="samples per block read (default 1000)")
    m.set_defaults(run=_cmd_monitor)

    iso = sub.add_parser(
        "isolability",
        help="detectability and isolability of the faults (ARRs, bank or structure)",
        description="The isolability matrix (x: the row's fault can be told from the "
        "column's), detectability and isolability of each fault, over the default ARRs, "
        "the whole ARR bank (--bank) or the equations' structure (--structural).",
        formatter_class=fmt,
    )
    iso.add_argument("model", metavar="MODULE:FACTORY", help=_MODEL_HELP)
    iso.add_argument("--faults", nargs="+", metavar="FAULT", help="the faults to compare")
    which = iso.add_mutually_exclusive_group()
    which.add_argument("--bank", action="store_true", help="over every ARR of the bank")
    which.add_argument("--structural", action="store_true", help="from the structure alone")
    iform = iso.add_mutually_exclusive_group()
    iform.add_argument("--json", action="store_true", help="print JSON")
    iform.add_argument("--latex", action="store_true", help="print LaTeX")
    iso.set_defaults(run=_cmd_isolability)

    sen = sub.add_parser(
        "sensors",
        help="the cheapest sets of added sensors that make the faults isolable",
        description="Exact minimal-cost sensor placement: the candidate sensors (a JSON "
        "or TOML file), the sets of least cost that detect and isolate the faults.",
        formatter_class=fmt,
    )
    sen.add_argument("model", metavar="MODULE:FACTORY", help=_MODEL_HELP)
    sen.add_argument("--candidates", required=True, metavar="FILE",
                     help="candidate sensors: JSON or TOML (docs/isolability.md)")
    sen.add_argument("--faults", nargs="+", metavar="FAULT",
                     help="the faults to detect and isolate (default all)")
    sen.add_argument("--detect-only", action="store_true", help="detection only")
    sen.add_argument("--json", action="store_true", help="print JSON")
    sen.set_defaults(run=_cmd_sensors)
    return p


def _cmd_isolability(args: argparse.Namespace) -> int:
    from bondgraph.isolability import isolability_command

    return isolability_command(args, load_factory)


def _cmd_sensors(args: argparse.Namespace) -> int:
    from bondgraph.placement import sensors_command

    return sensors_command(args, load_factory)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the ``bondgraph`` command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0 on success, 2 on an error, reported as one line ``bondgraph: error: ...`` on
        stderr (:mod:`bondgraph.cliutil`, the convention ``scara-fdi`` shares).
    """
    parser = _parser()

    def run(args: argparse.Namespace) -> int:
        job: Callable[[argparse.Namespace], int] = args.run
        return job(args)

    return run_command(
        PROG,
        lambda: parser.parse_args(None if argv is None else list(argv)),
        run,
        errors=(BondGraphError, CodegenError, OSError),
    )
