"""The SCARA as a running system: plant, drilling task, controllers, diagnosis.

:class:`ScaraSystem` ties the bond graph of :func:`robots.scara.scara_bond_graph` to the
drilling task of :mod:`robots.drilling`, tunes one position controller per joint from
the nominal plant, starts the robot at rest on its first pose (the quill held against
gravity), and evaluates the derived ARRs on the simulated measurements with the
derivative-free filter.

Examples
--------
>>> sysm = ScaraSystem("catalog")
>>> len(sysm.arrs), sorted(sysm.joint_of.values())[:3]
(12, [1, 1, 1])
"""

from __future__ import annotations

import bisect
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from bondgraph import BondGraph, I, Simulator, Trajectory
from bondgraph.arr import ARRSet
from bondgraph.controllers import PI, PIV
from bondgraph.diagnosis import Diagnoser
from bondgraph.errors import ModelError
from bondgraph.faults import Fault
from bondgraph.uncertainty import nominal_value
from robots.drilling import PRESETS, drilling_task
from robots.parts import SensorSpec, servo_joint
from robots.scara_kinematics import Scara
from robots.scara_plant import (
    ARM,
    GRAVITY,
    PAYLOAD,
    PAYLOAD_RANGE,
    payload_parameter,
    scara_bond_graph,
)
from robots.scara_presets import scara_preset

__all__ = ["ScaraSystem", "decoupled_arrs", "joint_gains"]


@dataclass(frozen=True)
class _Gains:
    kp: float
    ki: float
    kv: float
    ratio: float  # motor radians per joint unit (rad or m)


def joint_gains(preset, ratio: float, inertia: float) -> _Gains:
    """Controller gains of one joint from the nominal motor and the reflected inertia.

    The joint, seen from its voltage with La neglected, is
    ``q'' = g U - (b / J) q'`` with ``J = Jm + inertia / ratio^2``, ``b = fm + K^2 / Ra``
    and ``g = K / (Ra J ratio)``.  A PI is tuned for a crossover at the preset's bandwidth
    with its zero a fifth of it below; a PIV places the closed-loop poles at the bandwidth
    with the preset's damping, the integral a tenth below.

    Examples
    --------
    >>> g = joint_gains(scara_preset("paper"), 30.0, 1.0)
    >>> g.kp > 0 and g.ki > 0
    True
    """
    m = preset.motor
    K, Ra, Jm, fm = (float(nominal_value(x)) for x in (m.K, m.Ra, m.Jm, m.fm))
    J = Jm + inertia / ratio**2
    b = fm + K**2 / Ra
    g = K / (Ra * J * ratio)
    w = preset.bandwidth
    if preset.controller == "PI":
        kp = w * abs(complex(0.0, w) + b / J) / g
        return _Gains(kp, kp * w / 5, 0.0, ratio)
    kp = w**2 / g
    kv = max(0.0, (2 * preset.damping * w - b / J) / g)
    return _Gains(kp, kp * w / 10, kv, ratio)


def _check_payload(payload: object) -> float:
    """A true payload (kg): a finite number >= 0, else a ModelError naming m_payload."""
    try:
        value = float(payload)
    except (TypeError, ValueError):
        raise ModelError(f"payload {PAYLOAD!r} must be a number of kg, got {payload!r}") from None
    if not (math.isfinite(value) and value >= 0.0):
        raise ModelError(f"payload {PAYLOAD!r} must be finite and >= 0 kg, got {value}")
    return value


