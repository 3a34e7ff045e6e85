"""The paper's fault scenarios on the SCARA, their outcome and its JSON form.

Three scenarios, faults in joint 2 at t = 6 s as in the paper: ``healthy``;
``current-sensor`` (a 0.6 A bias on joint 2's current sensor); ``resistance`` (Ra2 + 2 ohm).
For each: the run, the evaluation of all ARRs with the derivative-free filter, the
detection table, the diagnosis from the data alone (:mod:`bondgraph.diagnosis`: first
alarm, onset estimate, every single-fault hypothesis tested for consistency with every ARR),
the estimates, and the paper's decoupled ARRs evaluated on the same data.

Examples
--------
>>> sysm = ScaraSystem("paper")
>>> res = run_scenario(sysm, "current-sensor")
>>> res.isolated, round(res.estimate.value, 3)
(['i2'], 0.6)
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from bondgraph import ParameterChange, SensorBias, Trajectory
from bondgraph.diagnosis import Diagnosis as FaultDiagnosis
from bondgraph.errors import BondGraphError
from bondgraph.estimation import Estimate, estimate
from bondgraph.evaluation import Evaluation
from bondgraph.faults import Fault
from robots.system import ScaraSystem, decoupled_arrs

__all__ = [
    "FAULT_TIME",
    "SCENARIOS",
    "Diagnosis",
    "ResidualSummary",
    "ScenarioResult",
    "decoupled_arrs",
    "diagnose",
    "run_faults",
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
    diagnosis: FaultDiagnosis | None = None
    faults: tuple[Fault, ...] = ()

    def to_json(self) -> dict:
        """The outcome as a JSON object of plain values.

        Keys: ``scenario``, ``preset``, ``fault`` (``kind``, ``target``, ``magnitude``,
        ``time``, or None when healthy), ``faults`` (all injected faults, same form),
        ``residuals`` (one object per ARR), ``isolated``, ``estimate`` (the best
        consistent hypothesis: ``fault``, ``value``, ``guaranteed`` interval or None),
        ``candidates``, ``path_deviation`` and ``diagnosis``.
        """
        f = self.fault
        fault = None
        if f is not None:
            fault = {"kind": f.kind, "target": f.target, "magnitude": f.magnitude, "time": f.at}
        est = None
        best = self.diagnosis.best if self.diagnosis is not None else None
        if best is not None:  # the best consistent hypothesis, from the diagnosis window
            est = {
                "fault": best.fault,
                "value": best.estimate,
                "guaranteed": None if best.bound is None else list(best.bound),
            }
        return {
            "scenario": self.scenario,
            "preset": self.preset,
            "fault": fault,
            "faults": [
                {"kind": g.kind, "target": g.target, "magnitude": g.magnitude, "time": g.at}
                for g in self.faults
            ],
            "residuals": [r.to_json() for r in self.residuals],
            "isolated": list(self.isolated),
            "estimate": est,
            "candidates": list(self.candidates),
            "path_deviation": self.path_deviation,
            "diagnosis": None if self.diagnosis is None else self.diagnosis.to_json(),
        }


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
    """The diagnosis of one run: the verdict from the data alone, and the estimates.

    Attributes
    ----------
    verdict : bondgraph.diagnosis.Diagnosis
        Status, first alarm, onset estimate, every hypothesis tested.
    candidates : list of str
        The consistent hypotheses, best first.
    estimates : dict of str to Estimate
        The least-squares estimate of each consistent sensor, parameter or input-offset
        hypothesis on the diagnosis window (with its statistical and worst-case figures).
    best : Estimate or None
        The best consistent hypothesis' estimate.
    """

    verdict: FaultDiagnosis
    candidates: list[str]
    estimates: dict[str, Estimate]
    best: Estimate | None

    @property
    def isolated(self) -> list[str]:
        """The fault's name when the verdict is ``isolated`` (else empty)."""
        return self.verdict.isolated


def diagnose(system: ScaraSystem, run: Trajectory) -> Diagnosis:
    """Detect, date, isolate and estimate a fault from the run's data alone.

    The true onset is never read: :class:`bondgraph.diagnosis.Diagnoser` finds the first
    alarm, estimates the onset and tests every single-fault hypothesis (sensor biases,
    parameter changes, input offsets and gains) for consistency with every ARR.  The
    consistent ones are also estimated by :func:`~bondgraph.estimation.estimate` on the
    diagnosis window, for the tables and the running-estimate figures.
    """
    verdict = system.diagnoser(run)
    names = [c.fault for c in verdict.consistent]
    estimates: dict[str, Estimate] = {}
    if verdict.window is not None:
        start = verdict.window[0] + ESTIMATION_DELAY * (not verdict.settled)
        for c in verdict.consistent:
            if c.kind == "pair" or c.fault.endswith(":gain"):
                continue
            try:
                estimates[c.fault] = estimate(
                    system.arrs, run, c.fault, start=start, method="filter"
                )
            except BondGraphError:
                continue
    best = estimates.get(names[0]) if names else None
    return Diagnosis(verdict, names, estimates, best)


def run_scenario(
    system: ScaraSystem,
    scenario: str,
    *,
    seed: int = 0,
    healthy: Trajectory | None = None,
    decoupled: bool = True,
) -> ScenarioResult:
    """Run one of the paper's scenarios and diagnose it.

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
    faults = [] if fault is None else [fault]
    return run_faults(
        system, faults, seed=seed, healthy=healthy, decoupled=decoupled, name=scenario
    )


def run_faults(
    system: ScaraSystem,
    faults: Sequence[Fault],
    *,
    seed: int = 0,
    healthy: Trajectory | None = None,
    decoupled: bool = True,
    name: str = "custom",
    params: Mapping[str, float] | None = None,
) -> ScenarioResult:
    """Run the task with any faults (none: healthy) and diagnose it from the data alone.

    Parameters as :func:`run_scenario`; ``faults`` are injected into the plant (their
    times are used only to report the healthy part of the run), ``params`` are the true
    plant's parameter values (the diagnosis keeps the nominal ones).
    """
    faults = list(faults)
    run = system.run(faults, seed=seed, params=params)
    ev = system.evaluate(run)
    t_fault = min((f.at for f in faults), default=None)
    residuals = _summaries(system, ev, t_fault)
    diagnosis = diagnose(system, run)  # from the data alone: the onset is not passed
    path = system.tool_path(run)
    deviation = None
    if healthy is not None:
        deviation = float(np.max(np.linalg.norm(path - system.tool_path(healthy), axis=1)))
    dec_ev, labels = None, {}
    if decoupled:
        darrs, labels = system.decoupled
        dec_ev = darrs.evaluate(run, method="filter")
    return ScenarioResult(
        scenario=name,
        preset=system.preset.name,
        fault=faults[0] if faults else None,
        run=run,
        evaluation=ev,
        residuals=residuals,
        isolated=diagnosis.isolated,
        candidates=diagnosis.candidates,
        estimate=diagnosis.best,
        estimates=diagnosis.estimates,
        tool_path=path,
        path_deviation=deviation,
        decoupled=dec_ev,
        decoupled_names=labels,
        diagnosis=diagnosis.verdict,
        faults=tuple(faults),
    )
