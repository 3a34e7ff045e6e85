"""The project's exception hierarchy, rooted at :class:`BondGraphError`.

Every message names the element, bond or signal at fault.

Examples
--------
>>> from bondgraph.errors import BondGraphError, ModelError
>>> issubclass(ModelError, BondGraphError)
True
"""

from __future__ import annotations

from codegen.errors import DataError as _CodegenDataError

__all__ = [
    "BondGraphError",
    "CausalityError",
    "DataError",
    "DerivationError",
    "ModelError",
    "SimulationError",
]


class BondGraphError(Exception):
    """Root of every error raised by :mod:`bondgraph`."""


class ModelError(BondGraphError, ValueError):
    """The model is malformed: unknown or duplicate names, open ports, wrong bond counts."""


class CausalityError(BondGraphError):
    """Causality cannot be assigned: a causal conflict or an unsolvable algebraic loop."""


class DerivationError(BondGraphError):
    """Equations or ARRs cannot be derived (a law that cannot be inverted, no redundancy)."""


class SimulationError(BondGraphError):
    """The simulator cannot run the model (bad inputs, integration failure)."""


class DataError(BondGraphError, _CodegenDataError):
    """Measured or simulated data is unusable (missing signal, NaN, gaps, unequal lengths)."""
