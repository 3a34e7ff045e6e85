"""A typed user program over the public API, checked by mypy (tests/test_typing.py).

It is never run; mypy reads it with the package's annotations (``py.typed``) and reports a
call that the annotations reject, a public function without annotations that it calls, or a
result type that is not what users are told.  Errors inside the package are not reported
here: this checks the interface, not the implementation.
"""

from __future__ import annotations

import numpy as np
import sympy as sp

from bondgraph import ARRSet, BondGraph, Df, MSe, One, R, Uncertain, simulate
from bondgraph.diagnosis import Diagnosis, diagnose
from bondgraph.evaluation import Evaluation
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.simulate import Trajectory
from codegen import ExpressionSet
from robots.scara import Scara


def model() -> BondGraph:
    bg = BondGraph("rc")
    u = bg.add(MSe("U"))
    j = bg.add(One("j"))
    r = bg.add(R("R1", Uncertain(10.0, 1.0)))
    i = bg.add(Df("i", 0.01))
    for a, b in [(u, j), (j, r), (j, i)]:
        bg.connect(a, b)
    return bg


bg: BondGraph = dc_motor_joint()
arrs: ARRSet = bg.arrs()
names: tuple[str, ...] = arrs.names
residual: sp.Expr = arrs[0].residual
threshold: sp.Expr = arrs[0].threshold
run: Trajectory = simulate(bg, t_end=1.0, inputs={"U": 24.0}, rate=1000.0, seed=0)
t: np.ndarray = run.t
ev: Evaluation = arrs.evaluate(run)
alarms: np.ndarray = ev.alarms[names[0]]
verdict: Diagnosis = diagnose(arrs, run)
status: str = verdict.status
x, dx = sp.symbols("x dx")
fn: ExpressionSet = ExpressionSet("osc", {"r": dx + 3.0 * x}, {"x": [x, dx]}, {})
arm = Scara(r1=0.4, r2=0.3, d1=0.5)
pose: np.ndarray = arm.fk((0.1, 0.2, 0.0, 0.05))
q: np.ndarray = arm.ik(pose[:3, 3])

# diagnosis, signatures, estimation
from bondgraph.campaign import FaultFamily, draw_runs  # noqa: E402
from bondgraph.diagnosis import Diagnoser  # noqa: E402
from bondgraph.estimation import Estimate, estimate  # noqa: E402
from bondgraph.faults import ParameterChange, SensorBias  # noqa: E402
from bondgraph.signature import FaultSignatureMatrix  # noqa: E402
from robots.system import ScaraSystem  # noqa: E402

signature: FaultSignatureMatrix = arrs.signature
candidates: list[str] = signature.isolate({"ARR1": True, "ARR2": False})
faulty: Trajectory = simulate(
    bg, t_end=1.0, inputs={"U": 24.0}, rate=1000.0, seed=0,
    faults=[SensorBias("i", 0.6, at=0.5), ParameterChange("Ra", 2.0, at=0.5)],
)
fit: Estimate = estimate(arrs, faulty, "Ra", start=0.6)
diagnoser = Diagnoser(arrs)
verdict2: Diagnosis = diagnoser(faulty)
specs = draw_runs(
    {"Ra": Uncertain(8.13, 0.5)}, healthy=1, faulty=1,
    families=[FaultFamily("bias", "sensor", "i", 0.6)], magnitudes=[1.0], onset=(0.5, 0.6),
    seed=0,
)
robot = ScaraSystem("paper")
robot_arrs: ARRSet = robot.arrs
