"""Detectability and single-fault isolability: from ARRs, from the bank, or structurally.

Fault i can be told from fault j (``isolable[i][j]``) when some ARR is sensitive to i and
not to j: a fault of i fires it while a fault of j leaves it silent.  A fault is detectable
when some ARR is sensitive to it, and fully isolable when it can be told from every other
fault.  :func:`isolability` reads this off the fault signature of an ARR set or of the
whole ARR bank (:mod:`bondgraph.bank`); :func:`structural_isolability` reads it off the
equations alone, the way structural analysis does (Frisk, Krysander et al.): i can be told
from j when an equation of i lies in the overdetermined part of the equations without j's.
The bank realises every MSO set in derivative causality, so its isolability equals the
structural one unless an MSO needs an integration or a parameter cancels.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> bg = dc_motor_joint()
>>> iso = isolability(bg.arrs())
>>> iso.isolable_from("i", "omega"), iso.isolable_from("Ra", "La")
(False, False)
>>> isolability(bg.arr_bank()).isolable_from("i", "omega")
True
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import sympy as sp

from bondgraph.arr import ARRSet
from bondgraph.bank import ARRBank, StructuralModel, overdetermined_part, structural_model
from bondgraph.errors import UnknownNameError
from bondgraph.graph import Graph
from bondgraph.signature import FaultSignatureMatrix

__all__ = [
    "Isolability",
    "format_isolability",
    "isolability",
    "isolability_command",
    "structural_isolability",
]


@dataclass(frozen=True)
class Isolability:
    """Which fault can be told from which.

    Attributes
    ----------
    model : str
    source : str
        ``"arrs"``, ``"bank"`` or ``"structural"``.
    faults : tuple of str
    detectable : dict of str to bool
    matrix : tuple of tuple of bool
        ``matrix[i][j]``: fault i can be told from fault j (False on the diagonal).
    arrs : tuple of str
        The ARRs the analysis used (empty for the structural one).

    Examples
    --------
    >>> iso = Isolability("m", "arrs", ("a", "b"), {"a": True, "b": True},
    ...                   ((False, True), (False, False)))
    >>> iso.isolable, iso.strongly_isolable, iso.classes
    ({'a': True, 'b': True}, {'a': True, 'b': False}, [('a',), ('b',)])
    """

    model: str
    source: str
    faults: tuple[str, ...]
    detectable: dict[str, bool]
    matrix: tuple[tuple[bool, ...], ...]
    arrs: tuple[str, ...] = ()

    def _index(self, fault: str) -> int:
        try:
            return self.faults.index(fault)
        except ValueError:
            raise UnknownNameError(
                f"{self.model}: no fault {fault!r} (have {', '.join(self.faults)})"
            ) from None

    def isolable_from(self, fault: str, other: str) -> bool:
        """True when ``fault`` can be told from ``other``."""
        return self.matrix[self._index(fault)][self._index(other)]

    @property
    def isolable(self) -> dict[str, bool]:
        """Ib of the signature: detectable, and its ARRs differ from every other fault's.

        Each other fault j is told apart in one direction or the other (a silent ARR
        then exonerates); :attr:`strongly_isolable` asks for ``matrix[i][j]`` for all j.
        """
        n = len(self.faults)
        m = self.matrix
        return {
            f: self.detectable[f] and all(m[i][j] or m[j][i] for j in range(n) if j != i)
            for i, f in enumerate(self.faults)
        }

    @property
    def strongly_isolable(self) -> dict[str, bool]:
        """Detectable and told from every other fault by an ARR it fires alone."""
        n = len(self.faults)
        return {
            f: self.detectable[f] and all(self.matrix[i][j] for j in range(n) if j != i)
            for i, f in enumerate(self.faults)
        }

    @property
    def classes(self) -> list[tuple[str, ...]]:
        """The groups of faults that cannot be told apart in either direction.

        Faults that fire the same ARRs; an undetectable fault is in the group of the
        other undetectable ones.
        """
        out: list[tuple[str, ...]] = []
        placed: set[int] = set()
        n = len(self.faults)
        for i in range(n):
            if i in placed:
                continue
            group = [
                j for j in range(n)
                if j not in placed and not self.matrix[i][j] and not self.matrix[j][i]
            ]
            placed.update(group)
            out.append(tuple(self.faults[j] for j in group))
        return out

    @property
    def n_isolable(self) -> int:
        """How many faults are fully isolable."""
        return sum(self.isolable.values())

    def at_least(self, other: Isolability) -> bool:
        """True when every isolation and detection of ``other`` holds here too.

        Compared on the faults both hold.
        """
        common = [f for f in other.faults if f in self.faults]
        for f in common:
            if other.detectable[f] and not self.detectable[f]:
                return False
            for g in common:
                if f != g and other.isolable_from(f, g) and not self.isolable_from(f, g):
                    return False
        return True

    def table(self) -> str:
        """The matrix as text: ``x`` where the row's fault can be told from the column's."""
        w = max(4, *(len(f) for f in self.faults))
        lines = [
            f"isolability of {self.model} ({self.source}"
            + (f", {len(self.arrs)} ARRs" if self.arrs else "")
            + "): x = the row's fault can be told from the column's",
            " " * (w + 1) + "".join(f"{f:>{w + 1}}" for f in self.faults) + "  det  iso",
        ]
        iso = self.isolable
        for f, row in zip(self.faults, self.matrix, strict=True):
            cells = "".join(f"{('x' if v else '.'):>{w + 1}}" for v in row)
            lines.append(
                f"{f:<{w + 1}}{cells}  {int(self.detectable[f]):>3}  {int(iso[f]):>3}"
            )
        lines.append("not told apart: " + "; ".join(
            "{" + ", ".join(c) + "}" for c in self.classes if len(c) > 1
        ) if any(len(c) > 1 for c in self.classes) else "every fault is isolable")
        return "\n".join(lines)

    __str__ = table

    def to_latex(self) -> str:
        """The matrix as a LaTeX ``array`` (1: the row's fault is told from the column's)."""
        names = [sp.latex(sp.Symbol(f)) for f in self.faults]
        rows = [" & ".join(["", *names, r"M_b", r"I_b"])]
        iso = self.isolable
        for f, name, row in zip(self.faults, names, self.matrix, strict=True):
            cells = [str(int(v)) for v in row]
            rows.append(" & ".join([name, *cells, str(int(self.detectable[f])), str(int(iso[f]))]))
        cols = "l|" + "c" * len(names) + "|cc"
        return rf"\begin{{array}}{{{cols}}}" + r" \\ ".join(rows) + r"\end{array}"

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict: model, source, arrs, faults, detectable, isolable, matrix."""
        return {
            "model": self.model,
            "source": self.source,
            "arrs": list(self.arrs),
            "faults": list(self.faults),
            "detectable": {f: bool(v) for f, v in self.detectable.items()},
            "isolable": self.isolable,
            "matrix": [[bool(v) for v in row] for row in self.matrix],
            "classes": [list(c) for c in self.classes],
        }


