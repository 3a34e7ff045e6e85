"""Zero-argument factories for the command-line tests (``tests/cli_models.py:FACTORY``)."""

from __future__ import annotations

from bondgraph import BondGraph, ModelError
from bondgraph.examples.dc_motor import dc_motor_joint

__all__ = ["model_error", "noisy_joint", "not_a_graph", "sensorless"]

CURRENT_BOUND = 0.005
SPEED_BOUND = 0.01


def noisy_joint() -> BondGraph:
    """The DC-motor joint with bounded current and speed sensors."""
    return dc_motor_joint(current_bound=CURRENT_BOUND, speed_bound=SPEED_BOUND)


def not_a_graph() -> str:
    """A factory that returns something other than a bond graph."""
    return "not a bond graph"


def model_error() -> BondGraph:
    """A factory whose model is malformed."""
    raise ModelError("element 'X': port left open")


def sensorless() -> BondGraph:
    """A model without sensors: deriving its ARRs raises a DerivationError."""
    bg = dc_motor_joint()
    out = BondGraph("sensorless")
    for el in bg:
        if el.name not in ("i", "omega"):
            out.add(el)
    for b in bg.bonds:
        if b.head not in ("i", "omega"):
            out.connect(b.tail, b.head)
    return out
