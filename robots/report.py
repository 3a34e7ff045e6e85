"""The text and JSON reports of the SCARA's fault diagnosis (what ``scara-fdi`` prints).

:func:`scenario_report` prints one scenario (detection table, isolation and estimation, the
payload line), :func:`main_report` the main job (every ARR, all scenarios, the comparison
with the paper's decoupled ARRs), :func:`scenario_json` is the JSON object of
``scara-fdi scenario NAME --json`` and :func:`format_expression` writes an ARR in plain
text.

Examples
--------
>>> t = sp.Symbol("t")
>>> print(format_expression(sp.Symbol("Ra") * sp.Function("i")(t), ""))
Ra*i
"""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Sequence
from pathlib import Path
from typing import Any, TextIO

import sympy as sp

from robots.scenarios import FAULT_TIME, SCENARIOS, ScenarioResult
from robots.system import ScaraSystem

__all__ = ["format_expression", "main_report", "scenario_json", "scenario_report"]

_WIDTH = 100
_UNITS = {
    "i": "A",
    "omega": "rad/s",
    "q": "rad",
    "Ra": "ohm",
    "La": "H",
    "K": "N m/A",
    "Jm": "kg m^2",
    "fm": "N m s/rad",
    "U": "V",
}
_KIND_NAMES = {"sensor": "sensor bias", "parameter": "parameter change", "actuator": "actuator"}

# -- formatting ----------------------------------------------------------------------------

_DERIV = re.compile(r"Derivative\((\w+)\(t\), t\)")
_DERIV2 = re.compile(r"Derivative\((\w+)\(t\), \(t, (\d+)\)\)")
_SIGNAL = re.compile(r"\b(\w+)\(t\)")


def format_expression(expr: sp.Expr, indent: str = "    ", width: int = _WIDTH) -> str:
    """An ARR expression in plain text, wrapped to ``width`` between its additive terms.

    Signals are written without their ``(t)`` and derivatives as ``d(x)/dt``; ``sympy.sympify``
    does not read this form back (use ``bondgraph arrs --json`` for that).

    Parameters
    ----------
    expr : sympy.Expr
    indent : str
        Prefix of every line.
    width : int
        Line width.

    Returns
    -------
    str

    Examples
    --------
    >>> t = sp.Symbol("t")
    >>> i, U = sp.Function("i")(t), sp.Function("U")(t)
    >>> print(format_expression(U - sp.Symbol("Ra") * i - sp.Symbol("La") * i.diff(t), ""))
    -La*d(i)/dt - Ra*i + U
    >>> print(format_expression(U - sp.Symbol("Ra") * i - sp.Symbol("La") * i.diff(t), "",
    ...                         width=20))
    -La*d(i)/dt - Ra*i
    + U
    """
    room = max(20, width - len(indent))
    lines: list[str] = []
    line = ""
    for k, term in enumerate(sp.Add.make_args(sp.sympify(expr))):
        negative = term.could_extract_minus_sign()
        text = _plain(-term if negative else term)
        piece = (
            ("-" if negative else "") + text if k == 0 else (("- " if negative else "+ ") + text)
        )
        if line and len(line) + 1 + len(piece) > room:
            lines.append(line)
            line = ""
        if not line and len(piece) > room:  # a term longer than a line: break inside it
            cut = textwrap.wrap(piece, width=room, subsequent_indent="    ", break_on_hyphens=False)
            lines.extend(cut[:-1])
            line = cut[-1]
            continue
        line = f"{line} {piece}" if line else piece
    if line:
        lines.append(line)
    return "\n".join(indent + ln for ln in lines)


def _plain(expr: sp.Expr) -> str:
    s = sp.sstr(expr)
    s = _DERIV2.sub(lambda m: f"d{m.group(2)}({m.group(1)})/dt{m.group(2)}", s)
    s = _DERIV.sub(r"d(\1)/dt", s)
    return _SIGNAL.sub(r"\1", s)


def _unit(name: str) -> str:
    return _UNITS.get(name.rstrip("0123456789"), "")


def _num(x: float | None, fmt: str = ".3g") -> str:
    return "-" if x is None else format(x, fmt)


