"""A second robot from the reusable parts: a horizontal two-link planar arm.

Two servo joints (:func:`robots.parts.servo_joint`, a catalog-like motor behind a 50:1
gear) drive a two-link arm moving in a horizontal plane, so gravity does no work and there
is no gravity source.  The arm's coupled rigid-body dynamics are one I-field
(:func:`robots.parts.arm_ifield`) built from two slender rods and a point payload at the
tip.  Each joint has a PIV position loop (encoder position, motor-speed feedback) tuned
with :func:`robots.system.joint_gains`.

Run ``python examples/planar_arm.py`` for the diagnosis of a friction fault on joint 2, or
``bondgraph arrs examples/planar_arm.py:planar_arm`` for the ARRs alone.

Examples
--------
>>> bg = planar_arm()
>>> len(bg.arrs())
6
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp

from bondgraph import BondGraph, ParameterChange, Simulator, Trajectory, Uncertain
from bondgraph.controllers import PIV
from bondgraph.estimation import Estimate, estimate
from bondgraph.evaluation import Evaluation
from bondgraph.faults import Fault
from robots.parts import Link, MotorParams, SensorSpec, arm_ifield, servo_joint
from robots.system import joint_gains

__all__ = [
    "GEAR",
    "LINKS",
    "MOTOR",
    "SENSORS",
    "Diagnosis",
    "arm_field",
    "controllers",
    "diagnose",
    "main",
    "planar_arm",
    "reference",
    "simulate_move",
]

#: A small catalog servomotor (24 V class), every parameter with a bound.
MOTOR = MotorParams(
    K=Uncertain(0.05, 0.0025), Ra=Uncertain(2.0, 0.1), La=Uncertain(0.002, 0.0002),
    Jm=Uncertain(2e-5, 2e-6), fm=Uncertain(1e-4, 1e-5),
)
GEAR = 50.0
#: Current (A) and motor-speed (rad/s) error bounds; a 16-bit encoder on each joint.
SENSORS = SensorSpec(current=0.01, speed=0.05, resolution=2 * math.pi / 2**16)
#: Link lengths (m), link masses and the payload (kg).
LINKS = {"l1": 0.4, "l2": 0.3, "m1": 2.0, "m2": 1.5, "m_payload": 0.5}
SUPPLY = 24.0
FAULT_TIME = 2.0


@dataclass(frozen=True)
class _Tuning:
    """What :func:`robots.system.joint_gains` reads from a preset."""

    motor: MotorParams = MOTOR
    controller: str = "PIV"
    bandwidth: float = 30.0
    damping: float = 0.8


def arm_field():
    """The arm's I-field: rods of masses m1, m2 and lengths l1, l2, a payload at the tip."""
    q1, q2 = sp.symbols("q1 q2")
    L = LINKS
    rows = [(q1, 0, L["l1"], 0), (q2, 0, L["l2"], 0)]
    links = [Link.rod(1, L["m1"], L["l1"]), Link.rod(2, L["m2"], L["l2"]),
             Link.point(2, L["m_payload"])]
    return arm_ifield("arm", ["q1", "q2"], rows, ["revolute", "revolute"], links)


def planar_arm() -> BondGraph:
    """The horizontal two-link arm as one bond graph: two servo joints and the I-field.

    Joint k has the input ``Uk``, the current sensor ``ik``, the motor speed ``omegak``
    and the encoder ``qk``; both load junctions ``jl1``, ``jl2`` drive the I-field ``arm``.
    """
    bg = BondGraph("planar_arm")
    bg.add(arm_field())
    for k in (1, 2):
        bg.include(servo_joint(MOTOR, GEAR, sensors=SENSORS), suffix=str(k))
        bg.connect(f"jl{k}", "arm")
    return bg


def reference(t):
    """Joint references (rad) and rates: two quintic moves, out over 0.2-1.2 s, back 2-3 s.

    Returns ``(q, qdot)``, each of shape ``t.shape + (2,)``.
    """
    t = np.asarray(t, dtype=float)
    start, goal = np.array([0.0, 0.6]), np.array([1.0, -0.4])

    def quintic(t0: float, dur: float):
        s = np.clip((t - t0) / dur, 0.0, 1.0)[..., None]
        ds = np.where((s > 0) & (s < 1), 30 * s**2 * (1 - s) ** 2 / dur, 0.0)
        return 10 * s**3 - 15 * s**4 + 6 * s**5, ds

    s1, ds1 = quintic(0.2, 1.0)
    s2, ds2 = quintic(FAULT_TIME, 1.0)
    q = start + (goal - start) * (s1 - s2)
    return q, (goal - start) * (ds1 - ds2)


