"""bondgraph-fdi: model-based fault diagnosis with bond graphs.

Examples
--------
>>> from bondgraph import BondGraph, R
>>> BondGraph("demo")
BondGraph('demo': 0 elements, 0 bonds)
"""

from bondgraph.arr import ARR, ARRSet
from bondgraph.causality import Causality, assign_causality
from bondgraph.controllers import PI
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
from bondgraph.faults import ActuatorFault, ParameterChange, SensorBias
from bondgraph.graph import Graph
from bondgraph.model import Bond, BondGraph
from bondgraph.simulate import Simulator, Trajectory, simulate
from bondgraph.uncertainty import Uncertain

__all__ = [
    "ARR",
    "GY",
    "MGY",
    "MTF",
    "PI",
    "TF",
    "ARRSet",
    "ActuatorFault",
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
    "Graph",
    "I",
    "MSe",
    "MSf",
    "ModelError",
    "One",
    "ParameterChange",
    "R",
    "Se",
    "SensorBias",
    "Sf",
    "SimulationError",
    "Simulator",
    "Trajectory",
    "Uncertain",
    "Zero",
    "assign_causality",
    "displacement",
    "effort",
    "flow",
    "momentum",
    "signal",
    "simulate",
    "t",
]

__version__ = "0.1.0"
