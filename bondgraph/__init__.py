"""bondgraph-fdi: model-based fault diagnosis with bond graphs.

Examples
--------
>>> from bondgraph import BondGraph, R
>>> BondGraph("demo")
BondGraph('demo': 0 elements, 0 bonds)
"""

from bondgraph.causality import Causality, assign_causality
from bondgraph.elements import (
    GY,
    MGY,
    MTF,
    TF,
    C,
    De,
    Df,
    I,
    MSe,
    MSf,
    One,
    R,
    Se,
    Sf,
    Zero,
    displacement,
    effort,
    flow,
    momentum,
    signal,
    t,
)
from bondgraph.errors import (
    BondGraphError,
    CausalityError,
    DataError,
    DerivationError,
    ModelError,
    SimulationError,
)
from bondgraph.model import Bond, BondGraph
from bondgraph.uncertainty import Uncertain

__all__ = [
    "GY",
    "MGY",
    "MTF",
    "TF",
    "Bond",
    "BondGraph",
    "BondGraphError",
    "C",
    "Causality",
    "CausalityError",
    "DataError",
    "De",
    "DerivationError",
    "Df",
    "I",
    "MSe",
    "MSf",
    "ModelError",
    "One",
    "R",
    "Se",
    "Sf",
    "SimulationError",
    "Uncertain",
    "Zero",
    "assign_causality",
    "displacement",
    "effort",
    "flow",
    "momentum",
    "signal",
    "t",
]

__version__ = "0.1.0"
