"""A six-axis arm diagnosed end to end: the UR5 from its URDF, motors, a pick-and-place.

The arm is Universal Robots' UR5 as shipped by the ``example-robot-data`` wheel (its URDF,
parsed by Pinocchio), driven by six servo joints of :data:`UR5_DRIVES` (two motor sizes
behind 100:1 gears), carrying an uncertain payload of 0 to 1 kg.  The diagnosis model
is :func:`robots.from_urdf`: 18 ARRs (per joint an electrical, a kinematic and a
mechanical one), the rigid body numeric (Pinocchio's RNEA on the filtered signals).

The plant is simulated with the same rigid-body library: forward dynamics
``pinocchio.aba`` with the rotors' reflected inertia ``N^2 Jm`` as armature, the motors'
electrical mesh and viscous friction, each joint under a computed-torque position loop
(RNEA feed-forward on the reference, PD on the joint, the voltage from the motor model, the
supply clipped); sensors as declared: currents and motor speeds within their bounds,
encoders quantised.

Examples
--------
>>> ur5_urdf().endswith("ur5_robot.urdf")     # simulate and diagnose: docs/robots.md
True
>>> len(UR5_DRIVES["motors"]), UR5_DRIVES["joints"]["default"]["gear"]
(2, 100.0)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import metadata

import numpy as np

from bondgraph.diagnosis import Diagnoser, Diagnosis
from bondgraph.errors import DataError, ModelError
from bondgraph.evaluation import Evaluation
from bondgraph.faults import ActuatorFault, Fault, ParameterChange, SensorBias
from bondgraph.simulate import Trajectory
from bondgraph.uncertainty import Uncertain
from robots.describe import DescriptionError, Robot, from_urdf

__all__ = [
    "FAULT_TIME",
    "UR5_DRIVES",
    "UR5_FAULTS",
    "UR5_TORQUE_SENSORS",
    "UR5_WAYPOINTS",
    "ArmDiagnosis",
    "SixAxisArm",
    "default_waypoints",
    "parse_fault",
    "pick_and_place",
    "task_duration",
    "ur5_urdf",
    "with_torque_sensors",
]

#: The drive table of the UR5 example.  The numbers are plausible for the class of drive,
#: not a datasheet: a 48 V frameless servomotor of about 0.6 N m continuous torque for the
#: base, shoulder and elbow (UR5: 150 N m joints) and of about 0.15 N m for the wrists
#: (28 N m joints), each behind a 100:1 strain-wave gear (the ratio class of such arms);
#: torque constants and resistances of the order of maxon EC-i / Kollmorgen KBM catalogue
#: entries of that size, friction and rotor inertia rounded.  Every motor parameter is
#: known to 2 % (K, Ra, La, Jm) or 10 % (fm); the gears are exact.  Sensors: current to
#: 20 mA, motor speed to 0.2 rad/s, a 2^18-count encoder at each joint.
UR5_DRIVES: dict = {
    "motors": {
        "large": {
            "K": 0.125, "Ra": 0.4, "La": 6e-4, "Jm": 4e-5,
            "fm": {"nominal": 1e-4, "delta": 1e-5}, "tolerance": 0.02,
        },
        "small": {
            "K": 0.06, "Ra": 1.0, "La": 5e-4, "Jm": 1e-5,
            "fm": {"nominal": 3e-5, "delta": 3e-6}, "tolerance": 0.02,
        },
    },
    "joints": {
        "1": {"motor": "large", "gear": 100.0},
        "2": {"motor": "large", "gear": 100.0},
        "3": {"motor": "large", "gear": 100.0},
        "default": {"motor": "small", "gear": 100.0},
    },
    "sensors": {"current": 0.02, "speed": 0.2, "resolution": 2 * math.pi / 2**18},
    "payload": {"mass": {"nominal": 0.5, "delta": 0.5}, "com": [0.0, 0.1, 0.0]},
}

#: Joint torque sensors of the UR5 example with them (joint index: error bound, N m):
#: strain gauges between the gear's output and the link on the shoulder (a 150 N m joint,
#: 0.2 N m: about 0.15 % of its rating, the class of such sensors) and on the second
#: wrist joint (28 N m, 0.05 N m).
UR5_TORQUE_SENSORS = {2: 0.2, 5: 0.05}

#: Joint-space poses of the task (rad): home, pick (above the part), place.
UR5_WAYPOINTS = (
    (0.0, -1.2, 1.4, -1.77, -1.57, 0.0),
    (0.6, -0.9, 1.5, -2.2, -1.2, 0.6),
    (-0.6, -1.0, 1.2, -1.8, -1.9, -0.4),
)
#: The task: rest, to pick, dwell, to place, dwell (s).
_SEGMENTS = (("rest", 0.1), ("move", 0.6), ("rest", 0.1), ("move", 0.8), ("rest", 0.1))
#: Faults start here (s), in the move from pick to place.
FAULT_TIME = 0.9
SUPPLY = 48.0
#: The example's faults: the torque constant of joint 2's motor down 30 % (demagnetised
#: magnets), the friction of joint 5's drive up 20-fold (a gear losing its lubricant).
UR5_FAULTS = {
    "joint 2": ParameterChange("K2", factor=0.7, at=FAULT_TIME),
    "joint 5": ParameterChange("fm5", factor=20.0, at=FAULT_TIME),
}


def parse_fault(spec: str, at: float = FAULT_TIME) -> Fault:
    """A fault from ``PARAM*FACTOR[@TIME]`` or ``PARAM+DELTA[@TIME]`` (``-DELTA`` too), or
    from a SPEC of ``scara-fdi --fault`` (``bias:SENSOR:VALUE@T``, ``change:PARAM:DELTA@T``,
    ``factor:PARAM:FACTOR@T``, ``actuator:INPUT:OFFSET@T``, ``actuator-gain:INPUT:GAIN@T``).

    Examples
    --------
    >>> parse_fault("K2*0.7@0.5")
    ParameterChange(parameter='K2', delta=0.0, at=0.5, factor=0.7)
    >>> parse_fault("fm5+0.001").delta
    0.001
    >>> parse_fault("bias:q5:0.002@0.9")
    SensorBias(sensor='q5', bias=0.002, at=0.9)
    """
    text = spec.strip()
    if ":" in text:
        import argparse

        from robots.cli import parse_fault as parse_spec

        try:
            return parse_spec(text)
        except argparse.ArgumentTypeError as exc:
            raise ModelError(str(exc)) from None
    when = at
    if "@" in text:
        text, _, t = text.partition("@")
        when = _float(t, spec, "time")
    for op in ("*", "+", "-"):
        name, sep, value = text.partition(op)
        if sep and name.strip():
            v = _float(value, spec, "value")
            name = name.strip()
            if op == "*":
                return ParameterChange(name, factor=v, at=when)
            return ParameterChange(name, delta=v if op == "+" else -v, at=when)
    raise ModelError(f"fault {spec!r}: expected PARAM*FACTOR[@TIME] or PARAM+DELTA[@TIME]")


def _float(text: str, spec: str, what: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ModelError(f"fault {spec!r}: the {what} {text!r} is not a number") from None


def with_torque_sensors(
    drives: Mapping, bounds: Mapping[int | str, float] | None = None
) -> dict:
    """A copy of the drive table ``drives`` with joint torque sensors on some joints.

    ``bounds`` maps a joint (its 1-based index or its name in the table) to the torque
    sensor's error bound in N m (default :data:`UR5_TORQUE_SENSORS`); the joint keeps its
    drive (its own entry in ``joints``, else ``default``) and its other sensors.

    Examples
    --------
    >>> t = with_torque_sensors(UR5_DRIVES)
    >>> t["joints"]["5"]
    {'motor': 'small', 'gear': 100.0, 'sensors': {'torque': 0.05}}
    >>> "sensors" in UR5_DRIVES["joints"]["2"]
    False
    """
    joints = {k: dict(v) for k, v in drives.get("joints", {}).items()}
    for key, bound in (UR5_TORQUE_SENSORS if bounds is None else bounds).items():
        key = str(key)
        spec = dict(joints.get(key, joints.get("default", {})))
        spec["sensors"] = {**dict(spec.get("sensors", {})), "torque": float(bound)}
        joints[key] = spec
    return {**drives, "joints": joints}


def ur5_urdf() -> str:
    """The path of the UR5's URDF in the ``example-robot-data`` wheel.

    Raises
    ------
    DescriptionError
        The wheel is not installed (``pip install 'bondgraph-fdi[robots]'``).
    """
    try:
        files = metadata.files("example-robot-data") or []
    except metadata.PackageNotFoundError:
        files = []
    for f in files:
        if str(f).endswith("ur_description/urdf/ur5_robot.urdf"):
            return str(f.locate())
    raise DescriptionError(
        "the UR5 URDF comes from the example-robot-data wheel: "
        "pip install 'bondgraph-fdi[robots]'"
    )


def pick_and_place(t, waypoints: Sequence[Sequence[float]] = UR5_WAYPOINTS):
    """Joint references ``(q, qd, qdd)`` of the task, quintic moves between the poses.

    Each array has shape ``t.shape + (6,)``; at rest before, between and after the moves.

    Examples
    --------
    >>> q, qd, qdd = pick_and_place(np.array([0.0, 0.4, 2.0]))
    >>> q[0].tolist() == list(UR5_WAYPOINTS[0]), float(abs(qd[2]).max()), q.shape
    (True, 0.0, (3, 6))
    """
    t = np.asarray(t, dtype=float)
    w = np.asarray(waypoints, dtype=float)
    q = np.broadcast_to(w[0], (*t.shape, w.shape[1])).copy()
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    t0, k = 0.0, 0
    for kind, dur in _SEGMENTS:
        if kind == "move":
            s = np.clip((t - t0) / dur, 0.0, 1.0)[..., None]
            inside = (s > 0) & (s < 1)
            step = w[k + 1] - w[k]
            q += step * (10 * s**3 - 15 * s**4 + 6 * s**5)
            qd += np.where(inside, step * 30 * s**2 * (1 - s) ** 2 / dur, 0.0)
            qdd += np.where(inside, step * 60 * s * (1 - s) * (1 - 2 * s) / dur**2, 0.0)
            k += 1
        t0 += dur
    return q, qd, qdd


def default_waypoints(robot: Robot, swing: float = 0.4) -> np.ndarray:
    """Poses for any arm: the middle of each joint's range (0 if it holds), then +-swing.

    Examples
    --------
    >>> from robots.describe import EXAMPLE_TABLE, from_dh, point_link
    >>> r = from_dh([(0.0, 0.0, 0.4, 0.0)], links=[point_link(1, 1.0)], motors=EXAMPLE_TABLE)
    >>> default_waypoints(r).round(2).tolist()
    [[0.0], [0.4], [-0.4]]
    """
    n = len(robot.joints)
    home = np.zeros(n)
    if robot.limits is not None:
        lo, hi = robot.limits[:, 0], robot.limits[:, 1]
        home = np.where((lo <= 0) & (hi >= 0), 0.0, (lo + hi) / 2)
        up = np.minimum(home + swing, hi)
        down = np.maximum(home - swing, lo)
    else:
        up, down = home + swing, home - swing
    return np.array([home, up, down])


def task_duration() -> float:
    """The task's length (s)."""
    return float(sum(d for _, d in _SEGMENTS))


