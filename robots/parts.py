"""Reusable robot parts as bond graphs: servo joints and rigid-arm I-fields.

A robot is a set of servo joints (motor, gear, optional screw, current / speed / position
sensors), included into one graph with a suffix each, and one I-field carrying the arm's
coupled rigid-body dynamics, whose mass matrix comes from the links' masses and inertias
along a Denavit-Hartenberg chain.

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
from dataclasses import dataclass, field

import sympy as sp

from bondgraph import GY, TF, BondGraph, Df, I, MSe, One, R, Se
from bondgraph.elements import IField
from bondgraph.errors import ModelError
from bondgraph.uncertainty import ParamLike, Uncertain, nominal_value

__all__ = [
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
        """Steady no-load motor speed per volt, K / (Ra fm + K^2) (ERRATA 10)."""
        K, Ra, fm = (float(nominal_value(x)) for x in (self.K, self.Ra, self.fm))
        return K / (Ra * fm + K**2)


@dataclass(frozen=True)
class SensorSpec:
    """Error bounds of a joint's sensors (None: exact) and the encoder's resolution.

    Examples
    --------
    >>> SensorSpec(current=0.01, speed=0.01, position=1e-4, resolution=2e-4).position
    0.0001
    """

    current: float | None = None
    speed: float | None = None
    position: float | None = None
    resolution: float | None = None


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
    """
    bg = BondGraph("servo_joint")
    parts = [
        MSe("U"),
        One("je"),
        R("Ra", motor.Ra),
        I("La", motor.La),
        Df("i", sensors.current),
        GY("K", motor.K),
        One("jm"),
        I("Jm", motor.Jm),
        R("fm", motor.fm),
        Df("omega", sensors.speed),
        TF("N", gear),
        One("jl"),
        Df("q", sensors.position, True, resolution=sensors.resolution),
    ]
    bonds = [
        ("U", "je"),
        ("je", "Ra"),
        ("je", "La"),
        ("je", "i"),
        ("je", "K"),
        ("K", "jm"),
        ("jm", "Jm"),
        ("jm", "fm"),
        ("jm", "omega"),
        ("jm", "N"),
    ]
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
        bonds += [("N", "js"), ("js", "S"), ("S", "jl")]
    else:
        bonds.append(("N", "jl"))
    bonds.append(("jl", "q"))
    if gravity is not None:
        parts.append(Se("G", float(gravity)))
        bonds.append(("G", "jl"))
    for p in parts:
        bg.add(p)
    for a, b in bonds:
        bg.connect(a, b)
    return bg


@dataclass(frozen=True)
class Link:
    """A rigid link attached to DH frame ``frame`` (1-based: frame i moves with joint i).

    ``com`` is the centre of mass in that frame's coordinates, ``inertia`` the 3x3 inertia
    tensor about the centre of mass in the same axes.

    Examples
    --------
    >>> Link(frame=1, mass=4.0, com=(-0.2, 0, 0), inertia=((0, 0, 0), (0, 0, 0), (0, 0, 0.05)))
    Link(frame=1, mass=4.0, com=(-0.2, 0, 0), inertia=((0, 0, 0), (0, 0, 0), (0, 0, 0.05)))
    """

    frame: int
    mass: float | sp.Expr
    com: tuple = (0, 0, 0)
    inertia: tuple = field(default=((0, 0, 0), (0, 0, 0), (0, 0, 0)))

    @classmethod
    def rod(cls, frame: int, mass: float, length: float) -> Link:
        """A slender rod along the frame's -x axis, ending at the frame origin (a DH link).

        Its centre of mass is at ``-length/2`` and its inertia about the z axis through the
        centre of mass is ``m L^2 / 12``.
        """
        izz = mass * length**2 / 12
        return cls(frame, mass, (-length / 2, 0, 0), ((0, 0, 0), (0, izz, 0), (0, 0, izz)))

    @classmethod
    def point(cls, frame: int, mass: float, izz: float = 0.0) -> Link:
        """A lumped mass at the frame origin with inertia ``izz`` about the frame's z axis."""
        return cls(frame, mass, (0, 0, 0), ((0, 0, 0), (0, 0, 0), (0, 0, izz)))


def _dh(theta, d, a, alpha) -> sp.Matrix:
    ct, st, ca, sa = sp.cos(theta), sp.sin(theta), sp.cos(alpha), sp.sin(alpha)
    return sp.Matrix(
        [
            [ct, -st * ca, st * sa, a * ct],
            [st, ct * ca, -ct * sa, a * st],
            [0, sa, ca, d],
            [0, 0, 0, 1],
        ]
    )


def dh_mass_matrix(
    rows: Sequence[tuple], kinds: Sequence[str], q: Sequence[sp.Symbol], links: Sequence[Link]
) -> sp.Matrix:
    """The mass matrix M(q) of a serial chain from its links: sum m Jv^T Jv + Jw^T I Jw.

    Parameters
    ----------
    rows : sequence of (theta, d, a, alpha)
        Standard DH rows as sympy expressions of the joint coordinates ``q``.
    kinds : sequence of {"revolute", "prismatic"}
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
    # exact arithmetic: floats would leave 1e-18 debris that trigsimp cannot cancel
    exact = lambda x: sp.nsimplify(x, rational=True)  # noqa: E731
    frames = [sp.eye(4)]
    for row in rows:
        frames.append(
            frames[-1]
            * _dh(
                *(
                    sp.sympify(x).xreplace({f: exact(f) for f in sp.sympify(x).atoms(sp.Float)})
                    for x in row
                )
            )
        )
    n = len(q)
    M = sp.zeros(n, n)
    for link in links:
        T = frames[link.frame]
        pc = (T * sp.Matrix([*map(exact, link.com), 1]))[:3, 0]
        Jv = pc.jacobian(list(q))
        Jw = sp.zeros(3, n)
        for j in range(link.frame):
            if kinds[j] == "revolute":
                Jw[:, j] = frames[j][:3, 2]
        Rm = T[:3, :3]
        Ic = sp.Matrix(link.inertia).applyfunc(exact)
        M += exact(link.mass) * Jv.T * Jv + Jw.T * Rm * Ic * Rm.T * Jw
    return M.applyfunc(lambda e: sp.trigsimp(sp.expand(e)))


def arm_ifield(
    name: str,
    coordinates: Sequence[str],
    rows: Sequence[tuple],
    kinds: Sequence[str],
    links: Sequence[Link],
    params: Mapping[str, ParamLike] | None = None,
) -> IField:
    """An I-field for a rigid serial arm from its DH rows and links.

    ``rows`` may use the coordinate names as sympy symbols.  A link's mass may be a symbol
    (a payload, an uncertain mass) declared in ``params`` with its value, possibly
    :class:`~bondgraph.uncertainty.Uncertain`: the mass matrix is affine in every mass,
    and the ARRs' thresholds then cover the whole declared range.

    Parameters
    ----------
    name : str
    coordinates : sequence of str
    rows : sequence of (theta, d, a, alpha)
    kinds : sequence of {"revolute", "prismatic"}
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
