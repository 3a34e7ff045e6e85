"""Any serial robot as a bond graph: from a DH table or a URDF file, with a motor table.

A robot is one servo joint per actuated joint (:func:`robots.parts.servo_joint`: the
motor's electrical part, gear, rotor inertia and friction, and the sensors the table fits:
current, motor speed, encoder, joint torque), joined by an I-field carrying the arm's
coupled rigid-body dynamics.
The I-field is symbolic (:func:`robots.parts.arm_ifield`, the mass matrix derived from
the links) for small arms, and numeric (:class:`robots.rigid_body.NumericIField`,
Pinocchio's RNEA on the samples) for larger ones: by default up to
:data:`SYMBOLIC_MAX_REVOLUTE` revolute joints symbolic, beyond that numeric.

The motors, gears and sensors come from a *drive table*, a Python dict or a TOML file::

    [motors.m48]                 # a motor type, every parameter a number or an interval
    K = 0.07                     # torque constant, N m / A
    Ra = 0.35                    # armature resistance, ohm
    La = 0.0005                  # armature inductance, H
    Jm = 1.2e-5                  # rotor inertia, kg m^2
    fm = { nominal = 3e-5, delta = 3e-6 }   # viscous friction, N m s / rad
    tolerance = 0.05             # relative half-width of the entries given as numbers

    [joints]                     # joint name (URDF) or index (1-based, DH) -> drive
    default = { motor = "m48", gear = 100 }
    wrist_3_joint = { motor = "m24", gear = 100, sensors = { torque = 0.05 } }

    [sensors]                    # error bounds (None/absent: exact), encoder step
    current = 0.02               # A
    speed = 0.5                  # rad/s at the motor
    resolution = 4.8e-5          # rad per encoder count
    # torque = 0.2               # N m: a joint torque sensor (gear to link) on every joint
    # fitted = ["current", "speed", "encoder"]   # which sensors a joint has (the default)

    [payload]                    # optional: a mass at the last link, with its range
    mass = { nominal = 1.0, delta = 1.0 }
    com = [0.0, 0.0, 0.05]       # in the last joint's frame, m

    [links]                      # optional (URDF): the bodies' inertial parameters
    tolerance = 0.05             # known to 5 % (mass, first moment, inertia scaled)
    wrist_3_joint = { tolerance = 0.2 }   # the body moved by that joint, to 20 %

Every key is checked; a bad entry raises :class:`DescriptionError` naming the joint, the
motor and the key, and so does a subset of sensors the ARRs cannot watch (a joint without
encoder; on the numeric path, a joint with neither a current nor a torque sensor).

Examples
--------
>>> robot = from_dh([(0.0, 0.0, 0.4, 0.0), (0.0, 0.0, 0.3, 0.0)],
...                 links=[point_link(1, 2.0), point_link(2, 1.0)], motors=EXAMPLE_TABLE)
>>> robot.dynamics, robot.joints, len(robot.graph.arrs())
('symbolic', ('joint1', 'joint2'), 6)
"""

from __future__ import annotations

import math
import os
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import sympy as sp

from bondgraph import BondGraph
from bondgraph.errors import ModelError
from bondgraph.uncertainty import ParamLike, Uncertain
from robots.dh import DHChain, Link
from robots.parts import SENSOR_KINDS, MotorParams, SensorSpec, arm_ifield, servo_joint
from robots.rigid_body import NumericIField, RigidBody, point_link

__all__ = [
    "EXAMPLE_TABLE",
    "SYMBOLIC_MAX_REVOLUTE",
    "DescriptionError",
    "DriveTable",
    "Robot",
    "from_dh",
    "from_urdf",
    "point_link",
    "read_drive_table",
    "with_numeric_arm",
]

#: Arms with at most this many revolute joints get the symbolic I-field by default.
SYMBOLIC_MAX_REVOLUTE = 3

_MOTOR_KEYS = ("K", "Ra", "La", "Jm", "fm")
_SENSOR_KEYS = ("current", "speed", "position", "resolution", "torque", "fitted")

