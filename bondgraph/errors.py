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
    "UnknownNameError",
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


class UnknownNameError(BondGraphError, KeyError):
    """A name the object does not hold (an ARR, a fault candidate); the message lists its names.

    A :class:`KeyError` too, for the callers that catch one; its message is printed as is.

    Examples
    --------
    >>> str(UnknownNameError("unknown ARR 'ARR9' (have ARR1, ARR2)"))
    "unknown ARR 'ARR9' (have ARR1, ARR2)"
    """

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""
