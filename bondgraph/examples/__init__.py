"""Example models shipped with the package, importable from an installed wheel.

- :mod:`bondgraph.examples.dc_motor`: one SCARA joint (DC motor, gear, rigid load) with
  current and speed sensors, the model most of the documentation uses.
- :mod:`bondgraph.examples.planar_arm`: a two-link planar arm whose inertia is an I-field,
  driven by two servo joints, with a friction fault diagnosed end to end.

The same models can be given to the CLI as ``bondgraph.examples.dc_motor:dc_motor_joint``
(or, from a checkout, as the file ``examples/dc_motor.py:dc_motor_joint``).
"""

__all__ = ["dc_motor", "planar_arm"]