@dataclass
class ArmDiagnosis:
    """Alarms, the consistent fault candidates and the joints they point to.

    ``status``, ``candidates`` and ``isolated`` are the verdict of
    :class:`bondgraph.diagnosis.Diagnoser` (kept whole in ``diagnosis``): the candidates
    are the faults consistent with every residual over the window after the estimated
    onset, best fit first; ``isolated`` is set only when one alone is consistent.
    """

    evaluation: Evaluation
    alarms: list[str]
    candidates: list[str]
    joints: list[int] = field(default_factory=list)
    first_alarm: float | None = None
    estimates: dict = field(default_factory=dict)
    isolated: str | None = None
    status: str = "healthy"
    diagnosis: Diagnosis | None = None

    def to_dict(self) -> dict:
        """A JSON-ready summary."""
        return {
            "status": self.status,
            "alarms": self.alarms,
            "candidates": self.candidates,
            "joints": self.joints,
            "first_alarm": self.first_alarm,
            "isolated": self.isolated,
            "diagnosis": None if self.diagnosis is None else self.diagnosis.to_json(),
            "estimates": {k: {"delta": e.value, "fit": e.fit} for k, e in self.estimates.items()},
            "max_ratio": {n: self.evaluation.max_ratio(n) for n in self.evaluation.names},
        }