#: A small drive table (a 24 V class motor behind a 50:1 gear), for examples and tests.
EXAMPLE_TABLE: dict[str, Any] = {
    "motors": {
        "m24": {"K": 0.05, "Ra": 2.0, "La": 0.002, "Jm": 2e-5, "fm": 1e-4, "tolerance": 0.05}
    },
    "joints": {"default": {"motor": "m24", "gear": 50.0}},
    "sensors": {"current": 0.01, "speed": 0.05, "resolution": 2 * math.pi / 2**16},
}


class DescriptionError(ModelError):
    """A robot description or drive table is invalid; the message names the entry."""


def _value(x: object, where: str, tolerance: float = 0.0, positive: bool = True) -> ParamLike:
    """A number (with ``tolerance``), ``{nominal, delta}`` or ``{nominal, lower, upper}``."""
    if isinstance(x, Mapping):
        unknown = set(x) - {"nominal", "delta", "lower", "upper"}
        if unknown or "nominal" not in x:
            raise DescriptionError(
                f"{where}: an interval is {{nominal, delta}} or {{nominal, lower, upper}}, "
                f"got keys {sorted(x)}"
            )
        nom = _number(x["nominal"], f"{where}.nominal", positive)
        if "delta" in x:
            return Uncertain(nom, _number(x["delta"], f"{where}.delta", False))
        lo = _number(x.get("lower", nom), f"{where}.lower", positive)
        hi = _number(x.get("upper", nom), f"{where}.upper", positive)
        if not lo <= nom <= hi:
            raise DescriptionError(f"{where}: needs lower <= nominal <= upper, got {lo, nom, hi}")
        return Uncertain(nom, lower=lo, upper=hi)
    v = _number(x, where, positive)
    return Uncertain(v, abs(v) * tolerance) if tolerance else v


def _number(x: object, where: str, positive: bool) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float):
        raise DescriptionError(f"{where}: expected a number, got {x!r}")
    v = float(x)
    if not math.isfinite(v) or (positive and v <= 0) or v < 0:
        raise DescriptionError(f"{where}: must be finite and {'> 0' if positive else '>= 0'}")
    return v


def _coordinate(x: object, where: str) -> float:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(float(x)):
        raise DescriptionError(f"{where}: expected a finite number, got {x!r}")
    return float(x)


@dataclass(frozen=True)
class DriveTable:
    """A validated drive table: per joint its motor, gear and sensors; the payload.

    Examples
    --------
    >>> t = read_drive_table(EXAMPLE_TABLE, ["a", "b"])
    >>> t.gears, t.motors["a"].K
    ({'a': 50.0, 'b': 50.0}, Uncertain(0.05, 0.0025))
    """

    motors: dict[str, MotorParams]
    gears: dict[str, ParamLike]
    sensors: dict[str, SensorSpec]
    motor_names: dict[str, str] = field(default_factory=dict)
    payload: dict[str, Any] | None = None
    link_tolerances: dict[str, float] = field(default_factory=dict)


def _sensors(common: Mapping, own: object, j: str) -> SensorSpec:
    """The sensors of joint ``j``: the table's ``[sensors]`` overridden by the joint's own."""
    if not isinstance(own, Mapping):
        raise DescriptionError(f"joints.{j}.sensors: expected a table of {', '.join(_SENSOR_KEYS)}")
    sens = {**common, **own}
    bad = set(sens) - set(_SENSOR_KEYS)
    if bad:
        raise DescriptionError(f"sensors ({j}): unknown key(s) {sorted(bad)}")
    fitted = sens.pop("fitted", None)
    if fitted is None:  # the three of every joint, and a torque sensor where it has a bound
        fitted = ["current", "speed", "encoder"] + (["torque"] if "torque" in sens else [])
    if isinstance(fitted, str) or not isinstance(fitted, Sequence) or any(
        k not in SENSOR_KINDS for k in fitted
    ):
        raise DescriptionError(
            f"sensors.fitted ({j}): expected a list of {', '.join(SENSOR_KINDS)}, got {fitted!r}"
        )
    return SensorSpec(
        **{
            key: (None if val is None else _number(val, f"sensors.{key} ({j})", False) or None)
            for key, val in sens.items()
        },
        fitted=tuple(fitted),
    )


