"""Model factories for the benchmarks: n independent DC-motor joints in one bond graph.

Each chain is the DC-motor joint of :mod:`bondgraph.examples.dc_motor` (motor, gear, load,
current and speed sensors) copied into one graph with :meth:`bondgraph.BondGraph.include`
and the suffix ``str(k)``, so chain ``k`` has the elements ``U1, je1, Ra1, ...`` and the
sensors ``i1`` and ``omega1``. The chains share nothing: a derivation that scales with the
model should take n times as long for n chains.

Examples
--------
>>> bg = motor_chains(2)
>>> len(bg), len(bg.bonds)
(26, 24)
>>> expected_counts(2)
{'states': 4, 'arrs': 4}
"""

from __future__ import annotations

import sys
from pathlib import Path

# measure this checkout (and run without an install)
_ROOT = Path(__file__).resolve().parent.parent
if str(_ROOT) not in sys.path:
    sys.path.insert(0, str(_ROOT))

from bondgraph import BondGraph  # noqa: E402
from bondgraph.examples.dc_motor import dc_motor_joint  # noqa: E402

__all__ = ["dc_motor_joint", "expected_counts", "motor_chains"]


def motor_chains(n: int) -> BondGraph:
    """A bond graph of ``n`` independent DC-motor joints, suffixed ``1`` to ``n``.

    Parameters
    ----------
    n : int
        Number of chains (at least 1).

    Returns
    -------
    BondGraph
        A fresh graph (nothing derived from it is cached).
    """
    if n < 1:
        raise ValueError(f"motor_chains needs n >= 1, got {n}")
    bg = BondGraph(f"motor_chains_{n}")
    joint = dc_motor_joint()
    for k in range(1, n + 1):
        bg.include(joint, suffix=str(k))
    return bg


def expected_counts(n: int) -> dict[str, int]:
    """What a correct derivation gives for ``n`` chains: 2 states and 2 ARRs per chain.

    The load inertia ``Jz`` is dependent (rigidly geared to ``Jm``), so each chain has the
    states ``p_La`` and ``p_Jm``; its current and speed sensors give one ARR each.
    """
    return {"states": 2 * n, "arrs": 2 * n}