def controllers(bg: BondGraph) -> dict[str, PIV]:
    """One PIV per joint, tuned on the arm's inertia at the start pose."""
    q0 = reference(0.0)[0]
    M = bg["arm"].mass(list(q0))
    out = {}
    for k in (1, 2):
        g = joint_gains(_Tuning(), GEAR, float(M[k - 1, k - 1]))
        out[f"U{k}"] = PIV(
            f"q{k}", lambda t, k=k: reference(t)[0][..., k - 1], g.kp, g.ki, limit=SUPPLY,
            kv=g.kv, rate_measure=f"omega{k}",
            rate_setpoint=lambda t, k=k: reference(t)[1][..., k - 1], rate_scale=1 / GEAR,
        )
    return out


def simulate_move(
    faults: tuple[Fault, ...] = (), *, seed: int = 0, t_end: float = 3.5,
    simulator: Simulator | None = None,
) -> Trajectory:
    """Simulate the move (1 kHz sensors) from rest at the start pose, with ``faults``.

    The step is capped at 5 ms: at rest on a constant reference the plant's derivatives
    vanish, and LSODA's first step would otherwise leap over the start of the move.
    """
    sim = simulator or Simulator(planar_arm())
    q0 = reference(0.0)[0]
    x0 = {"x_jl1": float(q0[0]), "x_jl2": float(q0[1])}
    return sim.run(t_end, controllers(sim.graph), 1000.0, faults=faults, seed=seed, x0=x0,
                   rtol=1e-7, atol=1e-9, max_step=0.005)


@dataclass
class Diagnosis:
    """The outcome of :func:`diagnose`: alarms, candidates, the best estimate."""

    evaluation: Evaluation
    fired: dict[str, bool]
    candidates: list[str]
    estimates: dict[str, Estimate]
    isolated: str | None


def diagnose(bg: BondGraph, run: Trajectory, after: float = 0.0) -> Diagnosis:
    """Evaluate the ARRs (filter), isolate by signature, then by the best-fitting estimate."""
    arrs = bg.arrs()
    ev = arrs.evaluate(run, method="filter")
    fired = ev.fired(start=after)
    candidates = arrs.signature.isolate(fired)
    first = [ev.first_alarm(n, after=after) for n, f in fired.items() if f]
    estimates = {}
    kinds = {f.name: f.kind for f in arrs.signature.faults}
    for cand in candidates:
        if kinds[cand] != "actuator":  # an input offset would estimate the controller output
            estimates[cand] = estimate(arrs, run, cand, start=min(first) + 0.1, method="filter")
    best = min(estimates.values(), key=lambda e: e.fit).fault if estimates else None
    return Diagnosis(ev, fired, candidates, estimates, best)


def main() -> None:
    """Derive the ARRs, run a healthy move and a friction fault on joint 2, diagnose both."""
    bg = planar_arm()
    arrs = bg.arrs()
    print(f"{bg.name}: {len(arrs)} ARRs")
    for a in arrs:
        print(f"  {a.name} ({a.junction}): {a.residual}")
    print(arrs.signature)
    sim = Simulator(bg)
    fault = ParameterChange("fm2", factor=3.0, at=FAULT_TIME)
    for label, faults in (("healthy", ()), (f"fm2 x 3 at t = {FAULT_TIME} s", (fault,))):
        d = diagnose(bg, simulate_move(faults, simulator=sim), after=FAULT_TIME if faults else 0)
        fired = [n for n, f in d.fired.items() if f]
        when = ", ".join(f"{n} at t = {d.evaluation.first_alarm(n):.3f} s" for n in fired)
        print(f"\n{label}: fired {when or 'none'}")
        for n in arrs.names:
            print(f"  {n}: max |r|/a = {d.evaluation.max_ratio(n):.3f}")
        if d.isolated:
            print(f"  candidates {', '.join(d.candidates)}; isolated {d.isolated}")
            e = d.estimates[d.isolated]
            print(f"  estimate {e}; faulty fm2 = {e.nominal + e.value:.4g} "
                  f"(true {fault.applied_to(float(MOTOR.fm.nominal)):.4g})")


if __name__ == "__main__":
    main()
