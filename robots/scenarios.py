"""The paper's fault scenarios on the SCARA, their outcome and its JSON form.

Three scenarios, faults in joint 2 at t = 6 s as in the paper: ``healthy``;
``current-sensor`` (a 0.6 A bias on joint 2's current sensor); ``resistance`` (Ra2 + 2 ohm).
For each: the run, the evaluation of all ARRs with the derivative-free filter, the
detection table, isolation (the signature matrix, then, among the candidates it leaves,
the one whose estimated magnitude explains the residuals best), the estimate, and the
paper's decoupled ARRs evaluated on the same data.

Examples
--------
>>> sysm = ScaraSystem("paper")
>>> res = run_scenario(sysm, "current-sensor")
>>> res.isolated, round(res.estimate.value, 3)
(['i2'], 0.6)
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from bondgraph import BondGraph, I, ParameterChange, SensorBias, Trajectory
from bondgraph.errors import BondGraphError
from bondgraph.estimation import Estimate, estimate
from bondgraph.evaluation import Evaluation
from bondgraph.faults import Fault
from robots.parts import SensorSpec, servo_joint
from robots.system import ScaraSystem

__all__ = [
    "FAULT_TIME",
    "SCENARIOS",
    "Diagnosis",
    "ResidualSummary",
    "ScenarioResult",
    "decoupled_arrs",
    "diagnose",
    "run_scenario",
]

#: When the paper's faults start (s).
FAULT_TIME = 6.0

#: The scenarios by name: the fault each injects (None: healthy).
SCENARIOS: dict[str, Fault | None] = {
    "healthy": None,
    "current-sensor": SensorBias("i2", 0.6, at=FAULT_TIME),
    "resistance": ParameterChange("Ra2", delta=2.0, at=FAULT_TIME),
}

#: Time after an alarm before the estimation window opens (s): lets the filter settle.
ESTIMATION_DELAY = 0.3


@dataclass(frozen=True)
class ResidualSummary:
    """One ARR's outcome in a scenario (the ``residuals`` entries of the JSON)."""

    name: str
    joint: int
    kind: str
    max_ratio_before_fault: float
    alarm: bool
    first_alarm_time: float | None

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "joint": self.joint,
            "kind": self.kind,
            # a residual above a zero threshold has an infinite ratio: JSON has no inf
            "max_ratio_before_fault": round(self.max_ratio_before_fault, 6)
            if math.isfinite(self.max_ratio_before_fault)
            else None,
            "alarm": self.alarm,
            "first_alarm_time": self.first_alarm_time,
        }


@dataclass
class ScenarioResult:
    """Everything one scenario produced."""

    scenario: str
    preset: str
    fault: Fault | None
    run: Trajectory
    evaluation: Evaluation
    residuals: list[ResidualSummary]
    isolated: list[str]
    candidates: list[str]
    estimate: Estimate | None
    estimates: dict[str, Estimate]
    tool_path: np.ndarray
    path_deviation: float | None = None
    decoupled: Evaluation | None = None
    decoupled_names: dict[str, str] = field(default_factory=dict)

    def to_json(self) -> dict:
        """The JSON object of DESIGN.md (plus a few extra keys)."""
        f = self.fault
        fault = None
        if f is not None:
            fault = {"kind": f.kind, "target": f.target, "magnitude": f.magnitude, "time": f.at}
        est = None
        if self.estimate is not None:
            est = {
                "fault": self.estimate.fault,
                "value": self.estimate.value,
                "std_error": self.estimate.std_error,
                "bound": self.estimate.bound,
            }
        return {
            "scenario": self.scenario,
            "preset": self.preset,
            "fault": fault,
            "residuals": [r.to_json() for r in self.residuals],
            "isolated": list(self.isolated),
            "estimate": est,
            "candidates": list(self.candidates),
            "path_deviation": self.path_deviation,
        }


def decoupled_arrs(system: ScaraSystem):
    """The paper's decoupled mechanical ARRs (eqs. 24-27), derived by the tool.

    Each joint alone: its servo with a constant load inertia ``Jz_k`` equal to the arm's
    ``M_kk`` at the task's first pose, no coupling and no gravity, exactly the structure
    of the paper's ARR5-ARR8.  Returns the ARR set and a mapping of its ARR names to
    labels ``"mech k"``.
    """
    p = system.preset
    M = system.graph["arm"].mass(list(system.trajectory.joints(0.0).q))
    bg = BondGraph(f"scara_{p.name}_decoupled")
    for k in (1, 2, 3, 4):
        sub = servo_joint(
            p.motor,
            p.gear4 if k == 4 else p.gear,
            screw_lead=p.lead if k == 4 else None,
            sensors=SensorSpec(
                current=p.current_bound,
                speed=p.speed_bound,
                resolution=p.stroke_resolution if k == 4 else p.angle_resolution,
            ),
        )
        sub.add(I("Jz", float(M[k - 1, k - 1])))
        sub.connect("jl", "Jz")
        bg.include(sub, suffix=str(k))
    arrs = bg.arrs()
    labels = {}
    for a in arrs:
        k = int(re.search(r"(\d+)$", a.junction).group(1))
        if any(s.startswith("i") for s in a.signals) and not a.junction.startswith("je"):
            labels[a.name] = f"mech {k}"
    return arrs, labels


