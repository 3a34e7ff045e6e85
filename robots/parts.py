"""Reusable robot parts as bond graphs: servo joints and rigid-arm I-fields.

A robot is a set of servo joints (motor, gear, optional screw, current / speed / position
/ joint torque sensors, any subset), included into one graph with a suffix each, and one
I-field carrying the arm's coupled rigid-body dynamics, whose mass matrix comes from the
links' masses and inertias along the arm's Denavit-Hartenberg chain
(:class:`robots.dh.DHChain`, the same chain that gives its kinematics; :class:`Link` lives
there and is re-exported here).

Examples
--------
>>> import sympy as sp
>>> motor = MotorParams(K=0.043, Ra=8.13, La=0.085, Jm=3e-5, fm=4e-4)
>>> joint = servo_joint(motor, gear=30.0)
>>> sorted(joint.elements)[:4]
['Jm', 'K', 'La', 'N']
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import sympy as sp

from bondgraph import GY, TF, BondGraph, De, Df, I, MSe, One, R, Se, Zero
from bondgraph.elements import Element, IField
from bondgraph.errors import ModelError
from bondgraph.uncertainty import ParamLike, Uncertain, nominal_value
from robots.dh import DHChain, Link

__all__ = [
    "SENSOR_KINDS",
    "SENSOR_NAMES",
    "Link",
    "MotorParams",
    "SensorSpec",
    "arm_ifield",
    "dh_mass_matrix",
    "servo_joint",
]


@dataclass(frozen=True)
class MotorParams:
    """A DC servomotor: torque constant, armature resistance and inductance, rotor.

    Examples
    --------
    >>> round(MotorParams(K=0.043, Ra=8.13, La=0.085, Jm=0.03, fm=0.4).speed_per_volt, 5)
    0.01322
    """

    K: ParamLike
    Ra: ParamLike
    La: ParamLike
    Jm: ParamLike
    fm: ParamLike

    @property
    def speed_per_volt(self) -> float:
        """Steady no-load motor speed per volt, K / (Ra fm + K^2) (friction and back-EMF)."""
        K, Ra, fm = (float(nominal_value(x)) for x in (self.K, self.Ra, self.fm))
        return K / (Ra * fm + K**2)


#: The sensors a servo joint may have, in the graph's order (the element's name).
SENSOR_KINDS = ("current", "speed", "encoder", "torque")
#: The element (signal) name of each kind of sensor, before the joint's suffix.
SENSOR_NAMES = {"current": "i", "speed": "omega", "encoder": "q", "torque": "tau"}


@dataclass(frozen=True)
class SensorSpec:
    """Error bounds of a joint's sensors (None: exact), the encoder's resolution, and
    which sensors the joint has.

    ``fitted`` names the joint's sensors among :data:`SENSOR_KINDS`: the motor current
    ``i``, the motor speed ``omega``, the joint encoder ``q`` and a joint torque sensor
    ``tau`` (a strain gauge between the gear's output and the link); by default the first
    three.  A bound of a sensor that is not fitted is ignored.

    Examples
    --------
    >>> SensorSpec(current=0.01, speed=0.01, position=1e-4, resolution=2e-4).position
    0.0001
    >>> SensorSpec(torque=0.2, fitted=("current", "encoder", "torque")).fitted
    ('current', 'encoder', 'torque')
    """

    current: float | None = None
    speed: float | None = None
    position: float | None = None
    resolution: float | None = None
    torque: float | None = None
    fitted: tuple[str, ...] = ("current", "speed", "encoder")

    def __post_init__(self) -> None:
        bad = [k for k in self.fitted if k not in SENSOR_KINDS]
        if bad:
            raise ModelError(
                f"sensor kind(s) {bad} unknown: a servo joint has {', '.join(SENSOR_KINDS)}"
            )
        object.__setattr__(self, "fitted", tuple(k for k in SENSOR_KINDS if k in self.fitted))


def servo_joint(
    motor: MotorParams,
    gear: ParamLike,
    *,
    screw_lead: float | Uncertain | None = None,
    sensors: SensorSpec = SensorSpec(),
    gravity: float | None = None,
) -> BondGraph:
    """One servo joint: motor, gear ``N``, optional screw, sensors; ``jl`` is the load side.

    Elements (give them a suffix with :meth:`BondGraph.include`): input ``U``; electrical
    mesh ``je`` with ``Ra``, ``La`` and the current sensor ``i``; the motor ``K`` (a GY);
    the shaft ``jm`` with ``Jm``, ``fm`` and the speed sensor ``omega``; the gear ``N`` (a
    TF: motor speed = N x output speed); for a prismatic joint the screw ``S`` (a TF of
    ratio 2 pi / lead, in rad per m); the load junction ``jl`` with the position sensor
    ``q`` (an encoder: ``Df(integral=True)``) and, when ``gravity`` is given, an effort
    source ``G`` of that force or torque on it.  Connect ``jl`` to the arm's I-field.
    With a joint torque sensor (``"torque"`` in ``sensors.fitted``) the gear's output
    reaches ``jl`` through a 0-junction ``jt`` carrying the effort sensor ``tau``: the
    torque between the gear and the link.  Only the sensors in ``sensors.fitted`` are
    there.

    Parameters
    ----------
    motor : MotorParams
    gear : float or Uncertain
    screw_lead : float or Uncertain, optional
        Lead of the screw in m per revolution (a prismatic joint).  An uncertain lead
        in [L, U] gives the screw's ratio the interval [2 pi / U, 2 pi / L] around
        2 pi / lead (an asymmetric ``Uncertain``), which the thresholds then cover.
    sensors : SensorSpec
    gravity : float, optional
        The generalised gravity force on the joint (N for a prismatic joint), positive
        when it does positive work as the joint coordinate grows.

    Returns
    -------
    BondGraph

    Examples
    --------
    >>> j = servo_joint(MotorParams(0.043, 8.13, 0.085, 3e-5, 4e-4), 30.0, screw_lead=0.02)
    >>> round(float(j["S"].value), 3)
    314.159
    >>> t = servo_joint(MotorParams(0.043, 8.13, 0.085, 3e-5, 4e-4), 30.0,
    ...                 sensors=SensorSpec(torque=0.1, fitted=("current", "encoder", "torque")))
    >>> sorted(e.name for e in t if type(e).__name__ in ("De", "Df"))
    ['i', 'q', 'tau']
    """
    bg = BondGraph("servo_joint")
    fitted = set(sensors.fitted)
    # the order of the elements and bonds is that of the joint with every sensor (the
    # derivation numbers the ARRs in it); a sensor not fitted is left out in place
    parts: list[Element | None] = [
        MSe("U"),
        One("je"),
        R("Ra", motor.Ra),
        I("La", motor.La),
        Df("i", sensors.current) if "current" in fitted else None,
        GY("K", motor.K),
        One("jm"),
        I("Jm", motor.Jm),
        R("fm", motor.fm),
        Df("omega", sensors.speed) if "speed" in fitted else None,
        TF("N", gear),
        One("jl"),
        Df("q", sensors.position, True, resolution=sensors.resolution)
        if "encoder" in fitted else None,
    ]
    bonds: list[tuple[str, str] | None] = [
        ("U", "je"),
        ("je", "Ra"),
        ("je", "La"),
        ("je", "i") if "current" in fitted else None,
        ("je", "K"),
        ("K", "jm"),
        ("jm", "Jm"),
        ("jm", "fm"),
        ("jm", "omega") if "speed" in fitted else None,
        ("jm", "N"),
    ]
    # the gear's output: through the torque sensor's 0-junction when there is one
    out = "N"
    if "torque" in fitted:
        parts += [Zero("jt"), De("tau", sensors.torque)]
        bonds += [("N", "jt"), ("jt", "tau")]
        out = "jt"
    if screw_lead is not None:
        lead = screw_lead
        lo = hi = nominal_value(lead)
        if isinstance(lead, Uncertain):
            lo, hi = lead.lower, lead.upper
        if not (math.isfinite(float(lo)) and float(lo) > 0 and math.isfinite(float(hi))):
            raise ModelError(f"screw lead of 'S' must be positive, got {screw_lead}")
        ratio = 2 * math.pi / float(nominal_value(lead))
        if isinstance(lead, Uncertain):
            ratio = Uncertain(ratio, lower=2 * math.pi / hi, upper=2 * math.pi / lo)
        parts.append(One("js"))
        parts.append(TF("S", ratio))
        bonds += [(out, "js"), ("js", "S"), ("S", "jl")]
    else:
        bonds.append((out, "jl"))
    bonds.append(("jl", "q") if "encoder" in fitted else None)
    if gravity is not None:
        parts.append(Se("G", float(gravity)))
        bonds.append(("G", "jl"))
    for p in parts:
        if p is not None:
            bg.add(p)
    for bond in bonds:
        if bond is not None:
            bg.connect(*bond)
    return bg


def dh_mass_matrix(
    rows: Sequence[tuple] | DHChain,
    kinds: Sequence[str] | None,
    q: Sequence[sp.Symbol],
    links: Sequence[Link],
) -> sp.Matrix:
    """The mass matrix M(q) of a serial chain from its links: sum m Jv^T Jv + Jw^T I Jw.

    The chain is one :class:`~robots.dh.DHChain` (given, or read from sympy rows by
    :meth:`~robots.dh.DHChain.from_rows`); the matrix is :meth:`~robots.dh.DHChain.mass_matrix`,
    so that the kinematics and the dynamics come from the same table.

    Parameters
    ----------
    rows : DHChain or sequence of (theta, d, a, alpha)
        The chain, or standard DH rows as sympy expressions of the joint coordinates ``q``.
    kinds : sequence of {"revolute", "prismatic"}, or None with a DHChain
    q : sequence of sympy.Symbol
        The joint coordinates, one per row.
    links : sequence of Link

    Returns
    -------
    sympy.Matrix

    Examples
    --------
    >>> q1 = sp.Symbol("q1")
    >>> dh_mass_matrix([(q1, 0, 1, 0)], ["revolute"], [q1], [Link.point(1, 2.0)])
    Matrix([[2]])
    """
    return _chain(rows, kinds, q).mass_matrix(links, list(q))


def _chain(rows: Sequence[tuple] | DHChain, kinds: Sequence[str] | None, q: Sequence) -> DHChain:
    if isinstance(rows, DHChain):
        if kinds is not None and tuple(kinds) != rows.kinds:
            raise ModelError(f"kinds {tuple(kinds)} do not match the chain's {rows.kinds}")
        return rows
    if kinds is None:
        raise ModelError("DH rows need their kinds ('revolute' or 'prismatic' per row)")
    return DHChain.from_rows(rows, kinds, list(q))


def arm_ifield(
    name: str,
    coordinates: Sequence[str],
    rows: Sequence[tuple] | DHChain,
    kinds: Sequence[str] | None,
    links: Sequence[Link],
    params: Mapping[str, ParamLike] | None = None,
) -> IField:
    """An I-field for a rigid serial arm from its DH rows and links.

    ``rows`` is the arm's :class:`~robots.dh.DHChain` (``kinds`` None), or its DH rows
    written with the coordinate names as sympy symbols.  A link's mass may be a symbol
    (a payload, an uncertain mass) declared in ``params`` with its value, possibly
    :class:`~bondgraph.uncertainty.Uncertain`: the mass matrix is affine in every mass,
    and the ARRs' thresholds then cover the whole declared range.

    Parameters
    ----------
    name : str
    coordinates : sequence of str
    rows : DHChain or sequence of (theta, d, a, alpha)
    kinds : sequence of {"revolute", "prismatic"}, or None with a DHChain
    links : sequence of Link
    params : mapping of str to float or Uncertain, optional
        The symbols used by the links' masses (and inertias), with their values.

    Returns
    -------
    IField

    Examples
    --------
    >>> from bondgraph import Uncertain
    >>> q1, mp = sp.symbols("q1 mp")
    >>> arm = arm_ifield("arm", ["q1"], [(q1, 0, 0.5, 0)], ["revolute"],
    ...                  [Link.point(1, 2.0), Link.point(1, mp)], {"mp": Uncertain(0.5, 0.5)})
    >>> arm.mass_matrix
    Matrix([[mp/4 + 1/2]])
    """
    q = [sp.Symbol(c) for c in coordinates]
    M = dh_mass_matrix(rows, kinds, q, links)
    return IField(name, tuple(coordinates), M, params=dict(params or {}))
