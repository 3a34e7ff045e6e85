"""The SCARA's plant as one bond graph: four servo joints on the arm's I-field.

The arm's mass matrix comes from its links (masses :data:`ARM`, a declared payload range
:data:`PAYLOAD_RANGE`) along the same DH chain as the kinematics, :attr:`Scara.chain`
(:meth:`robots.dh.DHChain.mass_matrix`); the joints are :func:`robots.parts.servo_joint`
with the preset's motor, gears and sensors (:mod:`robots.scara_presets`).

Examples
--------
>>> bg = scara_bond_graph(preset="paper")
>>> sorted(bg["arm"].coordinates)
['q1', 'q2', 'q3', 'q4']
"""

from __future__ import annotations

import math

import sympy as sp

from bondgraph import BondGraph, MSe
from bondgraph.elements import IField
from bondgraph.errors import ModelError
from bondgraph.uncertainty import Uncertain
from robots.dh import Link
from robots.parts import SensorSpec, arm_ifield, servo_joint
from robots.scara_kinematics import Scara
from robots.scara_presets import scara_preset

__all__ = [
    "ARM",
    "GRAVITY",
    "PAYLOAD",
    "PAYLOAD_RANGE",
    "payload_parameter",
    "scara_bond_graph",
]

#: Link masses (kg) and inertias (kg m^2) of the arm, chosen plausibly for a 0.7 m SCARA
#: (the paper gives none): aluminium links as rods, a wrist housing at the elbow's end, the
#: rotating tool and the translating quill with its spindle and drill.
ARM = {
    "m1": 3.0,
    "m2": 2.0,
    "m_wrist": 0.8,
    "I_tool": 0.002,
    "m_quill": 1.0,
    "I_quill": 0.001,
}
GRAVITY = 9.81

#: The declared payload range (kg) at the quill's tip: a point mass moving with the quill,
#: anywhere in [0, 1] kg.  The ARRs use the middle of the range and their thresholds cover
#: all of it (``m_payload`` in the arm's mass matrix and in the payload's weight ``Gp4``).
PAYLOAD_RANGE = (0.0, 1.0)
#: The symbol of the payload mass, a parameter of the arm's I-field.
PAYLOAD = "m_payload"


def payload_parameter(payload_range: tuple[float, float] = PAYLOAD_RANGE) -> Uncertain:
    """The payload as an uncertain parameter: the middle of the range, half its width.

    Parameters
    ----------
    payload_range : (float, float)
        Lowest and highest payload (kg), ``0 <= low < high``.

    Returns
    -------
    Uncertain

    Raises
    ------
    ModelError
        The range is empty, reversed, negative or not finite (naming ``m_payload``).

    Examples
    --------
    >>> payload_parameter((0.0, 1.0))
    Uncertain(0.5, 0.5)
    """
    try:
        lo, hi = (float(x) for x in payload_range)
    except (TypeError, ValueError):
        raise ModelError(
            f"payload range of {PAYLOAD!r} must be two numbers (low, high) in kg, "
            f"got {payload_range!r}"
        ) from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 <= lo < hi):
        raise ModelError(
            f"payload range of {PAYLOAD!r} must satisfy 0 <= low < high (kg), got [{lo}, {hi}]"
        )
    return Uncertain((lo + hi) / 2, (hi - lo) / 2)


def _links(robot: Scara, payload: bool = True) -> list[Link]:
    """The links along ``robot.chain``; with ``payload`` a point mass ``m_payload`` at the
    quill's tip (frame 4's origin)."""
    links = [
        Link.rod(1, ARM["m1"], robot.r1),
        Link.rod(2, ARM["m2"], robot.r2),
        Link.point(2, ARM["m_wrist"]),
        Link.point(3, 0.0, ARM["I_tool"]),
        Link.point(4, ARM["m_quill"], ARM["I_quill"]),
    ]
    if payload:
        links.append(Link.point(4, sp.Symbol(PAYLOAD)))
    return links


def _arm(robot: Scara, payload: Uncertain | None = None) -> IField:
    """The arm's I-field: its mass matrix from the links along ``robot.chain``."""
    params = {} if payload is None else {PAYLOAD: payload}
    links = _links(robot, payload is not None)
    return arm_ifield("arm", ["q1", "q2", "q3", "q4"], robot.chain, None, links, params)


def scara_bond_graph(
    robot: Scara | None = None,
    preset: str = "paper",
    payload_range: tuple[float, float] | None = PAYLOAD_RANGE,
) -> BondGraph:
    """The SCARA as one bond graph: four servo joints and the arm's I-field.

    Joint k has the input ``Uk``, the current sensor ``ik``, the motor speed sensor
    ``omegak`` and the encoder ``qk`` (joint angle, or the quill's stroke d4 for k = 4);
    the arm ``arm`` couples the four load junctions ``jl1..jl4`` with its configuration-
    dependent mass matrix; gravity acts on the vertical axis: the quill's own weight ``G4``
    (a constant effort source) and the payload's weight ``Gp4 = m_payload g`` (a source
    whose law shares the arm's parameter ``m_payload``).

    Parameters
    ----------
    robot : Scara, optional
    preset : {"paper", "catalog"}
    payload_range : (float, float) or None
        The declared payload range in kg (:data:`PAYLOAD_RANGE`, 0 to 1 kg): the payload is
        the arm's uncertain parameter ``m_payload`` (:func:`payload_parameter`).  None
        builds the arm without a payload (the model before the payload was declared).

    Returns
    -------
    BondGraph

    Examples
    --------
    >>> bg = scara_bond_graph(preset="catalog")
    >>> len(bg.of_type(__import__("bondgraph").Df))
    12
    >>> bg["arm"].parameters
    {m_payload: Uncertain(0.5, 0.5)}
    """
    robot = robot or Scara()
    p = scara_preset(preset)
    payload = None if payload_range is None else payload_parameter(payload_range)
    bg = BondGraph(f"scara_{p.name}")
    bg.add(_arm(robot, payload))
    for k in (1, 2, 3, 4):
        linear = k == 4
        sensors = SensorSpec(
            current=p.current_bound,
            speed=p.speed_bound,
            resolution=p.stroke_resolution if linear else p.angle_resolution,
        )
        sub = servo_joint(
            p.motor,
            p.gear4 if linear else p.gear,
            screw_lead=p.lead if linear else None,
            sensors=sensors,
            gravity=ARM["m_quill"] * GRAVITY if linear else None,
        )
        bg.include(sub, suffix=str(k))
        bg.connect(f"jl{k}", "arm")
    if payload is not None:
        m = sp.Symbol(PAYLOAD)
        bg.add(MSe("Gp4", law=m * sp.Float(GRAVITY), params={PAYLOAD: payload}))
        bg.connect("Gp4", "jl4")
    return bg
