"""The DC-motor joint as a file the CLI can load (`examples/dc_motor.py:dc_motor_joint`).

The model itself lives in the package, :mod:`bondgraph.examples.dc_motor`.
"""

from bondgraph.examples.dc_motor import dc_motor_joint

__all__ = ["dc_motor_joint"]
