"""Monte-Carlo campaigns on the SCARA: the worker, the default campaign and its report.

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
magnitude, onsets drawn in :data:`ONSET`.  :func:`run_default_campaign` and
:func:`run_honest_study` run and save them; ``scara-fdi campaign`` (:mod:`robots.cli`) is
their command line.

Examples
--------
>>> specs = default_specs(6, seed=0)
>>> [s.fault.family if s.fault else "healthy" for s in specs]
['healthy', 'healthy', 'healthy', 'current-sensor', 'resistance', 'current-sensor']
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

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
from bondgraph.uncertainty import Uncertain, nominal_value
from robots.scara import PAYLOAD, scara_bond_graph
from robots.scenarios import SCENARIOS
from robots.system import ScaraSystem

if TYPE_CHECKING:
    from bondgraph.evaluation import Evaluation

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
    "campaign_report",
    "campaign_text",
    "default_specs",
    "diagnose",
    "honest_report",
    "honest_specs",
    "positive_limits",
    "run_default_campaign",
    "run_honest_study",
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
#: after that it holds still and its current drops below 0.2 A (a resistance fault is
#: invisible while no current flows).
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


def diagnose(
    system: ScaraSystem, run, evaluation: Evaluation | None = None
) -> dict[str, Any]:
    """The diagnosis of one run from its data alone, as :func:`robots.scenarios.diagnose`.

    ``evaluation``: what ``system.diagnoser.evaluate(run)`` just returned (not evaluated
    again).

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
    verdict = system.diagnoser(run, evaluation=evaluation)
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
        # one evaluation serves the alarm columns and the diagnosis (the diagnoser's, with
        # the sensitivities: the residuals and bands agree with system.evaluate's to rounding)
        ev = system.diagnoser.evaluate(run)
        t2 = time.perf_counter()
        f = spec.fault
        row = alarm_summary(ev, None if f is None else f.at)
        diag = diagnose(system, run, ev)  # the data alone: the onset is only for scoring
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
        reference = (
            f"at the paper's magnitude {r.get('detected')}/{r.get('runs')} detected, "
            f"median delay {_fmt(r.get('median_delay'))} s"
            if r.get("runs") else "no run at the paper's magnitude"
        )
        lines.append(
            f"{name}: {reference}; over the sweep missed "
            f"{_fmt(report['missed_detection_rate'][name])}, median delay "
            f"{_fmt(report['median_detection_delay'][name])} s, minimum detectable "
            f"{_fmt(mdm['relative'] if mdm else None)} x, isolation "
            f"{_fmt(report['isolation_accuracy'][name])}"
        )
    lines.append(f"table: {report['table']}")
    lines += [f"figure: {p}" for p in report["figures"]]
    return "\n".join(lines)


def _run_and_save(
    specs: list,
    worker: ScaraWorker | HonestWorker,
    preset: str,
    out: str | Path,
    stem: str,
    fmt: str,
    workers: int | None,
    scheduler: str | None,
    progress: bool,
) -> tuple[CampaignTable, Path]:
    """Run ``specs`` on ``worker`` and save the table as ``out/stem.fmt``."""
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    if scheduler is None:
        scara_system(preset)  # compiled once here: forked workers inherit it
    table = run_campaign(specs, worker, workers=workers, scheduler=scheduler, progress=progress)
    return table, table.save(folder / f"{stem}.{fmt}")


def run_default_campaign(
    runs: int = 1000,
    seed: int = 0,
    preset: str = "paper",
    *,
    healthy: int | None = None,
    out: str | Path = "scara-fdi-campaign",
    fmt: str = "csv",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the default campaign (:func:`default_specs`), save its table and figures.

    Writes ``campaign.csv`` (or ``.parquet``) and the figures into ``out``.

    Parameters
    ----------
    runs, seed, preset, healthy
        As :func:`default_specs`.
    out : str or Path
        The folder (created).
    fmt : {"csv", "parquet"}
        Table format (parquet needs pyarrow).
    workers : int, optional
        Local worker processes (all cores by default).
    scheduler : str, optional
        A Dask scheduler address instead of local processes.
    progress : bool
        A progress bar on stderr.

    Returns
    -------
    dict
        :func:`campaign_report`.

    Raises
    ------
    ValueError
        ``runs`` or ``workers`` below 1.

    Examples
    --------
    >>> run_default_campaign(0)
    Traceback (most recent call last):
    ...
    ValueError: runs must be >= 1, got 0
    """
    if runs < 1:
        raise ValueError(f"runs must be >= 1, got {runs}")
    specs = default_specs(runs, seed, preset, healthy)
    table, path = _run_and_save(
        specs, ScaraWorker(preset), preset, out, "campaign", fmt, workers, scheduler, progress
    )
    stats = table.statistics()
    figures = [str(p) for p in save_figures(table, Path(out), stats=stats)]
    return campaign_report(
        table, preset=preset, seed=seed, table_path=str(path), figures=figures, stats=stats
    )


def run_honest_study(
    runs: int,
    seed: int = 0,
    preset: str = "paper",
    *,
    out: str | Path = "scara-fdi-campaign",
    fmt: str = "csv",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run the honest-plant study (:func:`honest_specs`, ``runs`` per cell) and save it.

    Writes ``honest.csv`` (or ``.parquet``) into ``out``.

    Parameters
    ----------
    runs : int
        Runs per cell.
    seed, preset
        As :func:`honest_specs`.
    out, fmt, workers, scheduler, progress
        As :func:`run_default_campaign`.

    Returns
    -------
    dict
        ``preset``, ``seed``, ``runs_per_cell``, ``wall_time``, the keys of
        :func:`honest_report` and ``table`` (the file written).

    Examples
    --------
    >>> run_honest_study(2, workers=0)
    Traceback (most recent call last):
    ...
    ValueError: workers must be >= 1, got 0
    """
    specs = honest_specs(runs, seed, preset)
    table, path = _run_and_save(
        specs, HonestWorker(preset), preset, out, "honest", fmt, workers, scheduler, progress
    )
    return {
        "preset": preset,
        "seed": seed,
        "runs_per_cell": runs,
        "wall_time": table.wall_time,
        **honest_report(table),
        "table": str(path),
    }


def campaign_text(report: dict[str, Any]) -> str:
    """The report of :func:`run_default_campaign` (or :func:`run_honest_study`) as text.

    Parameters
    ----------
    report : dict

    Returns
    -------
    str

    Examples
    --------
    >>> print(campaign_text({"preset": "paper", "wall_time": 1.0, "inside": {
    ...     "false_alarms": 0, "runs": 3, "ci95": [0.0, 0.7], "max_ratio": 0.5},
    ...     "outside": {}}))
    SCARA honest-plant study (paper), 1.0 s
    inside the assumptions: 0 false alarms in 3 runs (95 % upper bound 0.7), max |r|/a 0.5
    outside them:
    """
    if "inside" in report:
        return _honest_text(report, report["preset"], report["wall_time"])
    return _text(report)