def _summaries(system: ScaraSystem, ev: Evaluation, t_fault: float | None):
    out = []
    for name in ev.names:
        out.append(
            ResidualSummary(
                name=name,
                joint=system.joint_of[name],
                kind=system.kind_of[name],
                max_ratio_before_fault=ev.max_ratio(name, end=t_fault),
                alarm=bool(ev.alarms[name].any()),
                first_alarm_time=ev.first_alarm(name),
            )
        )
    return out


@dataclass(frozen=True)
class Diagnosis:
    """Isolation of one faulty run: signature candidates, their estimates, the best fit."""

    candidates: list[str]
    estimates: dict[str, Estimate]
    best: Estimate | None

    @property
    def isolated(self) -> list[str]:
        return [self.best.fault] if self.best is not None else []


def diagnose(system: ScaraSystem, run: Trajectory, ev: Evaluation, onset: float) -> Diagnosis:
    """Isolate and estimate the fault behind the alarms raised after ``onset``.

    The signature matrix narrows the fired ARRs to candidates; each candidate that is not an
    actuator offset is estimated from :data:`ESTIMATION_DELAY` after the first alarm on, and
    the one whose estimate leaves the smallest residuals relative to the thresholds (the
    smallest :attr:`~bondgraph.estimation.Estimate.fit`) explains the alarms best: isolation
    over time, beyond the signature alone (ERRATA 12).
    """
    sig = system.arrs.signature
    fired = ev.fired(start=onset)
    candidates = sig.isolate(fired)
    first = [ev.first_alarm(n, after=onset) for n, f in fired.items() if f]
    start = (min(first) if first else onset) + ESTIMATION_DELAY
    kinds = {f.name: f.kind for f in sig.faults}
    estimates: dict[str, Estimate] = {}
    for cand in candidates:
        if kinds[cand] == "actuator":
            continue  # an input offset: the estimate would be of the controller's output
        try:
            estimates[cand] = estimate(system.arrs, run, cand, start=start, method="filter")
        except BondGraphError:
            continue
    best = min(estimates.values(), key=lambda e: e.fit) if estimates else None
    return Diagnosis(candidates, estimates, best)


def run_scenario(
    system: ScaraSystem,
    scenario: str,
    *,
    seed: int = 0,
    healthy: Trajectory | None = None,
    decoupled: bool = True,
) -> ScenarioResult:
    """Run one scenario and diagnose it.

    Parameters
    ----------
    system : ScaraSystem
    scenario : {"healthy", "current-sensor", "resistance"}
    seed : int
        Seed of the sensor noise.
    healthy : Trajectory, optional
        A healthy run with the same seed, to measure how far the faulty tool path deviates.
    decoupled : bool
        Also evaluate the paper's decoupled ARRs on the same data.
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}: use one of {', '.join(SCENARIOS)}")
    fault = SCENARIOS[scenario]
    run = system.run([] if fault is None else [fault], seed=seed)
    ev = system.evaluate(run)
    t_fault = fault.at if fault is not None else None
    residuals = _summaries(system, ev, t_fault)
    diagnosis = diagnose(system, run, ev, t_fault) if fault is not None else None
    candidates = diagnosis.candidates if diagnosis else []
    estimates = diagnosis.estimates if diagnosis else {}
    best = diagnosis.best if diagnosis else None
    isolated = diagnosis.isolated if diagnosis else []
    path = system.tool_path(run)
    deviation = None
    if healthy is not None:
        deviation = float(np.max(np.linalg.norm(path - system.tool_path(healthy), axis=1)))
    dec_ev, labels = None, {}
    if decoupled:
        darrs, labels = system.decoupled
        dec_ev = darrs.evaluate(run, method="filter")
    return ScenarioResult(
        scenario=scenario,
        preset=system.preset.name,
        fault=fault,
        run=run,
        evaluation=ev,
        residuals=residuals,
        isolated=isolated,
        candidates=candidates,
        estimate=best,
        estimates=estimates,
        tool_path=path,
        path_deviation=deviation,
        decoupled=dec_ev,
        decoupled_names=labels,
    )