def _check_observable(joints: Sequence[str], drives: DriveTable, dynamics: str) -> None:
    """Refuse the sensor subsets whose joint the ARRs cannot watch, naming the joint."""
    for j in joints:
        fitted = drives.sensors[j].fitted
        if "encoder" not in fitted:
            raise DescriptionError(
                f"joints.{j}: no encoder (sensors {', '.join(fitted) or 'none'}): the arm's "
                "dynamics read every joint's angle and the ARRs do not integrate the motor "
                "speed; fit an encoder"
            )
        if dynamics == "numeric" and "current" not in fitted and "torque" not in fitted:
            raise DescriptionError(
                f"joints.{j}: neither a current nor a torque sensor (sensors "
                f"{', '.join(fitted)}): the motor's torque is then the arm's, whose derivative "
                "would enter the electrical ARR, and the numeric rigid body gives none; fit "
                "one of them, or use dynamics='symbolic'"
            )


def read_drive_table(source: Mapping | str | os.PathLike, joints: Sequence[str]) -> DriveTable:
    """Read and check a drive table (a dict, or the path of a TOML file) for ``joints``.

    Examples
    --------
    >>> read_drive_table({"motors": {}, "joints": {}}, ["elbow"])
    Traceback (most recent call last):
    ...
    robots.describe.DescriptionError: joints.elbow: no drive for joint 'elbow' (and no 'default')
    """
    if not isinstance(source, Mapping):
        source = _load(source)
    unknown = set(source) - {"motors", "joints", "sensors", "payload", "links"}
    if unknown:
        raise DescriptionError(f"drive table: unknown section(s) {sorted(unknown)}")
    motors = {}
    for mname, spec in dict(source.get("motors", {})).items():
        where = f"motors.{mname}"
        if not isinstance(spec, Mapping):
            raise DescriptionError(f"{where}: expected a table of {', '.join(_MOTOR_KEYS)}")
        bad = set(spec) - {*_MOTOR_KEYS, "tolerance", "source"}
        if bad:
            raise DescriptionError(f"{where}: unknown key(s) {sorted(bad)}")
        missing = [k for k in _MOTOR_KEYS if k not in spec]
        if missing:
            raise DescriptionError(f"{where}: missing {', '.join(missing)}")
        tol = _number(spec.get("tolerance", 0.0), f"{where}.tolerance", False)
        values = {k: _value(spec[k], f"{where}.{k}", tol) for k in _MOTOR_KEYS}
        motors[mname] = MotorParams(**values)
    table_joints = dict(source.get("joints", {}))
    known = set(joints) | {"default"} | {str(k + 1) for k in range(len(joints))}
    bad = sorted(set(map(str, table_joints)) - known)
    if bad:
        raise DescriptionError(f"joints.{bad[0]}: not a joint of the robot ({', '.join(joints)})")
    sensors_all = dict(source.get("sensors", {}))
    out_m, out_g, out_s, names = {}, {}, {}, {}
    for k, j in enumerate(joints):
        spec = table_joints.get(j, table_joints.get(str(k + 1), table_joints.get("default")))
        where = f"joints.{j}"
        if spec is None:
            raise DescriptionError(f"{where}: no drive for joint {j!r} (and no 'default')")
        if not isinstance(spec, Mapping):
            raise DescriptionError(f"{where}: expected a table with motor and gear")
        bad = set(spec) - {"motor", "gear", "sensors"}
        if bad:
            raise DescriptionError(f"{where}: unknown key(s) {sorted(bad)}")
        if spec.get("motor") not in motors:
            raise DescriptionError(
                f"{where}.motor: {spec.get('motor')!r} is not in motors ({', '.join(motors)})"
            )
        if "gear" not in spec:
            raise DescriptionError(f"{where}: missing gear")
        out_m[j] = motors[spec["motor"]]
        names[j] = spec["motor"]
        out_g[j] = _value(spec["gear"], f"{where}.gear")
        out_s[j] = _sensors(sensors_all, spec.get("sensors", {}), j)
    payload = source.get("payload")
    if payload is not None:
        bad = set(payload) - {"mass", "com"}
        if bad or "mass" not in payload:
            raise DescriptionError(f"payload: expected mass (and com), got {sorted(payload)}")
        com = payload.get("com", [0.0, 0.0, 0.0])
        if not (isinstance(com, Sequence) and len(com) == 3):
            raise DescriptionError(f"payload.com: expected 3 numbers, got {com!r}")
        payload = {
            "mass": _value(payload["mass"], "payload.mass", positive=False),
            "com": tuple(_coordinate(c, "payload.com") for c in com),
        }
    links = dict(source.get("links", {}))
    tolerances = {}
    for key, val in links.items():
        if key == "tolerance":
            tolerances.update({j: _number(val, "links.tolerance", False) for j in joints})
    for key, val in links.items():
        if key == "tolerance":
            continue
        if key not in joints:
            raise DescriptionError(f"links.{key}: not a joint of the robot ({', '.join(joints)})")
        if not isinstance(val, Mapping) or set(val) != {"tolerance"}:
            raise DescriptionError(f"links.{key}: expected {{ tolerance = ... }}")
        tolerances[key] = _number(val["tolerance"], f"links.{key}.tolerance", False)
    return DriveTable(out_m, out_g, out_s, names, payload,
                      {j: v for j, v in tolerances.items() if v > 0})


