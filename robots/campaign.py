"""Monte-Carlo campaigns on the SCARA: the worker, the default campaign, its report and CLI.

One run (:class:`ScaraWorker`) is the SCARA's drilling task simulated with a parameter draw
as the *true* plant (the ARRs keep the nominal values: that is what the thresholds must
cover), sensor noise inside the bounds, and at most one fault; then every ARR evaluated
with the derivative-free filter, the alarm columns of :func:`bondgraph.campaign.alarm_summary`
(an alarm before the onset is a false alarm), the diagnosis from the data alone of
:mod:`bondgraph.diagnosis` (the onset is read only to score the run) and the estimate.
The paper's decoupled ARRs are not evaluated.

The default campaign (:func:`default_specs`) mixes healthy runs (at least 200 when the
total allows) with the paper's two faults of :data:`robots.scenarios.SCENARIOS`
(current-sensor bias on i2, 0.6 A; Ra2 + 2 ohm) at :data:`MAGNITUDES` times the paper's
magnitude, onsets drawn in :data:`ONSET`.  ``scara-fdi campaign`` is
:func:`add_campaign_arguments` and :func:`campaign_main`.

Examples
--------
>>> specs = default_specs(6, seed=0)
>>> [s.fault.family if s.fault else "healthy" for s in specs]
['healthy', 'healthy', 'healthy', 'current-sensor', 'resistance', 'current-sensor']
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from bondgraph.campaign import (
    CampaignTable,
    FaultFamily,
    RunSpec,
    alarm_summary,
    clopper_pearson,
    draw_runs,
    run_campaign,
    save_figures,
)
from bondgraph.errors import BondGraphError
from bondgraph.uncertainty import Uncertain, nominal_value
from robots.scara import PAYLOAD, scara_bond_graph
from robots.scenarios import SCENARIOS
from robots.system import ScaraSystem

__all__ = [
    "COMPLIANCE_DAMPING",
    "COMPLIANCE_HUB",
    "COMPLIANCE_JOINT",
    "COULOMB_JOINT",
    "EFFECTS",
    "FAMILIES",
    "MAGNITUDES",
    "ONSET",
    "POSITIVE_FLOOR",
    "HonestSpec",
    "HonestWorker",
    "ScaraWorker",
    "add_campaign_arguments",
    "campaign_main",
    "campaign_report",
    "default_specs",
    "diagnose",
    "honest_report",
    "honest_specs",
    "positive_limits",
    "scara_system",
]

#: The paper's two faults as families, from the scenarios (reference = the paper's size).
FAMILIES: tuple[FaultFamily, ...] = tuple(
    FaultFamily(name, f.kind, f.target, f.magnitude)
    for name, f in SCENARIOS.items()
    if f is not None
)

#: Swept magnitudes, relative to the paper's.
MAGNITUDES: tuple[float, ...] = (0.1, 0.2, 0.3, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0)

#: Window of the drawn onset times (s): joint 2 moves (transfer 1-2) from 3.5 s to 6.5 s;
#: after that it holds still and its current drops below 0.2 A (ERRATA 11).
ONSET: tuple[float, float] = (4.0, 8.0)

#: A parameter whose bound reaches 0 (the paper's Jm = 0.03 +- 0.03: a plant without motor
#: inertia, which cannot be simulated since its state is p / Jm) is drawn from this fraction
#: of its nominal value up.
POSITIVE_FLOOR = 0.1

#: End of joint 2's motion inside the onset window (s), splitting the onset statistics.
MOTION_END = 6.5

#: Unmodelled effects of the honest-plant study (healthy runs) and the levels swept:
#: ``payload``, kg beyond the top of the declared range; ``coulomb``, the Coulomb friction
#: torque (N m) on joint :data:`COULOMB_JOINT`, which the model does not have;
#: ``noise-gaussian`` and ``noise-laplace``, sensor noise with tails beyond the declared
#: bounds (``simulate(noise=...)``: normal with sd b/2, Laplace with scale b/3; one level,
#: 1); ``discrete``, the controllers run by a computer every ``level`` s, one sample of
#: delay, the encoders read through the ADC at their resolution, the output held;
#: ``compliance``, a torsional spring (compliance ``level`` rad/(N m)) and damper between
#: the gear and the link of joint :data:`COMPLIANCE_JOINT`, which the model takes as rigid.
EFFECTS: dict[str, tuple[float, ...]] = {
    "payload": (0.05, 0.1, 0.2, 0.3, 0.5, 1.0),
    "coulomb": (0.01, 0.02, 0.05, 0.1, 0.2, 0.5),
    "noise-gaussian": (1.0,),
    "noise-laplace": (1.0,),
    "discrete": (0.001, 0.002, 0.005, 0.01),
    "compliance": (1e-5, 1e-4, 3e-4, 1e-3, 3e-3, 1e-2),
}

#: The joint that gets the unmodelled Coulomb friction.
COULOMB_JOINT = 2

#: The joint that gets the unmodelled compliance (``compliance`` effect): a torsional spring
#: and damper between the gear's output and the link, which the model takes as rigid.  The
#: levels are the spring's compliance in rad/(N m): 1e-5 is a stiffness of 1e5 N m/rad, a
#: stiff harmonic drive (catalogue torsional stiffness of the sizes 14 to 32: about 5e3 to
#: 1e5 N m/rad, so 1e-5 to 2e-4 rad/(N m)); the larger levels are gears far softer than any
#: of them, to find where alarms start.
COMPLIANCE_JOINT = 2

#: The compliant joint's damping as a time constant: ``d = COMPLIANCE_DAMPING / compliance``
#: (N m s/rad), a loss of a few per cent of critical at the link (harmonic drives: 2 to 5 %
#: of critical, from their hysteresis).
COMPLIANCE_DAMPING = 2e-4

#: Inertia of the gear's output flange and the link's hub (kg m^2), on the link's side of
#: the spring.  The arm's I-field takes its causality from the links (rigid behind every
#: gear); the hub keeps it so on the compliant joint too.
COMPLIANCE_HUB = 1e-4

_SYSTEMS: dict[str, ScaraSystem] = {}
_PLANTS: dict[tuple[str, str], Any] = {}


def scara_system(preset: str = "paper") -> ScaraSystem:
    """The process's compiled :class:`ScaraSystem` for ``preset`` (built once, ~5 s).

    Examples
    --------
    >>> scara_system("paper") is scara_system("paper")
    True
    """
    if preset not in _SYSTEMS:
        system = ScaraSystem(preset)
        system.simulator  # noqa: B018 - compile now, once per process
        system.arrs.signature  # noqa: B018
        _SYSTEMS[preset] = system
    return _SYSTEMS[preset]


def diagnose(system: ScaraSystem, run) -> dict[str, Any]:
    """The diagnosis of one run from its data alone, as :func:`robots.scenarios.diagnose`.

    Returns
    -------
    dict
        ``status`` (healthy, isolated, ambiguous, unexplained), ``onset_estimate``,
        ``candidates`` (the consistent hypotheses, ``;``-joined, None if none),
        ``isolated`` (the fault when the verdict is isolated, else None),
        ``estimate_fault``, ``estimate_value`` (the best consistent hypothesis) and
        ``estimate_bound`` (half the width of its guaranteed interval, None when the bound
        is not guaranteed), ``bound_lo``, ``bound_hi``.
    """
    verdict = system.diagnoser(run)
    best = verdict.best
    bound = best.bound if best is not None else None
    return {
        "status": verdict.status,
        "onset_estimate": verdict.onset_estimate,
        "candidates": ";".join(c.fault for c in verdict.consistent) or None,
        "isolated": verdict.isolated[0] if verdict.isolated else None,
        "estimate_fault": best.fault if best else None,
        "estimate_value": best.estimate if best else None,
        "estimate_bound": None if bound is None else (bound[1] - bound[0]) / 2,
        "bound_lo": None if bound is None else bound[0],
        "bound_hi": None if bound is None else bound[1],
    }


@dataclass(frozen=True)
class ScaraWorker:
    """One SCARA run of a campaign: ``ScaraWorker(preset)(spec) -> row``.

    Parameters
    ----------
    preset : {"paper", "catalog"}

    Notes
    -----
    Columns: those of :func:`~bondgraph.campaign.alarm_summary`, of :func:`diagnose`,
    ``estimate_error`` (estimate minus the truth it estimates, over the injected magnitude,
    when the injected fault is the one isolated: for a parameter fault the estimate is the
    deviation from *nominal*, so the truth is the drawn value + fault - nominal),
    ``estimate_error_injected`` (against the injected magnitude alone), and
    ``t_simulate``, ``t_evaluate``, ``t_diagnose`` (s).
    """

    preset: str = "paper"

    def __call__(self, spec: RunSpec) -> dict[str, Any]:
        system = scara_system(self.preset)
        t0 = time.perf_counter()
        run = system.run(spec.faults, seed=spec.seed, params=spec.params)
        t1 = time.perf_counter()
        ev = system.evaluate(run)
        t2 = time.perf_counter()
        f = spec.fault
        row = alarm_summary(ev, None if f is None else f.at)
        diag = diagnose(system, run)  # the data alone: the onset is only for scoring
        row.update(diag)
        err = injected_err = None
        if f is not None and diag["estimate_fault"] == f.target:
            injected_err = (diag["estimate_value"] - f.magnitude) / f.magnitude
            err = injected_err
            if f.kind == "parameter":
                # the estimate is the deviation from the *nominal* value: the truth it
                # estimates is the drawn (healthy) value plus the fault, minus nominal
                nominal = _nominal(system, f.target)
                true_dev = spec.params.get(f.target, nominal) + f.magnitude - nominal
                err = (diag["estimate_value"] - true_dev) / f.magnitude
        row.update(
            estimate_error=err,
            estimate_error_injected=injected_err,
            t_simulate=t1 - t0,
            t_evaluate=t2 - t1,
            t_diagnose=time.perf_counter() - t2,
        )
        return row


def _nominal(system: ScaraSystem, name: str) -> float:
    return float(
        next(nominal_value(v) for k, v in system.graph.parameters().items() if str(k) == name)
    )


def _healthy_count(runs: int) -> int:
    """A fifth of the runs, but at least 200 (or half, for small campaigns)."""
    return min(runs, max(math.ceil(runs / 5), min(200, runs // 2)))


def positive_limits(graph, floor: float = POSITIVE_FLOOR) -> dict[str, tuple[float, float]]:
    """Narrower boxes for the positive parameters whose uncertainty interval reaches 0.

    The payload (``m_payload``, 0 to 1 kg) is not one of them: an empty quill is a plant
    the simulator takes, and the campaigns draw the payload over its whole range.

    Examples
    --------
    >>> positive_limits(scara_bond_graph(preset="paper"))["Jm2"]
    (0.003, 0.06)
    >>> positive_limits(scara_bond_graph(preset="catalog"))
    {}
    """
    out = {}
    for sym, v in graph.parameters().items():
        if str(sym) == PAYLOAD:  # no payload at all is a plant like any other
            continue
        if isinstance(v, Uncertain) and v.nominal > 0 and v.lower <= 0:
            out[str(sym)] = (floor * v.nominal, v.upper)
    return out


def default_specs(
    runs: int, seed: int = 0, preset: str = "paper", healthy: int | None = None
) -> list[RunSpec]:
    """The default SCARA campaign of ``runs`` runs.

    Parameters
    ----------
    runs : int
        Total number of runs.
    seed : int
    preset : {"paper", "catalog"}
    healthy : int, optional
        Healthy runs; default a fifth of ``runs``, at least ``min(200, runs // 2)``
        (200 healthy and 800 faulty for 1000 runs).

    Returns
    -------
    list of RunSpec
        Healthy runs first, then the two faults dealt round-robin over
        :data:`MAGNITUDES`; parameters drawn uniformly or at a corner (one run in two),
        onsets uniform in :data:`ONSET`, parameters reaching 0 limited by :func:`positive_limits`.
    """
    h = _healthy_count(runs) if healthy is None else min(healthy, runs)
    graph = scara_bond_graph(preset=preset)
    return draw_runs(
        graph,
        healthy=h,
        faulty=runs - h,
        families=FAMILIES,
        magnitudes=MAGNITUDES,
        onset=ONSET,
        draw="mixed",
        limits=positive_limits(graph),
        seed=seed,
    )


# -- honest plants: false alarms inside and outside the assumptions -------------------------


@dataclass(frozen=True)
class HonestSpec(RunSpec):
    """A healthy run of the honest-plant study: a :class:`RunSpec` and an unmodelled effect.

    ``effect`` is ``"none"`` (every assumption of the diagnosis holds: parameters and the
    payload inside their declared ranges, noise inside the sensors' bounds, a continuous
    controller) or a key of :data:`EFFECTS`, at ``level``.

    Examples
    --------
    >>> HonestSpec(0, 7, {}, "nominal", effect="coulomb", level=0.1).to_row()["effect"]
    'coulomb'
    """

    effect: str = "none"
    level: float | None = None

    def to_row(self) -> dict[str, Any]:
        """The spec's columns, with ``effect``, ``level`` and ``inside``."""
        row = super().to_row()
        row.update(effect=self.effect, level=self.level, inside=self.effect == "none")
        return row


def honest_specs(
    runs: int,
    seed: int = 0,
    preset: str = "paper",
    effects: dict[str, tuple[float, ...]] | None = None,
) -> list[HonestSpec]:
    """The honest-plant study: ``runs`` healthy runs inside the assumptions and per level.

    Parameters
    ----------
    runs : int
        Runs per cell: inside the assumptions, and each effect at each level.
    seed : int
    preset : {"paper", "catalog"}
    effects : mapping of str to levels, optional
        :data:`EFFECTS` by default (a subset of its keys, with any levels).

    Returns
    -------
    list of HonestSpec
        Every run draws its parameters (motors and payload) inside the box, uniformly or at
        a corner, as :func:`default_specs`; the ``payload`` effect then replaces the drawn
        payload.

    Raises
    ------
    ValueError
        ``runs`` below 1, or an unknown effect (naming it).

    Examples
    --------
    >>> specs = honest_specs(2, effects={"coulomb": (0.1, 0.2)})
    >>> [(s.effect, s.level) for s in specs]
    [('none', None), ('none', None), ('coulomb', 0.1), ('coulomb', 0.1), ('coulomb', 0.2), \
('coulomb', 0.2)]
    """
    effects = dict(EFFECTS if effects is None else effects)
    unknown = sorted(set(effects) - set(EFFECTS))
    if unknown:
        raise ValueError(f"unknown effect(s) {', '.join(unknown)}: use {', '.join(EFFECTS)}")
    if runs < 1:
        raise ValueError(f"runs per cell must be >= 1, got {runs}")
    cells: list[tuple[str, float | None]] = [("none", None)]
    cells += [(e, float(x)) for e, levels in effects.items() for x in levels]
    graph = scara_bond_graph(preset=preset)
    base = draw_runs(
        graph,
        healthy=runs * len(cells),
        faulty=0,
        draw="mixed",
        limits=positive_limits(graph),
        seed=seed,
    )
    out = []
    for k, spec in enumerate(base):
        effect, level = cells[k // runs]
        out.append(
            HonestSpec(spec.index, spec.seed, spec.params, spec.draw, effect=effect, level=level)
        )
    return out


def _coulomb_plant(system: ScaraSystem):
    """The SCARA with Coulomb friction ``Fc sign(v)`` (tanh-smoothed) on one joint."""
    key = (system.preset.name, "coulomb")
    if key not in _PLANTS:
        import sympy as sp

        from bondgraph import R, Simulator, flow

        k = COULOMB_JOINT
        ts = [i / 100 for i in range(int(system.trajectory.duration * 100) + 1)]
        peak = max(abs(x) for x in system.trajectory.joints(ts).qdot[:, k - 1])
        width = peak / 100  # sign(v) smoothed over 1 % of the joint's peak speed
        graph = scara_bond_graph(system.robot, system.preset.name, system.payload_range)
        fc = sp.Symbol(f"Fc{k}")
        graph.add(R(f"Fc{k}", effort_law=fc * sp.tanh(flow / width), params={f"Fc{k}": 0.0}))
        graph.connect(f"jl{k}", f"Fc{k}")
        _PLANTS[key] = Simulator(graph)
    return _PLANTS[key]


def _compliant_plant(system: ScaraSystem):
    """The SCARA with a torsional spring and damper between joint k's gear and its link.

    The gear's output drives a 0-junction (one torque), which feeds the link's junction
    ``jl<k>`` and a 1-junction of the relative speed carrying the spring ``Kc<k>`` (a C,
    compliance in rad/(N m)) and the damper ``Dc<k>`` (N m s/rad) in parallel: the link
    moves with the gear only through the spring.  The link's hub ``Jh<k>``
    (:data:`COMPLIANCE_HUB`) sits on ``jl<k>``.  The motor speed sensor stays on the motor,
    the encoder on the link.
    """
    key = (system.preset.name, "compliance")
    if key not in _PLANTS:
        from bondgraph import BondGraph, C, I, One, R, Simulator, Zero

        k = COMPLIANCE_JOINT
        rigid = scara_bond_graph(system.robot, system.preset.name, system.payload_range)
        graph = BondGraph(f"{rigid.name}_compliant{k}")
        for el in rigid:
            graph.add(el)
        gear, link = f"N{k}" if k != 4 else "S4", f"jl{k}"
        for b in rigid.bonds:
            if (b.tail, b.head) != (gear, link):
                graph.connect(b.tail, b.head)
        level = EFFECTS["compliance"][0]
        for el in (
            Zero(f"tc{k}"),
            One(f"jc{k}"),
            C(f"Kc{k}", level),
            R(f"Dc{k}", COMPLIANCE_DAMPING / level),
            I(f"Jh{k}", COMPLIANCE_HUB),
        ):
            graph.add(el)
        for a, b in [
            (gear, f"tc{k}"),
            (f"tc{k}", link),
            (f"tc{k}", f"jc{k}"),
            (f"jc{k}", f"Kc{k}"),
            (f"jc{k}", f"Dc{k}"),
            (link, f"Jh{k}"),
        ]:
            graph.connect(a, b)
        _PLANTS[key] = Simulator(graph)
    return _PLANTS[key]


def _discrete_controllers(system: ScaraSystem, period: float, payload: float) -> dict:
    from bondgraph.controllers import Discrete

    p = system.preset
    out = {}
    for name, c in system.controllers().items():
        k = int(name[1:])
        adc = {f"q{k}": p.stroke_resolution if k == 4 else p.angle_resolution}
        initial = system.hold_voltage(payload) if k == 4 else 0.0
        out[name] = Discrete(c, period, delay=1, adc=adc, initial=initial)
    return out


@dataclass(frozen=True)
class HonestWorker:
    """One healthy run of the honest-plant study: ``HonestWorker(preset)(spec) -> row``.

    The plant gets the spec's unmodelled effect; the diagnosis is the usual one (nominal
    model, declared bounds, the filter).  Columns: :func:`~bondgraph.campaign.alarm_summary`
    (every alarm of a healthy run is false), ``max_ratio`` and ``max_ratio_arr`` (the largest
    |r|/a over the run and its ARR), ``payload`` (the plant's, kg), ``t_simulate``.

    Parameters
    ----------
    preset : {"paper", "catalog"}
    """

    preset: str = "paper"

    def __call__(self, spec: RunSpec) -> dict[str, Any]:
        system = scara_system(self.preset)
        effect = getattr(spec, "effect", "none")
        level = getattr(spec, "level", None)
        params = dict(spec.params)
        params.setdefault(PAYLOAD, system.payload)
        options: dict[str, Any] = {}
        if effect == "payload":
            params[PAYLOAD] = system.payload_range[1] + level
        elif effect == "coulomb":
            options["plant"] = _coulomb_plant(system)
            params[f"Fc{COULOMB_JOINT}"] = level
        elif effect == "compliance":
            options["plant"] = _compliant_plant(system)
            params[f"Kc{COMPLIANCE_JOINT}"] = level
            params[f"Dc{COMPLIANCE_JOINT}"] = COMPLIANCE_DAMPING / level
        elif effect.startswith("noise-"):
            options["noise"] = effect.removeprefix("noise-")
        elif effect == "discrete":
            options["controllers"] = _discrete_controllers(system, level, params[PAYLOAD])
        elif effect != "none":
            raise ValueError(f"unknown effect {effect!r}: use none or {', '.join(EFFECTS)}")
        t0 = time.perf_counter()
        run = system.run(spec.faults, seed=spec.seed, params=params, **options)
        t1 = time.perf_counter()
        ev = system.evaluate(run)
        row = alarm_summary(ev, None)
        ratios = {n: ev.max_ratio(n) for n in ev.names}
        worst = max(ratios, key=ratios.get)
        row.update(
            max_ratio=ratios[worst],
            max_ratio_arr=worst,
            payload=params[PAYLOAD],
            t_simulate=t1 - t0,
        )
        return row


def _rate_entry(rows: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in rows if not r.get("error")]
    k = sum(bool(r["false_alarm"]) for r in ok)
    arrs = sorted({a for r in ok for a in (r.get("false_alarm_arrs") or "").split(";") if a})
    ratios = [r["max_ratio"] for r in ok if r.get("max_ratio") is not None]
    return {
        "runs": len(ok),
        "false_alarms": k,
        "false_alarm_rate": k / len(ok) if ok else None,
        "ci95": list(clopper_pearson(k, len(ok))) if ok else None,
        "arrs": arrs,
        "max_ratio": max(ratios) if ratios else None,
        "errors": len(rows) - len(ok),
    }


def honest_report(table: CampaignTable) -> dict[str, Any]:
    """False alarms inside the assumptions and outside them, as separate figures.

    Returns
    -------
    dict
        ``inside``: runs, false alarms, rate and its Clopper-Pearson 95 % interval, the
        ARRs that fired, the largest |r|/a (the rate must be 0); ``outside``: per effect,
        ``levels`` (the same figures per level, in increasing order), ``alarms_start`` (the
        smallest level with a false alarm, None if none), ``last_silent`` (the largest level
        below it without one: the margin lies between the two), ``max_ratio_by_level``.

    Examples
    --------
    >>> rows = [{"effect": "none", "level": None, "false_alarm": False, "max_ratio": 0.5},
    ...         {"effect": "payload", "level": 0.1, "false_alarm": False, "max_ratio": 0.9},
    ...         {"effect": "payload", "level": 0.3, "false_alarm": True, "max_ratio": 1.2}]
    >>> rep = honest_report(CampaignTable(rows))
    >>> rep["inside"]["false_alarm_rate"], rep["outside"]["payload"]["alarms_start"]
    (0.0, 0.3)
    """
    inside = [r for r in table.rows if r.get("effect", "none") == "none"]
    outside: dict[str, Any] = {}
    for effect in dict.fromkeys(r["effect"] for r in table.rows if r.get("effect") != "none"):
        rows = [r for r in table.rows if r.get("effect") == effect]
        levels = sorted({r["level"] for r in rows})
        entries = [{"level": x, **_rate_entry([r for r in rows if r["level"] == x])}
                   for x in levels]  # fmt: skip
        start = next((e["level"] for e in entries if e["false_alarms"]), None)
        silent = [e["level"] for e in entries if start is None or e["level"] < start]
        outside[effect] = {
            "levels": entries,
            "alarms_start": start,
            "last_silent": silent[-1] if silent and start is not None else None,
            "max_ratio_by_level": {str(e["level"]): e["max_ratio"] for e in entries},
        }
    return {"inside": _rate_entry(inside), "outside": outside}


def _honest_text(report: dict[str, Any], preset: str, wall: float | None) -> str:
    ins = report["inside"]
    lines = [
        f"SCARA honest-plant study ({preset}), {_fmt(wall, '.1f')} s",
        f"inside the assumptions: {ins['false_alarms']} false alarms in {ins['runs']} runs "
        f"(95 % upper bound {_fmt((ins['ci95'] or [None, None])[1])}), max |r|/a "
        f"{_fmt(ins['max_ratio'])}",
        "outside them:",
    ]
    for effect, e in report["outside"].items():
        cells = ", ".join(
            f"{x['level']:g}: {x['false_alarms']}/{x['runs']} (max {_fmt(x['max_ratio'])})"
            for x in e["levels"]
        )
        start = e["alarms_start"]
        where = (
            "no alarm at any level"
            if start is None
            else f"alarms start at {start:g} (none at {_fmt(e['last_silent'], 'g')})"
        )
        lines.append(f"  {effect}: {cells}; {where}")
    return "\n".join(lines)


def _onset_split(table: CampaignTable) -> dict[str, Any]:
    out = {}
    for fam in FAMILIES:
        rows = [r for r in table.rows if r.get("family") == fam.name and not r.get("error")]
        parts = {}
        for label, keep in (
            (f"onset < {MOTION_END} s", lambda r: r["onset"] < MOTION_END),
            (f"onset >= {MOTION_END} s", lambda r: r["onset"] >= MOTION_END),
        ):
            sub = [r for r in rows if keep(r)]
            ref = [r for r in sub if r["relative"] == 1.0]
            delays = sorted(r["detection_delay"] for r in sub if r.get("detected"))
            parts[label] = {
                "runs": len(sub),
                "detection_rate": (sum(bool(r["detected"]) for r in sub) / len(sub))
                if sub
                else None,
                "reference_runs": len(ref),
                "reference_detection_rate": (sum(bool(r["detected"]) for r in ref) / len(ref))
                if ref
                else None,
                "median_delay": delays[len(delays) // 2] if delays else None,
            }
        out[fam.name] = parts
    return out


def campaign_report(
    table: CampaignTable,
    *,
    preset: str = "paper",
    seed: int = 0,
    table_path: str | None = None,
    figures: list[str] | None = None,
    stats: dict | None = None,
) -> dict[str, Any]:
    """The JSON object of ``scara-fdi campaign --json``.

    Keys: ``runs``, ``preset``, ``seed``, ``wall_time`` (s), ``errors``,
    ``healthy_runs``, ``false_alarm_rate`` and ``false_alarm_ci95`` (healthy runs),
    per fault family over the whole sweep ``missed_detection_rate``,
    ``median_detection_delay``, ``p90_detection_delay``, ``minimum_detectable`` (relative
    and absolute magnitude, or None) and ``isolation_accuracy``; ``at_reference``: per family
    the same at the paper's magnitude (relative 1); ``onset_split``: detection before and
    after joint 2 stops (:data:`MOTION_END`); ``table``, ``figures`` and the full
    ``statistics`` of :meth:`~bondgraph.campaign.CampaignTable.statistics`.
    """
    stats = stats if stats is not None else table.statistics()
    fams = stats["families"]
    ref = {}
    for name, fam in fams.items():
        g = next((e for e in fam["by_magnitude"] if e["relative"] == 1.0), None)
        ref[name] = (
            None
            if g is None
            else {
                k: g[k]
                for k in (
                    "runs",
                    "detected",
                    "detection_rate",
                    "detection_ci95",
                    "missed_detection_rate",
                    "median_delay",
                    "p90_delay",
                    "isolation_accuracy",
                    "estimation_error_median",
                )
            }
        )
    return {
        "runs": stats["runs"],
        "preset": preset,
        "seed": seed,
        "wall_time": table.wall_time,
        "errors": stats["errors"],
        "healthy_runs": stats["healthy"]["runs"],
        "false_alarm_rate": stats["healthy"]["false_alarm_rate"],
        "false_alarm_ci95": stats["healthy"]["ci95"],
        "missed_detection_rate": {n: f["missed_detection_rate"] for n, f in fams.items()},
        "median_detection_delay": {n: f["median_delay"] for n, f in fams.items()},
        "p90_detection_delay": {n: f["p90_delay"] for n, f in fams.items()},
        "minimum_detectable": {n: f["minimum_detectable"] for n, f in fams.items()},
        "isolation_accuracy": {n: f["isolation_accuracy"] for n, f in fams.items()},
        "at_reference": ref,
        "onset_split": _onset_split(table),
        "table": table_path,
        "figures": list(figures or []),
        "statistics": stats,
    }


def _fmt(x, spec: str = ".3g") -> str:
    return "-" if x is None else format(x, spec)


def _text(report: dict[str, Any]) -> str:
    lines = [
        f"SCARA campaign ({report['preset']}): {report['runs']} runs, seed {report['seed']}, "
        f"{_fmt(report['wall_time'], '.1f')} s, {report['errors']} failed",
        f"false alarms: {report['statistics']['healthy']['false_alarms']} in "
        f"{report['healthy_runs']} healthy runs (rate {_fmt(report['false_alarm_rate'])}, "
        f"95 % upper bound {_fmt((report['false_alarm_ci95'] or [None, None])[1])})",
    ]
    for name in report["missed_detection_rate"]:
        r = report["at_reference"][name] or {}
        mdm = report["minimum_detectable"][name]
        lines.append(
            f"{name}: at the paper's magnitude {r.get('detected')}/{r.get('runs')} detected, "
            f"median delay {_fmt(r.get('median_delay'))} s; over the sweep missed "
            f"{_fmt(report['missed_detection_rate'][name])}, median delay "
            f"{_fmt(report['median_detection_delay'][name])} s, minimum detectable "
            f"{_fmt(mdm['relative'] if mdm else None)} x, isolation "
            f"{_fmt(report['isolation_accuracy'][name])}"
        )
    lines.append(f"table: {report['table']}")
    lines += [f"figure: {p}" for p in report["figures"]]
    return "\n".join(lines)


def add_campaign_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the options of ``scara-fdi campaign`` to ``parser``.

    ``--runs N --seed S [--scheduler ADDR] [--out DIR] [--json] [--preset P]
    [--workers W] [--healthy H] [--format {csv,parquet}] [--quiet]``.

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


def campaign_main(args: argparse.Namespace) -> int:
    """Run ``scara-fdi campaign`` with parsed ``args``; returns the exit status.

    Writes ``campaign.csv`` (or ``.parquet``) and the figures to ``--out``, then prints the
    report (:func:`campaign_report`) as text or, with ``--json``, as JSON on stdout.
    Errors (bad counts, a missing optional dependency) print one line on stderr and give 2.
    """
    try:
        if args.runs < 1:
            raise ValueError(f"--runs must be >= 1, got {args.runs}")
        if args.workers is not None and args.workers < 1:
            raise ValueError(f"--workers must be >= 1, got {args.workers}")
        if getattr(args, "honest", False):
            return _honest_main(args)
        specs = default_specs(args.runs, args.seed, args.preset, args.healthy)
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        if args.scheduler is None:
            scara_system(args.preset)  # compiled once here: forked workers inherit it
        table = run_campaign(
            specs,
            ScaraWorker(args.preset),
            workers=args.workers,
            scheduler=args.scheduler,
            progress=not args.quiet,
        )
        path = table.save(out / f"campaign.{args.format}")
        stats = table.statistics()
        figures = [str(p) for p in save_figures(table, out, stats=stats)]
    except (ValueError, ImportError, OSError, BondGraphError) as exc:
        print(f"scara-fdi campaign: {exc}", file=sys.stderr)
        return 2
    report = campaign_report(
        table,
        preset=args.preset,
        seed=args.seed,
        table_path=str(path),
        figures=figures,
        stats=stats,
    )
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_text(report))
    return 0


def _honest_main(args: argparse.Namespace) -> int:
    specs = honest_specs(args.runs, args.seed, args.preset)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.scheduler is None:
        scara_system(args.preset)
    table = run_campaign(
        specs,
        HonestWorker(args.preset),
        workers=args.workers,
        scheduler=args.scheduler,
        progress=not args.quiet,
    )
    path = table.save(out / f"honest.{args.format}")
    report = {
        "preset": args.preset,
        "seed": args.seed,
        "runs_per_cell": args.runs,
        "wall_time": table.wall_time,
        **honest_report(table),
        "table": str(path),
    }
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print(_honest_text(report, args.preset, table.wall_time))
    return 0
