"""The four-axis SCARA drilling robot of the paper: the public entry, in one import.

The robot lives in three modules, gathered here under the names used since the start:

* :mod:`robots.scara_kinematics`: :class:`Scara` (forward and inverse kinematics, the
  Jacobian, joint rates), :class:`Unreachable`, :class:`Singular`, :data:`BOUNDARY_TOL`,
  :data:`SINGULAR_TOL` (numpy only);
* :mod:`robots.scara_presets`: the parameter sets :class:`ScaraPreset`,
  :data:`SCARA_PRESETS` (``paper``, ``catalog``) and :func:`scara_preset`;
* :mod:`robots.scara_plant`: the plant's bond graph :func:`scara_bond_graph`, the arm's
  masses :data:`ARM`, :data:`GRAVITY` and the payload (:data:`PAYLOAD`,
  :data:`PAYLOAD_RANGE`, :func:`payload_parameter`).

The kinematics follow the corrected chain ``0M4 = Rz(th1) Tz(d1) Tx(r1) . Rz(th2) Tx(r2) .
Rz(th3) . Tz(-d4)``: ``p = (r1 c1 + r2 c12, r1 s1 + r2 s12, d1 - d4)``, tool yaw
``th1 + th2 + th3``, joints ``q = (theta1, theta2, theta3, d4)``.

Examples
--------
>>> Scara().position([0.0, 0.0, 0.0, 0.1]).round(12).tolist()   # stretched out along x
[0.7, 0.0, 0.4]
>>> scara_preset("catalog").controller, len(scara_bond_graph().of_type(__import__("bondgraph").Df))
('PIV', 12)
"""

from __future__ import annotations

from robots.scara_kinematics import BOUNDARY_TOL, SINGULAR_TOL, Scara, Singular, Unreachable
from robots.scara_plant import (
    ARM,
    GRAVITY,
    PAYLOAD,
    PAYLOAD_RANGE,
    payload_parameter,
    scara_bond_graph,
)
from robots.scara_presets import SCARA_PRESETS, ScaraPreset, scara_preset

__all__ = [
    "ARM",
    "BOUNDARY_TOL",
    "GRAVITY",
    "PAYLOAD",
    "PAYLOAD_RANGE",
    "SCARA_PRESETS",
    "SINGULAR_TOL",
    "Scara",
    "ScaraPreset",
    "Singular",
    "Unreachable",
    "payload_parameter",
    "scara_bond_graph",
    "scara_preset",
]