@dataclass
class Robot:
    """A described robot: its bond graph and what it was built from.

    Attributes
    ----------
    graph : BondGraph
        Joint k (1-based, in ``joints`` order) has the input ``Uk`` and its fitted sensors
        among ``ik``, ``omegak``, ``qk`` and ``tauk`` (a torque sensor); the load junctions
        ``jlk`` drive the I-field ``arm``.
    joints : tuple of str
    drives : DriveTable
    dynamics : {"symbolic", "numeric"}
    rigid_body : RigidBody or None
        The numeric arm (always built for a URDF; for a DH table when numeric).
    limits : ndarray or None
        Joint position limits, (n, 2), from the URDF.
    """

    graph: BondGraph
    joints: tuple[str, ...]
    drives: DriveTable
    dynamics: str
    rigid_body: RigidBody | None = None
    limits: np.ndarray | None = None
    name: str = "robot"

    def arrs(self):
        """The ARRs of the graph (derived once)."""
        if not hasattr(self, "_arrs"):
            self._arrs = self.graph.arrs()
        return self._arrs

    def gear(self, k: int) -> float:
        """The nominal gear ratio of joint k (1-based)."""
        return float(getattr(g := self.drives.gears[self.joints[k - 1]], "nominal", g))


def _graph(name: str, arm, joints: Sequence[str], drives: DriveTable) -> BondGraph:
    bg = BondGraph(name)
    bg.add(arm)
    for k, j in enumerate(joints, start=1):
        bg.include(
            servo_joint(drives.motors[j], drives.gears[j], sensors=drives.sensors[j]), suffix=str(k)
        )
        bg.connect(f"jl{k}", arm.name)
    return bg


