"""The user's bond graph: a :class:`~bondgraph.graph.Graph` with its analyses as methods.

The analyses live in their own modules and take any graph; this module, at the top of the
core's layers, binds them to the class users build: ``bg.causality()``,
``bg.state_equations()``, ``bg.arrs()`` and ``bg.lft()``.

Examples
--------
>>> from bondgraph.elements import Se, R, One
>>> bg = BondGraph("rc")
>>> s, j, r = bg.add(Se("V", 1.0)), bg.add(One("j")), bg.add(R("R1", 10.0))
>>> bg.connect(s, j), bg.connect(j, r)
(Bond(1, 'V' -> 'j'), Bond(2, 'j' -> 'R1'))
>>> bg.validate()
>>> bg.state_equations().states
[]
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from bondgraph.arr import ARRSet, derive_arrs
from bondgraph.causality import Causality, assign_causality
from bondgraph.equations import StateEquations, state_equations
from bondgraph.graph import Bond, Graph
from bondgraph.lft import LFTGraph, lft

if TYPE_CHECKING:
    from bondgraph.bank import ARRBank

__all__ = ["Bond", "BondGraph"]


class BondGraph(Graph):
    """A bond-graph model: a named set of elements joined by power bonds.

    Parameters
    ----------
    name : str
        The model's name (used in generated code and reports).

    Examples
    --------
    >>> from bondgraph.elements import MSe, One, R
    >>> bg = BondGraph("demo")
    >>> u = bg.add(MSe("U"))
    >>> bg["U"] is u
    True
    """

    def causality(self, mode: str = "integral") -> Causality:
        """Assign causality: ``"integral"`` (simulation) or ``"derivative"`` (diagnosis).

        See :func:`bondgraph.causality.assign_causality`.
        """
        return assign_causality(self, mode)

    def state_equations(self) -> StateEquations:
        """The explicit state equations dx/dt = f(x, u, p, t) and the sensor outputs.

        See :func:`bondgraph.equations.state_equations`.
        """
        return state_equations(self)

    def arrs(self, *, bounds: str = "exact") -> ARRSet:
        """Derive the ARRs with their BG-LFT thresholds.

        See :func:`bondgraph.arr.derive_arrs` for ``bounds``.
        """
        return derive_arrs(self, bounds=bounds)

    def arr_bank(self, *, limit: int = 100) -> ARRBank:
        """Every ARR the graph admits, one per MSO set, to select sets from.

        See :func:`bondgraph.bank.arr_bank` for ``limit``.
        """
        from bondgraph.bank import arr_bank

        return arr_bank(self, limit=limit)

    def lft(self) -> LFTGraph:
        """The BG-LFT expanded graph (see :func:`bondgraph.lft.lft`)."""
        return lft(self)