class SixAxisArm:
    """A described serial arm (the UR5 by default) running a task, with its diagnosis.

    Parameters
    ----------
    urdf : str, optional
        A URDF path (default :func:`ur5_urdf`).
    drives : mapping or path
        The drive table (:mod:`robots.describe`), default :data:`UR5_DRIVES`.
    rate : float
        Sensor sampling rate (Hz).
    waypoints : sequence of poses, optional
        The task's poses (default :data:`UR5_WAYPOINTS`; one per joint each).
    """

    def __init__(
        self,
        urdf: str | None = None,
        drives: Mapping | str = UR5_DRIVES,
        rate: float = 1000.0,
        waypoints: Sequence[Sequence[float]] | None = None,
    ) -> None:
        self.robot: Robot = from_urdf(urdf or ur5_urdf(), motors=drives)
        self.rate = float(rate)
        n = len(self.robot.joints)
        if waypoints is None:
            waypoints = UR5_WAYPOINTS if urdf is None else default_waypoints(self.robot)
        self.waypoints = np.asarray(waypoints, dtype=float)
        if self.waypoints.ndim != 2 or self.waypoints.shape[1] != n:
            raise ModelError(f"{self.robot.name}: waypoints must be poses of {n} joints")
        self.n = n

    # -- the model -------------------------------------------------------------------------
    @cached_property
    def arrs(self):
        """The robot's ARRs (numeric rigid body)."""
        return self.robot.arrs()

    def reference(self, t):
        """``(q, qd, qdd)`` of the task at ``t``."""
        return pick_and_place(t, self.waypoints)

    @property
    def duration(self) -> float:
        return task_duration()

    def nominal_params(self) -> dict[str, float]:
        """Every motor parameter and the payload at its nominal value."""
        out = {}
        for k, j in enumerate(self.robot.joints, start=1):
            m = self.robot.drives.motors[j]
            for key in ("K", "Ra", "La", "Jm", "fm"):
                out[f"{key}{k}"] = float(getattr(getattr(m, key), "nominal", getattr(m, key)))
            out[f"N{k}"] = self.robot.gear(k)
        out["m_payload"] = self._payload()[0]
        return out

    def _payload(self) -> tuple[float, float, float]:
        """(nominal, lower, upper) of the payload mass (kg)."""
        p = self.robot.drives.payload
        if p is None:
            return 0.0, 0.0, 0.0
        m = p["mass"]
        if isinstance(m, Uncertain):
            return float(m.nominal), float(m.lower), float(m.upper)
        return float(m), float(m), float(m)

    def draw_params(self, seed: int) -> dict[str, float]:
        """Plant parameters drawn uniformly inside their declared bounds (and the payload).

        Examples
        --------
        >>> arm = SixAxisArm()
        >>> 0.0 <= arm.draw_params(1)["m_payload"] <= 1.0
        True
        """
        return self._drawn(seed, lambda rng, lo, hi: rng.uniform(lo, hi))

    def corner_params(self, seed: int) -> dict[str, float]:
        """Plant parameters at a corner of the box: each uncertain one (and the payload) at
        its lower or its upper bound, the side drawn at random.

        Examples
        --------
        >>> arm = SixAxisArm()
        >>> arm.corner_params(1)["m_payload"] in (0.0, 1.0)
        True
        """
        return self._drawn(seed, lambda rng, lo, hi: hi if rng.random() < 0.5 else lo)

    def _drawn(
        self, seed: int, pick: Callable[[np.random.Generator, float, float], float]
    ) -> dict[str, float]:
        """Every uncertain motor parameter and the payload by ``pick(rng, lower, upper)``."""
        rng = np.random.default_rng(seed)
        out = self.nominal_params()
        for k, j in enumerate(self.robot.joints, start=1):
            m = self.robot.drives.motors[j]
            for key in ("K", "Ra", "La", "Jm", "fm"):
                v = getattr(m, key)
                if isinstance(v, Uncertain):
                    out[f"{key}{k}"] = float(pick(rng, v.lower, v.upper))
        _, lo, hi = self._payload()
        out["m_payload"] = float(pick(rng, lo, hi))
        return out

    # -- the plant -------------------------------------------------------------------------
    def _plant_model(self, params: Mapping[str, float]):
        """The rigid body with the run's payload and the rotors' reflected inertia."""
        import pinocchio as pin

        model = pin.Model(self.robot.rigid_body.model)
        nom = self._payload()[0]
        p = self.robot.drives.payload
        if p is not None and params["m_payload"] != nom:
            last = model.njoints - 1
            extra = pin.Inertia(1.0, np.array(p["com"], float), np.zeros((3, 3)))
            pi = model.inertias[last].toDynamicParameters()
            pi = pi + (params["m_payload"] - nom) * extra.toDynamicParameters()
            model.inertias[last] = pin.Inertia.FromDynamicParameters(pi)
        return model

    def _gains(self):
        """PD gains per joint: 12 Hz bandwidth, damping 0.9, on M_kk + N^2 Jm at home."""
        import pinocchio as pin

        model = self.robot.rigid_body.model
        M = pin.crba(model, model.createData(), self.waypoints[0])
        p = self.nominal_params()
        J = np.array([M[k, k] + p[f"N{k + 1}"] ** 2 * p[f"Jm{k + 1}"] for k in range(self.n)])
        w = 2 * math.pi * 12.0
        return J * w**2, 2 * 0.9 * J * w

    def run(
        self,
        faults: Sequence[Fault] = (),
        seed: int | None = 0,
        params: Mapping[str, float] | None = None,
        t_end: float | None = None,
        substeps: int = 4,
    ) -> Trajectory:
        """Simulate the task with ``faults`` (parameter changes of the plant) and sample it.

        ``params`` are the plant's parameters (default nominal; :meth:`draw_params` for a
        healthy plant inside its bounds); ``seed`` draws the sensor noise (None: exact).
        The integrator is the classical Runge-Kutta scheme with ``substeps`` steps per
        sample (0.25 ms at 1 kHz: a tenth of the fastest electrical time constant, where
        its error per step is ~1e-5 of the fast mode; a fault changes the plant at the
        step where it starts).
        """
        import pinocchio as pin

        n = self.n
        p = {**self.nominal_params(), **dict(params or {})}
        sensors = {s.name for s in self.robot.graph.of_type(_sensor())}
        for f in faults:
            if isinstance(f, ParameterChange) and f.parameter in p:
                continue
            if isinstance(f, SensorBias) and f.sensor in sensors:
                continue
            if isinstance(f, ActuatorFault) and f.input in {f"U{k}" for k in range(1, n + 1)}:
                continue
            raise ModelError(
                f"{self.robot.name}: fault {f!r} is not a change of a plant parameter "
                f"({', '.join(sorted(p))}), a bias of a sensor ({', '.join(sorted(sensors))}) "
                f"or a fault on a drive input (U1..U{n})"
            )
        params_faults = [f for f in faults if isinstance(f, ParameterChange)]
        drive_faults = [
            (int(f.input[1:]) - 1, f) for f in faults if isinstance(f, ActuatorFault)
        ]
        model = self._plant_model(p)
        data = model.createData()
        ctrl = self.robot.rigid_body.model  # the controller's nominal model
        cdata = ctrl.createData()
        kp, kd = self._gains()
        nom = self.nominal_params()
        N = np.array([p[f"N{k}"] for k in range(1, n + 1)])

        def values(t):
            v = dict(p)
            for f in params_faults:
                if t >= f.at - 1e-12:
                    v[f.parameter] = f.applied_to(v[f.parameter])
            return {key: np.array([v[f"{key}{k}"] for k in range(1, n + 1)])
                    for key in ("K", "Ra", "La", "Jm", "fm")}

        nK, nRa, nJm, nfm = (
            np.array([nom[f"{key}{k}"] for k in range(1, n + 1)]) for key in ("K", "Ra", "Jm", "fm")
        )
        t_end = float(t_end or self.duration)
        steps = round(t_end * self.rate) * substeps
        h = 1.0 / (self.rate * substeps)
        # the reference at every half step, at once
        half = np.arange(2 * steps + 1) * (h / 2)
        R = [np.ascontiguousarray(x) for x in self.reference(half)]

        def rhs(j, x, par):
            """State derivative and voltage at half step j."""
            q, qd, i = x[:n], x[n : 2 * n], x[2 * n :]
            qr, qdr, qddr = R[0][j], R[1][j], R[2][j]
            tau = pin.rnea(ctrl, cdata, qr, qdr, qddr) + kp * (qr - q) + kd * (qdr - qd)
            i_ref = tau / (N * nK) + (nJm * N * qddr + nfm * N * qdr) / nK
            u = np.clip(nRa * i_ref + nK * N * qd, -SUPPLY, SUPPLY)
            applied = u
            if drive_faults:  # the drive delivers gain * u + offset of the commanded u
                applied = u.copy()
                for k, f in drive_faults:
                    if j * h / 2 >= f.at - 1e-12:
                        applied[k] = f.applied_to(applied[k])
            tq = N * par["K"] * i - N**2 * par["fm"] * qd
            qdd = pin.aba(model, data, q, qd, tq)
            di = (applied - par["Ra"] * i - par["K"] * N * qd) / par["La"]
            return np.concatenate([qd, qdd, di]), u

        q0 = self.waypoints[0]
        par = values(0.0)
        model.armature[:] = N**2 * par["Jm"]
        # at rest on the first pose, the currents holding the arm against gravity
        g0 = pin.computeGeneralizedGravity(model, data, q0)
        x = np.concatenate([q0, np.zeros(n), g0 / (N * par["K"])])
        X = np.empty((steps // substeps + 1, 3 * n))
        X[0] = x
        changes = sorted({f.at for f in params_faults})
        for s in range(steps):
            if changes and s * h >= changes[0] - 1e-12:
                changes.pop(0)
                par = values(s * h)
                model.armature[:] = N**2 * par["Jm"]
            k1 = rhs(2 * s, x, par)[0]
            k2 = rhs(2 * s + 1, x + h / 2 * k1, par)[0]
            k3 = rhs(2 * s + 1, x + h / 2 * k2, par)[0]
            k4 = rhs(2 * s + 2, x + h * k3, par)[0]
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            if (s + 1) % substeps == 0:
                X[(s + 1) // substeps] = x
        ts = np.arange(X.shape[0]) / self.rate

        def sample_rhs(m, x):
            par_m = values(ts[m])
            model.armature[:] = N**2 * par_m["Jm"]
            dx, u = rhs(2 * substeps * m, x, par_m)
            # the torque between each gear's output and its link: the motor's torque at
            # the gear less the rotor's inertia and friction (= the rigid body's RNEA)
            i, qd, qdd = x[2 * n :], x[n : 2 * n], dx[n : 2 * n]
            tq = N * par_m["K"] * i - N**2 * (par_m["Jm"] * qdd + par_m["fm"] * qd)
            return dx, u, tq

        return self._sample(ts, X, faults, p, sample_rhs, seed)

    def _sample(self, ts, X, faults, p, rhs, seed) -> Trajectory:
        n = self.n
        N = np.array([p[f"N{k}"] for k in range(1, n + 1)])
        U = np.empty((ts.size, n))
        dX = np.empty_like(X)
        T = np.empty((ts.size, n))
        for s in range(ts.size):
            dX[s], U[s], T[s] = rhs(s, X[s])
        true, deriv = {}, {}
        for k in range(1, n + 1):
            true[f"i{k}"], deriv[f"i{k}"] = X[:, 2 * n + k - 1], dX[:, 2 * n + k - 1]
            true[f"omega{k}"] = N[k - 1] * X[:, n + k - 1]
            deriv[f"omega{k}"] = N[k - 1] * dX[:, n + k - 1]
            true[f"q{k}"], deriv[f"q{k}"] = X[:, k - 1], X[:, n + k - 1]
            true[f"tau{k}"] = T[:, k - 1]  # its derivative needs the jerk: not recorded
        fitted = {s.name: s for s in self.robot.graph.of_type(_sensor())}
        true = {name: y for name, y in true.items() if name in fitted}
        deriv = {name: y for name, y in deriv.items() if name in fitted}
        bounds = {name: float(s.bound or 0.0) for name, s in fitted.items()}
        rng = None if seed is None else np.random.default_rng(seed)
        measured = {}
        for name, y in true.items():
            sensor = fitted[name]
            if rng is None:
                measured[name] = y.copy()
            elif sensor.resolution:
                measured[name] = np.round(y / sensor.resolution) * sensor.resolution
            else:
                b = bounds[name]
                measured[name] = y + rng.uniform(-b, b, y.shape)
        for f in faults:  # a biased sensor reports its value + bias from the onset
            if isinstance(f, SensorBias):
                measured[f.sensor] = np.where(
                    ts >= f.at - 1e-12, measured[f.sensor] + f.bias, measured[f.sensor]
                )
        inputs = {f"U{k}": U[:, k - 1].copy() for k in range(1, n + 1)}
        states = {f"x{k}": X[:, k] for k in range(3 * n)}
        return Trajectory(ts, states, inputs, measured, true, deriv, tuple(faults), dict(p),
                          bounds if rng is not None else dict.fromkeys(bounds, 0.0),
                          self.robot.name)

    # -- the diagnosis ---------------------------------------------------------------------
    def evaluate(self, run: Trajectory, **options) -> Evaluation:
        """The ARRs on the run's measurements (derivative-free filter)."""
        options.setdefault("method", "filter")
        return self.arrs.evaluate(run, **options)

    @cached_property
    def diagnoser(self) -> Diagnoser:
        """The diagnosis from the data alone (:class:`bondgraph.diagnosis.Diagnoser`):
        onset estimate, consistency of every fault hypothesis, guaranteed intervals."""
        return Diagnoser(self.arrs, method="filter")

    def diagnose(
        self, run: Trajectory, after: float = 0.0, estimate: bool = False
    ) -> ArmDiagnosis:
        """Alarms after ``after`` and, when there are some, the verdict of :attr:`diagnoser`.

        The candidates are the faults consistent with the residuals (not an exact match of
        the fired ARRs with the signature, which a fault whose effect stays inside some of
        its ARRs' bands would miss); ``isolated`` is the one consistent candidate, or None
        when the verdict is ambiguous or unexplained.  With ``estimate``, every consistent
        candidate but an input's offset is also fitted by
        :func:`bondgraph.estimation.estimate` on the residuals after the first alarm
        (``estimates``: value, fit and guaranteed half-width); a candidate that leaves no
        trace there is left out of ``estimates``.
        """
        ev = self.evaluate(run)
        fired = ev.fired(start=after)
        alarms = [k for k, v in fired.items() if v]
        if not alarms:
            return ArmDiagnosis(ev, [], [], [], None)
        verdict = self.diagnoser(run)
        candidates = [c.fault for c in verdict.consistent]
        joints = sorted({int(_digits(c.split(":")[0])) for c in candidates
                         if _digits(c.split(":")[0])})
        first = min(ev.first_alarm(a, after=after) for a in alarms)
        isolated = verdict.isolated[0] if verdict.status == "isolated" else None
        out = ArmDiagnosis(ev, alarms, candidates, joints, first, isolated=isolated,
                           status=verdict.status, diagnosis=verdict)
        if estimate:
            from bondgraph.estimation import estimate as fit

            kinds = {f.name: f.kind for f in self.arrs.signature.faults}
            for c in candidates:
                if kinds.get(c) in (None, "actuator"):
                    continue
                try:
                    out.estimates[c] = fit(self.arrs, run, c, start=first + 0.05,
                                           method="filter")
                except DataError:
                    # no trace after the first alarm (a constant encoder bias once the
                    # filter has settled): the diagnosis' own estimate stands
                    continue
        return out


def _digits(name: str) -> str:
    tail = ""
    for ch in reversed(name):
        if not ch.isdigit():
            break
        tail = ch + tail
    return tail


def _sensor():
    from bondgraph.elements import Sensor

    return Sensor