def _check_faults(model: str, have: Sequence[str], faults: Sequence[str] | None) -> tuple:
    if faults is None:
        return tuple(have)
    for f in faults:
        if f not in have:
            raise UnknownNameError(f"{model}: no fault candidate {f!r} (have {', '.join(have)})")
    return tuple(faults)


def isolability(
    arrs: ARRSet | ARRBank | FaultSignatureMatrix, faults: Sequence[str] | None = None
) -> Isolability:
    """Detectability and isolability from the fault signature of ARRs.

    Parameters
    ----------
    arrs : ARRSet, ARRBank or FaultSignatureMatrix
        An ARR set (``bg.arrs()``, ``bank.select(...)``), the whole bank (its realised
        entries) or a signature.
    faults : sequence of str, optional
        The faults to compare (all fault candidates by default).

    Returns
    -------
    Isolability

    Raises
    ------
    UnknownNameError
        A fault that is no candidate (listing the candidates).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> isolability(dc_motor_joint().arrs(), faults=["Ra", "Jm", "K", "i"]).isolable
    {'Ra': True, 'Jm': True, 'K': False, 'i': False}
    """
    if isinstance(arrs, ARRBank):
        sig, source, model = arrs.signature, "bank", arrs.graph.name
    elif isinstance(arrs, FaultSignatureMatrix):
        sig, source, model = arrs, "arrs", "signature"
    else:
        sig, source, model = arrs.signature, "arrs", arrs.model
    names = _check_faults(model, sig.fault_names, faults)
    cols = {f: sig.column(f) for f in names}
    det = {f: any(cols[f]) for f in names}
    matrix = tuple(
        tuple(
            f != g and any(a and not b for a, b in zip(cols[f], cols[g], strict=True))
            for g in names
        )
        for f in names
    )
    return Isolability(model, source, names, det, matrix, tuple(sig.arrs))


def structural_isolability(
    model: Graph | StructuralModel, faults: Sequence[str] | None = None
) -> Isolability:
    """Detectability and isolability of the equations' structure (no ARR derived).

    Fault j's equations are removed; the faults with an equation in the overdetermined
    part of the rest can be told from j.  A fault is detectable when one of its equations
    lies in the overdetermined part of the whole model.

    Parameters
    ----------
    model : Graph or StructuralModel
    faults : sequence of str, optional

    Returns
    -------
    Isolability

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> structural_isolability(dc_motor_joint()).isolable_from("i", "omega")
    True
    """
    sm = model if isinstance(model, StructuralModel) else structural_model(model)
    names = _check_faults(sm.graph.name, sm.all_faults, faults)
    eqs = {f: sm.fault_equations(f) for f in names}
    whole = overdetermined_part(dict(enumerate(sm.variables)))
    det = {f: bool(eqs[f] & whole) for f in names}
    told: dict[str, set[str]] = {}
    for g in names:
        kept = {k: v for k, v in enumerate(sm.variables) if k not in eqs[g]}
        plus = overdetermined_part(kept)
        told[g] = {f for f in names if f != g and eqs[f] & plus}
    matrix = tuple(tuple(f in told[g] for g in names) for f in names)
    return Isolability(sm.graph.name, "structural", names, det, matrix)


def format_isolability(iso: Isolability, form: str = "text") -> str:
    """``iso`` as ``"text"``, ``"latex"`` or ``"json"`` (the command line's output)."""
    if form == "json":
        return json.dumps(iso.to_json(), indent=2)
    if form == "latex":
        return iso.to_latex()
    return iso.table()


def isolability_command(args: Any, load: Any) -> int:
    """``bondgraph isolability MODULE:FACTORY [--faults ...] [--bank] [--structural]
    [--json | --latex]``: ``load`` turns ``args.model`` into the bond graph."""
    bg = load(args.model)
    faults = args.faults or None
    if args.structural:
        iso = structural_isolability(bg, faults)
    elif args.bank:
        iso = isolability(bg.arr_bank(), faults)
    else:
        iso = isolability(bg.arrs(), faults)
    print(format_isolability(iso, "json" if args.json else "latex" if args.latex else "text"))
    return 0