class _Reference:
    """The joint references of the task, as cubic splines through samples every ``step``.

    The ODE asks for the reference thousands of times, at scalar times; the analytic IK
    costs about 0.2 ms a call, the spline a few microseconds.  Through 1 ms samples of the
    quintic segments the spline's error is below 1e-9 rad, far inside the encoders'
    resolution.  Vector calls (sampling the run) use the exact trajectory.

    :meth:`row` gives q and qdot of every joint at a scalar time as one list of floats:
    the simulator evaluates it once per time the solver asks for, for all the controllers
    (through :class:`_Column`).  Inside the task it evaluates the spline's piece by hand,
    with the operations of scipy's ``PPoly`` in the same order (the same floating-point
    result without its argument checks): ``c3 + c2 s + c1 s^2 + c0 s^3``, ``s = t - x_i``.
    """

    def __init__(self, trajectory, step: float = 1e-3) -> None:
        from scipy.interpolate import CubicSpline

        self.trajectory = trajectory
        n = int(np.ceil(trajectory.duration / step)) + 1
        ts = np.linspace(0.0, trajectory.duration, n)
        joints = trajectory.joints(ts)
        # one spline over q and qdot side by side: each column is its own cubic, one call
        self._n = joints.q.shape[1]
        self._spline = CubicSpline(ts, np.hstack([joints.q, joints.qdot]), axis=0)
        # the pieces' coefficients, piece first: (pieces, 4, columns), and the knots
        self._coefficients = np.ascontiguousarray(np.moveaxis(self._spline.c, 1, 0))
        self._knots = self._spline.x.tolist()
        self._last = len(self._knots) - 2
        self._row_key = None
        self._row: list[float] = []
        self._pieces: dict[int, list[list[float]]] = {}  # [c0, c1, c2, c3] per column
        self._end = trajectory.duration
        self._key = None
        self._value = None
        self._times = None  # the last vector of times asked for, and its answer
        self._values = None

    def row(self, t: float) -> list[float]:
        """q then qdot of every joint at the scalar time ``t``, as floats."""
        if t != self._row_key:
            if 0.0 <= t <= self._end:
                i = min(max(bisect.bisect_right(self._knots, t) - 1, 0), self._last)
                piece = self._pieces.get(i)
                if piece is None:  # plain floats: a few columns are cheaper than numpy
                    piece = self._pieces[i] = self._coefficients[i].T.tolist()
                s = t - self._knots[i]
                s2 = s * s
                s3 = s2 * s
                self._row = [c3 + c2 * s + c1 * s2 + c0 * s3 for c0, c1, c2, c3 in piece]
            else:
                j = self.trajectory.joints(t)  # outside the task: the exact trajectory
                self._row = [float(x) for x in (*np.ravel(j.q), *np.ravel(j.qdot))]
            self._row_key = t
        return self._row

    def __call__(self, t):
        if np.ndim(t) == 0:
            if self._key != t:
                if 0.0 <= t <= self._end:
                    v = self._spline(t)
                    self._value = (v[: self._n], v[self._n :])
                else:
                    j = self.trajectory.joints(t)
                    self._value = (j.q, j.qdot)
                self._key = t
            return self._value
        # every controller asks for the same sample times: solve the IK once for them
        if self._times is None or not (
            t is self._times or np.array_equal(np.asarray(t), self._times)
        ):
            j = self.trajectory.joints(t)
            self._times, self._values = np.array(t, copy=True), (j.q, j.qdot)
        return self._values


class _Column:
    """One joint's reference (``which`` 0: q, 1: qdot) as a function of time.

    ``source`` and ``index`` let the simulator evaluate every joint's reference in one
    call per time (``source.row(t)[index]``) instead of one call per controller.
    """

    def __init__(self, source: _Reference, which: int, joint: int) -> None:
        self.source, self.which, self.joint = source, which, joint
        self.index = which * source._n + joint

    def __call__(self, t):
        return self.source(t)[self.which][..., self.joint]