def _rel_time(t: float | None, t_fault: float | None) -> str:
    if t is None:
        return "-"
    if t_fault is None:
        return f"{t:.3f} s"
    return f"{t - t_fault:+.3f} s"


def _fault_text(res: ScenarioResult) -> str:
    faults = res.faults or ((res.fault,) if res.fault is not None else ())
    if not faults:
        return "no fault"
    return "; ".join(
        f"{_KIND_NAMES.get(f.kind, f.kind)} on {f.target}: {f.magnitude:+g} "
        f"{_unit(f.target) if f.kind != 'actuator' or f.gain == 1.0 else '(gain - 1)'} "
        f"at t = {f.at:g} s"
        for f in faults
    )


def _length(x: float | None) -> str:
    if x is None:
        return "-"
    if x < 1e-3:
        return f"{x * 1e6:.3g} um"
    return f"{x * 1e3:.3g} mm"


# -- JSON -----------------------------------------------------------------------------------


def _plain_json(value: Any) -> Any:
    """Python floats, ints, bools, str, None, lists and dicts only; non-finite floats null."""
    if isinstance(value, dict):
        return {str(k): _plain_json(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain_json(v) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if hasattr(value, "item") and not isinstance(value, int | float):
        value = value.item()  # numpy scalars
        if isinstance(value, bool):
            return value
    if isinstance(value, int) and not isinstance(value, bool):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    raise TypeError(f"not a JSON value: {value!r} ({type(value).__name__})")


def scenario_json(result: ScenarioResult) -> dict[str, Any]:
    """The scenario as one JSON object, with plain JSON values only.

    Parameters
    ----------
    result : ScenarioResult

    Returns
    -------
    dict
        ``scenario``, ``preset``, ``fault``, ``residuals``, ``isolated``, ``estimate`` (and
        the extra keys of :meth:`ScenarioResult.to_json`).  A ratio that is infinite (a
        residual above a zero threshold) becomes ``null``.
    """
    return _plain_json(result.to_json())


# -- the reports ---------------------------------------------------------------------------


def _print_arrs(system, out: TextIO) -> None:
    arrs = system.arrs
    print(
        f"Derived ARRs ({len(arrs)}): r = 0 and |r| <= a when healthy\n"
        "(signals are functions of t, d(x)/dt is a derivative; Delta_p: the bound on "
        "parameter p,\nzeta_s: sensor s's error bound, zeta_s_d1 its derivative's)",
        file=out,
    )
    for a in arrs:
        print(
            f"\n{a.name}  joint {system.joint_of[a.name]}  {system.kind_of[a.name]}  "
            f"(junction {a.junction}; signals {', '.join(a.signals)})",
            file=out,
        )
        print("  r =", file=out)
        print(format_expression(a.residual), file=out)
        lo, hi = a.threshold_low, a.threshold_high
        if sp.simplify(lo + hi) == 0:
            print("  a =", file=out)
            print(format_expression(a.threshold), file=out)
        else:
            print("  lower bound =", file=out)
            print(format_expression(lo), file=out)
            print("  upper bound =", file=out)
            print(format_expression(hi), file=out)


def _detection_table(system, results: dict[str, ScenarioResult], out: TextIO) -> None:
    names = list(results)
    print(
        f"Detection (faults at t = {FAULT_TIME:g} s; alarm times relative to the fault;\n"
        "max|r|/a: over the healthy part of each run, above 1 is an alarm)",
        file=out,
    )
    head = f"{'ARR':<6}{'joint':>5}  {'kind':<11}"
    sub = " " * len(head)
    for n in names:
        head += f"  {n:<20}"
        sub += f"  {'max|r|/a':>8} {'1st alarm':>11}"
    print(head.rstrip(), file=out)
    print(sub.rstrip(), file=out)
    first = next(iter(results.values()))
    for k, row in enumerate(first.residuals):
        line = f"{row.name:<6}{row.joint:>5}  {row.kind:<11}"
        for n in names:
            r = results[n].residuals[k]
            t_f = results[n].fault.at if results[n].fault is not None else None
            alarm = _rel_time(r.first_alarm_time, t_f) if r.alarm else "-"
            line += f"  {r.max_ratio_before_fault:>8.3f} {alarm:>11}"
        print(line, file=out)


def _isolation_lines(res: ScenarioResult, out: TextIO) -> None:
    fired = [r.name for r in res.residuals if r.alarm]
    print(f"{res.scenario}: {_fault_text(res)}", file=out)
    print(f"  fired:      {', '.join(fired) or 'none'}", file=out)
    if res.fault is None:
        worst = max(res.residuals, key=lambda r: r.max_ratio_before_fault)
        print(
            f"  margin:     largest max|r|/a {worst.max_ratio_before_fault:.3f} ({worst.name})",
            file=out,
        )
        return
    d = res.diagnosis
    if d is not None:
        onset = "-" if d.onset_estimate is None else f"{d.onset_estimate:.3f} s"
        first = "-" if d.first_alarm_time is None else f"{d.first_alarm_time:.3f} s"
        print(f"  verdict:    {d.status} (first alarm {first}, onset estimated {onset}; "
              "from the data alone)", file=out)
        for c in d.consistent:
            bound = (
                f", guaranteed in [{c.bound[0]:.4g}, {c.bound[1]:.4g}]"
                if c.bound is not None else ""
            )
            unit = "(gain - 1)" if c.fault.endswith(":gain") else _unit(c.fault)
            print(f"  consistent: {c.fault} ({c.kind}) = {c.estimate:.4g} "
                  f"{unit}{bound}, fit {c.fit:.3g}", file=out)
        ruled = [c for c in d.candidates if not c.consistent][:3]
        for c in ruled:
            print(f"  ruled out:  {c.fault}: {c.reason}", file=out)
    print(f"  isolated:   {', '.join(res.isolated) or 'none'}", file=out)
    print(
        f"  tool path:  max deviation from the healthy run {_length(res.path_deviation)}", file=out
    )


def _estimates_table(results: dict[str, ScenarioResult], out: TextIO) -> None:
    print("Fault estimates (best consistent hypothesis) against the injected magnitudes", file=out)
    print(
        f"{'scenario':<16}{'fault':<9}{'injected':>12}{'estimated':>12}{'rel. error':>12}"
        f"  {'guaranteed interval':<24}holds the truth",
        file=out,
    )
    for res in results.values():
        f = res.fault
        best = res.diagnosis.best if res.diagnosis is not None else None
        if f is None:
            continue
        u = _unit(f.target) if f.kind != "actuator" or f.gain == 1.0 else ""
        if best is None:
            print(f"{res.scenario:<16}{f.target:<9}{f'{f.magnitude:g} {u}':>12}{'-':>12}",
                  file=out)
            continue
        same = best.fault.split(":")[0] == f.target
        rel = (best.estimate - f.magnitude) / f.magnitude if same and f.magnitude else None
        if best.bound is None:
            interval, ok = "not guaranteed", "-"
        else:
            interval = f"[{best.bound[0]:.4g}, {best.bound[1]:.4g}]"
            ok = "yes" if same and best.bound[0] <= f.magnitude <= best.bound[1] else "no"
        print(
            f"{res.scenario:<16}{best.fault:<9}{f'{f.magnitude:g} {u}':>12}"
            f"{best.estimate:>12.6g}{_num(rel, '+12.2e') if rel is not None else '-':>12}"
            f"  {interval:<24}{ok}",
            file=out,
        )


def _decoupled_table(system, healthy: ScenarioResult, out: TextIO) -> None:
    dec = healthy.decoupled
    if dec is None:
        return
    ev = healthy.evaluation
    print(
        "The paper's decoupled mechanical ARRs (eqs. 24-27: constant inertia M_kk at the "
        "first pose,\nno coupling, no gravity) against this tool's, on the same healthy run",
        file=out,
    )
    print(
        f"{'joint':<7}{'this tool':<11}{'max|r|/a':>9}   {'paper (decoupled)':>17}  verdict",
        file=out,
    )
    by_joint = {int(lbl.split()[-1]): name for name, lbl in healthy.decoupled_names.items()}
    for joint in sorted(by_joint):
        mine = next(
            n for n in ev.names if system.joint_of[n] == joint and system.kind_of[n] == "mechanical"
        )
        ours = ev.max_ratio(mine)
        theirs = dec.max_ratio(by_joint[joint])
        if theirs <= 1.0:
            verdict = "ok"
        elif joint == 4:
            verdict = "cries wolf: the quill's weight (gravity) is ignored"
        elif joint in (1, 2):
            verdict = "cries wolf: the arm's coupling and varying inertia are ignored"
        else:
            verdict = "cries wolf: the arm's coupling is ignored"
        print(f"{joint:<7}{mine:<11}{ours:>9.3f}   {theirs:>17.3f}  {verdict}", file=out)


def _payload_line(system) -> str:
    lo, hi = system.payload_range
    where = "inside" if lo <= system.payload <= hi else "OUTSIDE"
    line = f"Payload in the plant: {system.payload:g} kg, {where} the declared {lo:g}..{hi:g} kg"
    if where == "OUTSIDE":
        line += " (the diagnosis' assumptions do not hold: alarms are expected)"
    return line


def scenario_report(system: ScaraSystem, res: ScenarioResult, out: TextIO) -> None:
    """Print one scenario's report: detection, isolation, estimates, the payload line.

    Parameters
    ----------
    system : ScaraSystem
    res : ScenarioResult
    out : file

    Examples
    --------
    >>> import io
    >>> from robots.scenarios import run_scenario
    >>> system = ScaraSystem("paper")
    >>> text = io.StringIO()
    >>> scenario_report(system, run_scenario(system, "current-sensor"), text)
    >>> print(text.getvalue().splitlines()[0])
    SCARA fault diagnosis, preset 'paper': scenario current-sensor
    """
    print(
        f"SCARA fault diagnosis, preset '{system.preset.name}': scenario {res.scenario}", file=out
    )
    print("", file=out)
    _detection_table(system, {res.scenario: res}, out)
    print("", file=out)
    _isolation_lines(res, out)
    if res.fault is not None:
        print("", file=out)
        _estimates_table({res.scenario: res}, out)
    if res.decoupled is not None and res.fault is None:
        print("", file=out)
        _decoupled_table(system, res, out)
    print(_payload_line(system), file=out)


def main_report(
    system: ScaraSystem,
    results: dict[str, ScenarioResult],
    *,
    seed: int,
    figures: Sequence[Path],
    out_dir: Path,
    out: TextIO,
) -> None:
    """Print the main job's report: ARRs, detection, isolation, estimates, the decoupled ARRs.

    Parameters
    ----------
    system : ScaraSystem
    results : dict of str to ScenarioResult
        By scenario name; ``"healthy"`` among them.
    seed : int
        The sensor noise seed of the runs (printed).
    figures : sequence of Path
        The figure files written (listed by name).
    out_dir : Path
        Where they are.
    out : file

    Examples
    --------
    >>> import io, pathlib
    >>> from robots.scenarios import run_scenario
    >>> system = ScaraSystem("catalog")
    >>> text = io.StringIO()
    >>> main_report(system, {"healthy": run_scenario(system, "healthy")}, seed=0, figures=[],
    ...             out_dir=pathlib.Path("."), out=text)
    >>> "ARR12" in text.getvalue(), "cries wolf" in text.getvalue()
    (True, True)
    """
    p = system.preset
    rule = "=" * _WIDTH
    print(f"scara-fdi: SCARA drilling robot, preset '{p.name}'\n  ({p.note})", file=out)
    print(
        f"{len(system.arrs)} ARRs from the bond graph '{system.graph.name}'; scenarios "
        f"{', '.join(SCENARIOS)}; sensor noise seed {seed}",
        file=out,
    )
    print(_payload_line(system), file=out)
    print(rule, file=out)
    _print_arrs(system, out)
    print(rule, file=out)
    _detection_table(system, results, out)
    print("", file=out)
    print(
        "Isolation and estimation (candidates: the faults whose signature matches the fired "
        "ARRs;\nfit: mean (r/a)^2 left after fitting each candidate's magnitude, the smallest "
        "isolates)",
        file=out,
    )
    for res in results.values():
        _isolation_lines(res, out)
    print(rule, file=out)
    _estimates_table(results, out)
    print(rule, file=out)
    _decoupled_table(system, results["healthy"], out)
    print(rule, file=out)
    print(f"Figures ({len(figures)} PNG files) written to {out_dir.resolve()}/:", file=out)
    for path in figures:
        print(f"  {path.name}", file=out)
