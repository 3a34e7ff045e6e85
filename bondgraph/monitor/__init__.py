"""Online monitoring: residuals, bounds, alarms and diagnosis block by block.

:class:`Monitor` (:mod:`bondgraph.monitor.core`) gives, sample by sample or block by
block, exactly what batch :func:`bondgraph.evaluation.evaluate` gives on the whole record,
with fixed memory, and runs the diagnosis on detection; its events are in
:mod:`bondgraph.monitor.events`, the readers of robot logs in
:mod:`bondgraph.monitor.sources`.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
Monitor(dc_motor_joint, 2 ARR(s), dt = 0.001 s, method 'filter', 0 samples)
"""

from bondgraph.monitor.core import Monitor, MonitorBlock, Persistence
from bondgraph.monitor.events import Detected, Estimate, MonitorEvent, Verdict

__all__ = [
    "Detected",
    "Estimate",
    "Monitor",
    "MonitorBlock",
    "MonitorEvent",
    "Persistence",
    "Verdict",
]