def from_dh(
    rows: Sequence[Sequence[object]] | DHChain,
    *,
    links: Sequence[Link],
    motors: Mapping | str | os.PathLike,
    dynamics: str = "auto",
    gravity: float | None = None,
    uncertain: Mapping[int, float] | None = None,
    name: str = "dh_robot",
) -> Robot:
    """A robot from its standard DH rows and links, with a drive table.

    Parameters
    ----------
    rows : DHChain or sequence of (theta, d, a, alpha[, kind, sign, name]) rows
    links : sequence of Link
        Numbers only (an uncertain mass: its nominal value here, its half-width in
        ``uncertain``).
    motors : mapping or path
        The drive table (module docstring); joints are named by their DH row names or
        ``joint1``... and may be keyed by their 1-based index.
    dynamics : {"auto", "symbolic", "numeric"}
        "auto": symbolic up to :data:`SYMBOLIC_MAX_REVOLUTE` revolute joints.
    gravity : float, optional
        The weight of the links in the port relation (m/s^2 along -z of the base); None:
        no gravity (a horizontal arm).
    uncertain : mapping of int to float, optional
        Half-width of a link's mass (kg) by its index in ``links``.

    Examples
    --------
    >>> r = from_dh([(0.0, 0.0, 0.5, 0.0)] * 4, links=[point_link(k, 1.0) for k in range(1, 5)],
    ...             motors=EXAMPLE_TABLE)
    >>> r.dynamics, type(r.graph["arm"]).__name__
    ('numeric', 'NumericIField')
    """
    chain = rows if isinstance(rows, DHChain) else DHChain(rows, name=name)
    joints = tuple(j.name or f"joint{k + 1}" for k, j in enumerate(chain.joints))
    drives = read_drive_table(motors, joints)
    if dynamics not in ("auto", "symbolic", "numeric"):
        raise DescriptionError(
            f"dynamics must be 'auto', 'symbolic' or 'numeric', not {dynamics!r}"
        )
    if dynamics == "auto":
        revolute = sum(k == "revolute" for k in chain.kinds)
        dynamics = "symbolic" if revolute <= SYMBOLIC_MAX_REVOLUTE else "numeric"
    _check_observable(joints, drives, dynamics)
    coords = [f"q{k}" for k in range(1, chain.ndof + 1)]
    rb = None
    if dynamics == "symbolic":
        if gravity is not None:
            raise DescriptionError(
                "gravity: the symbolic I-field carries no weight; use dynamics='numeric'"
            )
        params, masses = {}, []
        for idx, link in enumerate(links):
            if uncertain and idx in uncertain:
                sym = sp.Symbol(f"m_link{idx}")
                params[str(sym)] = Uncertain(float(link.mass), float(uncertain[idx]))
                link = Link(link.frame, sym, link.com, _scaled(link, sym))
            masses.append(link)
        arm = arm_ifield("arm", coords, chain, None, masses, params)
    else:
        rb = RigidBody.from_dh(chain, links, gravity=gravity, uncertain=uncertain)
        arm = NumericIField("arm", tuple(coords), dynamics=rb)
    return Robot(_graph(name, arm, joints, drives), joints, drives, dynamics, rb, None, name)


def _scaled(link: Link, sym: sp.Symbol):
    """The link's inertia scaled with its mass (an uncertain mass keeps the shape)."""
    m = float(link.mass)
    return tuple(tuple(sp.Float(x) / m * sym if m else 0 for x in row) for row in link.inertia)