class ScaraSystem:
    """The SCARA of the paper running its drilling task, with its diagnosis.

    Parameters
    ----------
    preset : {"paper", "catalog"}
    robot : Scara, optional
    rate : float
        Sensor sampling rate (Hz).
    payload : float, optional
        The true payload at the quill's tip in the plant (kg); by default the middle of the
        declared range (the diagnosis model's nominal value).  A payload outside
        ``payload_range`` breaks the diagnosis' assumptions on purpose.
    payload_range : (float, float)
        The payload range declared to the diagnosis (kg), :data:`robots.scara.PAYLOAD_RANGE`.

    Raises
    ------
    ModelError
        The payload is negative or not finite, or the range is not valid (naming
        ``m_payload``).

    Examples
    --------
    >>> ScaraSystem("catalog", payload=1.5).payload
    1.5
    """

    def __init__(
        self,
        preset: str = "paper",
        robot: Scara | None = None,
        rate: float = 1000.0,
        payload: float | None = None,
        payload_range: tuple[float, float] = PAYLOAD_RANGE,
    ) -> None:
        self.robot = robot or Scara()
        self.preset = scara_preset(preset)
        self.rate = rate
        self.payload_range = tuple(float(x) for x in payload_range)
        nominal_payload = payload_parameter(self.payload_range).nominal
        self.payload = nominal_payload if payload is None else _check_payload(payload)
        self.graph = scara_bond_graph(self.robot, preset, self.payload_range)
        p = self.preset
        layout_home = None
        if p.descent is not None:
            layout = PRESETS[p.name]
            first = np.asarray(layout.holes[0], dtype=float)
            layout_home = (*layout.home[:2], float(first[2] + p.descent))
        self.trajectory = drilling_task(
            self.robot, preset=p.name, descent=p.descent, home=layout_home, timing=p.timing
        )
        self._reference = _Reference(self.trajectory)

    @cached_property
    def simulator(self) -> Simulator:
        """The compiled simulator (built on first use)."""
        return Simulator(self.graph)

    @cached_property
    def arrs(self):
        """The ARRs derived from the robot's diagnostic bond graph."""
        return self.graph.arrs()

    @cached_property
    def diagnoser(self):
        """The diagnosis of the ARRs (:class:`bondgraph.diagnosis.Diagnoser`, filter method)."""
        return Diagnoser(self.arrs, method="filter")

    @cached_property
    def decoupled(self):
        """The paper's decoupled ARRs and their labels (:func:`decoupled_arrs`)."""
        return decoupled_arrs(self)

    @cached_property
    def joint_of(self) -> dict[str, int]:
        """The joint (1-4) each ARR belongs to, from the suffix of its junction."""
        return {a.name: int(re.search(r"(\d+)$", a.junction).group(1)) for a in self.arrs}

    @cached_property
    def kind_of(self) -> dict[str, str]:
        """``"electrical"``, ``"mechanical"`` or ``"kinematic"`` for each ARR."""
        out = {}
        for a in self.arrs:
            if a.junction.startswith("je"):
                out[a.name] = "electrical"
            elif any(s.startswith("i") for s in a.signals):
                out[a.name] = "mechanical"
            else:
                out[a.name] = "kinematic"
        return out

    def ratio(self, k: int) -> float:
        """Motor radians per unit of joint k's coordinate (rad, or m for the quill)."""
        p = self.preset
        return p.gear4 * 2 * math.pi / p.lead if k == 4 else p.gear

    def _inertia(self, k: int) -> float:
        """M_kk at the first pose with the nominal payload: the controllers' design model."""
        arm = self.graph["arm"]
        q0 = self.trajectory.joints(0.0).q
        return float(arm.mass(list(q0))[k - 1, k - 1])

    @cached_property
    def gains(self) -> dict[int, _Gains]:
        """Controller gains per joint."""
        return {k: joint_gains(self.preset, self.ratio(k), self._inertia(k)) for k in (1, 2, 3, 4)}

    def controllers(self) -> dict[str, object]:
        """One position controller per joint, reading the encoder (and the speed sensor)."""
        out = {}
        for k in (1, 2, 3, 4):
            g = self.gains[k]
            ref = _Column(self._reference, 0, k - 1)
            dref = _Column(self._reference, 1, k - 1)
            if self.preset.controller == "PI":
                out[f"U{k}"] = PI(f"q{k}", ref, g.kp, g.ki, limit=self.preset.supply)
            else:
                out[f"U{k}"] = PIV(
                    f"q{k}",
                    ref,
                    g.kp,
                    g.ki,
                    limit=self.preset.supply,
                    kv=g.kv,
                    rate_measure=f"omega{k}",
                    rate_setpoint=dref,
                    rate_scale=1 / g.ratio,
                )
        return out

    def initial_state(self, payload: float | None = None) -> dict[str, float]:
        """At rest on the task's first pose, the quill and its payload held against gravity.

        ``payload`` (kg) defaults to the plant's (:attr:`payload`).
        """
        payload = self.payload if payload is None else payload
        q0 = self.trajectory.joints(0.0).q
        x0 = {f"x_jl{k}": float(q0[k - 1]) for k in (1, 2, 3, 4)}
        m = self.preset.motor
        K, Ra, La = (float(nominal_value(x)) for x in (m.K, m.Ra, m.La))
        i_hold = -(ARM["m_quill"] + payload) * GRAVITY / self.ratio(4) / K
        x0["p_La4"] = La * i_hold
        x0["z_U4_0"] = Ra * i_hold / self.gains[4].ki
        return x0

    def hold_voltage(self, payload: float | None = None) -> float:
        """The quill motor's voltage that holds the quill and ``payload`` at rest (V).

        Examples
        --------
        >>> s = ScaraSystem("catalog", payload=0.0)
        >>> round(s.hold_voltage(), 3)   # Ra (m_quill g) / (ratio K): 8.13 x 9.81 / 503 / 0.043
        -3.69
        """
        payload = self.payload if payload is None else payload
        m = self.preset.motor
        K, Ra = (float(nominal_value(x)) for x in (m.K, m.Ra))
        return -Ra * (ARM["m_quill"] + payload) * GRAVITY / self.ratio(4) / K

    def run(
        self,
        faults: Sequence[Fault] = (),
        seed: int | None = 0,
        t_end: float | None = None,
        params=None,
        *,
        noise: bool | str = True,
        controllers: dict[str, object] | None = None,
        plant: Simulator | None = None,
    ) -> Trajectory:
        """Simulate the task (with faults) and sample the sensors.

        The plant carries :attr:`payload` unless ``params`` gives ``m_payload``.  For
        robustness studies (:mod:`robots.campaign`): ``noise`` is the sensor-noise model
        of :func:`bondgraph.simulate` (``"gaussian"`` and ``"laplace"`` go beyond the
        bounds), ``controllers`` replaces :meth:`controllers` (a discrete one, say) and
        ``plant`` the compiled :attr:`simulator` (a plant with unmodelled effects whose
        state names include the SCARA's).
        """
        t_end = t_end or self.trajectory.duration
        params = {PAYLOAD: self.payload, **dict(params or {})}
        x0 = self.initial_state(_check_payload(params[PAYLOAD]))
        if controllers is not None:  # their states are theirs: only the plant's start here
            x0 = {k: v for k, v in x0.items() if not k.startswith("z_")}
        return (plant or self.simulator).run(
            t_end,
            self.controllers() if controllers is None else controllers,
            self.rate,
            faults=faults,
            params=params,
            seed=seed,
            x0=x0,
            rtol=1e-7,
            atol=1e-9,
            noise=noise,
        )

    def evaluate(self, run: Trajectory, **options):
        """The ARRs on the run's measurements (derivative-free filter by default)."""
        options.setdefault("method", "filter")
        return self.arrs.evaluate(run, **options)

    def tool_path(self, run: Trajectory) -> np.ndarray:
        """The end effector's true position along the run, (n, 3)."""
        q = np.column_stack([run.states[f"x_jl{k}"] for k in (1, 2, 3, 4)])
        return self.robot.fk(q)[:, :3, 3]


def decoupled_arrs(system: ScaraSystem) -> tuple[ARRSet, dict[str, str]]:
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