def from_urdf(
    path: str | os.PathLike,
    *,
    motors: Mapping | str | os.PathLike,
    sensors: Mapping[str, float | None] | None = None,
    joints: Sequence[str] | None = None,
    name: str | None = None,
) -> Robot:
    """A robot from a URDF file (or URDF text), parsed by Pinocchio, with a drive table.

    Every 1-dof revolute or prismatic joint of the URDF is actuated (or those named in
    ``joints``, in the URDF's order; the others are refused: lock them in the URDF);
    the arm is a :class:`~robots.rigid_body.NumericIField` with gravity, and a ``payload``
    of the drive table is a lumped mass on the last link, its mass range in the thresholds;
    ``[links]`` tolerances scale a body's inertial parameters by ``1 +- tolerance`` in them.
    ``sensors`` overrides the table's ``[sensors]``.

    Examples
    --------
    >>> urdf = '''<robot name="r"><link name="base"/><link name="l1"><inertial>
    ... <origin xyz="0.5 0 0"/><mass value="2"/><inertia ixx="0" ixy="0" ixz="0" iyy="0"
    ... iyz="0" izz="0"/></inertial></link><joint name="j1" type="revolute"><parent
    ... link="base"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3"
    ... effort="10" velocity="5"/></joint></robot>'''
    >>> r = from_urdf(urdf, motors=EXAMPLE_TABLE)
    >>> r.joints, r.limits.tolist()
    (('j1',), [[-3.0, 3.0]])
    """
    import pinocchio as pin

    text = os.fspath(path)
    try:
        if text.lstrip().startswith("<"):
            model = pin.buildModelFromXML(text)
        else:
            if not os.path.exists(text):
                raise DescriptionError(f"URDF {text!r}: no such file")
            model = pin.buildModelFromUrdf(text)
    except (RuntimeError, ValueError) as exc:
        raise DescriptionError(f"URDF {text[:60]!r}: {exc}") from None
    names = [model.names[i] for i in range(1, model.njoints)]
    for i, jn in enumerate(names, start=1):
        if model.joints[i].nq != 1 or model.joints[i].nv != 1:
            raise DescriptionError(
                f"URDF joint {jn!r}: {model.joints[i].shortname()} has {model.joints[i].nq} "
                "coordinates; only revolute and prismatic joints with limits are supported"
            )
    if joints is not None and list(joints) != names:
        missing = sorted(set(joints) - set(names))
        raise DescriptionError(
            f"joints: {missing[0] if missing else list(joints)!r} do not match the URDF's "
            f"movable joints {names} (lock the others in the URDF)"
        )
    table = motors
    if sensors is not None:
        if not isinstance(table, Mapping):
            table = _load(table)
        table = {**table, "sensors": dict(sensors)}
    drives = read_drive_table(table, names)
    _check_observable(names, drives, "numeric")
    dirs, halves = np.zeros((0, 10 * model.nv)), np.zeros(0)
    # an uncertain body: all its inertial parameters scaled by 1 +- tolerance (a density)
    for i, jn in enumerate(names, start=1):
        if jn in drives.link_tolerances:
            u = np.zeros((1, 10 * model.nv))
            u[0, 10 * (i - 1) : 10 * i] = model.inertias[i].toDynamicParameters()
            dirs = np.vstack([dirs, u])
            halves = np.append(halves, drives.link_tolerances[jn])
    if drives.payload is not None:
        mass = drives.payload["mass"]
        nom = float(getattr(mass, "nominal", mass))
        com = np.array(drives.payload["com"], dtype=float)
        last = model.njoints - 1
        model.appendBodyToJoint(last, pin.Inertia(nom, com, np.zeros((3, 3))), pin.SE3.Identity())
        if isinstance(mass, Uncertain):
            half = max(mass.nominal - mass.lower, mass.upper - mass.nominal)
            u = np.zeros((1, 10 * model.nv))
            u[0, 10 * (last - 1) : 10 * last] = pin.Inertia(
                1.0, com, np.zeros((3, 3))
            ).toDynamicParameters()
            dirs = np.vstack([dirs, u])
            halves = np.append(halves, half)
    model.armature[:] = 0.0
    rb = RigidBody(model, gravity=True, directions=dirs, halfwidths=halves, names=tuple(names))
    coords = tuple(f"q{k}" for k in range(1, len(names) + 1))
    label = name or (model.name or "urdf_robot")
    arm = NumericIField("arm", coords, dynamics=rb)
    limits = np.column_stack([model.lowerPositionLimit, model.upperPositionLimit])
    return Robot(_graph(label, arm, names, drives), tuple(names), drives, "numeric", rb, limits,
                 label)


def _load(path) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise DescriptionError(f"drive table {os.fspath(path)!r}: {exc}") from None


def with_numeric_arm(graph: BondGraph, rigid_body: RigidBody, name: str = "arm") -> BondGraph:
    """A copy of ``graph`` whose I-field ``name`` is evaluated numerically by ``rigid_body``.

    The symbolic and the numeric path of the same robot, side by side (the checks of
    tests/test_numeric_dynamics.py).

    Examples
    --------
    >>> r = from_dh([(0.0, 0.0, 0.4, 0.0)], links=[point_link(1, 2.0)], motors=EXAMPLE_TABLE)
    >>> g = with_numeric_arm(r.graph, RigidBody.from_dh([(0.0, 0.0, 0.4, 0.0)],
    ...                                                 [point_link(1, 2.0)]))
    >>> type(g["arm"]).__name__
    'NumericIField'
    """
    old = graph[name]
    new = BondGraph(f"{graph.name}_numeric")
    for el in graph.elements.values():
        if el.name == name:
            new.add(NumericIField(name, old.coordinates, dynamics=rigid_body))
        else:
            new.add(el)
    for b in graph.bonds:
        new.connect(b.tail, b.head)
    return new
