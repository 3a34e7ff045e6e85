"""The fault signature matrix: which ARR sees which fault, detectability and isolability.

Fault candidates are every element's parameters (a change of it), every sensor (an
additive bias) and every known source (an actuator fault).  ARR k is sensitive to a
parameter or a sensor when its residual depends on that symbol or signal, and to a source
when the source lies in its structural support.  ``Mb`` (detectable) is 1 when some ARR is
sensitive; ``Ib`` (isolable) is 1 when the fault's column is non-zero and differs from every
other fault's (see ``docs/arrs.md``).

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> sig = dc_motor_joint().arrs().signature
>>> sig.column("Ra"), sig.column("i")
((1, 0), (1, 1))
>>> sig.isolate({"ARR1": True, "ARR2": False})
['La', 'Ra', 'U']
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import sympy as sp
from sympy.core.function import AppliedUndef

from bondgraph.elements import Sensor, Source
from bondgraph.errors import UnknownNameError

__all__ = ["FaultCandidate", "FaultSignatureMatrix"]


@dataclass(frozen=True)
class FaultCandidate:
    """A fault the diagnosis can consider: a parameter, a sensor or an actuator.

    Examples
    --------
    >>> FaultCandidate("Ra", "parameter", "Ra")
    FaultCandidate(name='Ra', kind='parameter', element='Ra')
    """

    name: str
    kind: str
    element: str


@dataclass(frozen=True)
class FaultSignatureMatrix:
    """Rows are ARRs, columns are fault candidates; entries 0/1.

    Examples
    --------
    >>> m = FaultSignatureMatrix(("r1",), (FaultCandidate("a", "sensor", "a"),), ((1,),))
    >>> m.detectable, m.isolable
    ({'a': 1}, {'a': 1})
    """

    arrs: tuple[str, ...]
    faults: tuple[FaultCandidate, ...]
    matrix: tuple[tuple[int, ...], ...]

    @classmethod
    def from_arrs(cls, arrset) -> FaultSignatureMatrix:
        """Build the matrix of an :class:`~bondgraph.arr.ARRSet`."""
        bg = arrset.graph
        faults: list[FaultCandidate] = []
        for el in bg:
            if isinstance(el, Sensor):
                faults.append(FaultCandidate(el.name, "sensor", el.name))
            elif isinstance(el, Source):
                if el.known:
                    faults.append(FaultCandidate(el.name, "actuator", el.name))
            else:
                for sym in el.parameters:
                    faults.append(FaultCandidate(sym.name, "parameter", el.name))
        rows = []
        # a derived signal (bondgraph.evaluation.DerivedSignal) reads the sensors of its inputs
        from bondgraph.evaluation import derived_signals

        reads = {
            n: {f.func.__name__ for e in d.inputs for f in sp.sympify(e).atoms(AppliedUndef)}
            for d in derived_signals(arrset)
            for n in d.names
        }
        for a in arrset:
            funcs = {f.func.__name__ for f in a.residual.atoms(sp.core.function.AppliedUndef)}
            funcs |= {s for f in funcs & set(reads) for s in reads[f]}
            symbols = {s.name for s in a.residual.free_symbols}
            support = set(a.support)
            row = []
            for f in faults:
                if f.kind == "parameter":
                    hit = f.name in symbols
                elif f.kind == "sensor":
                    hit = f.name in funcs
                else:
                    hit = f.element in support
                row.append(int(hit))
            rows.append(tuple(row))
        return cls(tuple(arrset.names), tuple(faults), tuple(rows))

    @property
    def fault_names(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.faults)

    def column(self, fault: str) -> tuple[int, ...]:
        """The signature of one fault: one entry per ARR."""
        j = self._index(fault)
        return tuple(row[j] for row in self.matrix)

    def _index(self, fault: str) -> int:
        try:
            return self.fault_names.index(fault)
        except ValueError:
            raise UnknownNameError(
                f"no fault candidate {fault!r} (have {', '.join(self.fault_names)})"
            ) from None

    @property
    def detectable(self) -> dict[str, int]:
        """Mb: 1 when some ARR is sensitive to the fault."""
        return {f.name: int(any(self.column(f.name))) for f in self.faults}

    @property
    def isolable(self) -> dict[str, int]:
        """Ib: 1 when the fault's signature is non-zero and unlike every other fault's."""
        cols = {f.name: self.column(f.name) for f in self.faults}
        out = {}
        for name, col in cols.items():
            unique = all(col != other for n, other in cols.items() if n != name)
            out[name] = int(any(col) and unique)
        return out

    def sensitive_to(self, arr: str) -> tuple[str, ...]:
        """The faults ARR ``arr`` is sensitive to.

        Examples
        --------
        >>> m = FaultSignatureMatrix(("r1",), (FaultCandidate("a", "sensor", "a"),), ((1,),))
        >>> m.sensitive_to("r1")
        ('a',)
        """
        i = self._arr_index(arr)
        return tuple(f.name for f, hit in zip(self.faults, self.matrix[i], strict=True) if hit)

    def _arr_index(self, arr: str) -> int:
        try:
            return self.arrs.index(arr)
        except ValueError:
            raise UnknownNameError(f"unknown ARR {arr!r} (have {', '.join(self.arrs)})") from None

    def isolate(self, alarms: Mapping[str, bool] | Sequence[str]) -> list[str]:
        """The single faults consistent with a pattern of fired and silent ARRs.

        ``alarms`` maps ARR names to fired (True) or silent (False); ARRs left out are not
        used.  A sequence of names means those fired and all others stayed silent.  An
        unknown ARR name is an :class:`~bondgraph.errors.UnknownNameError` (a ``KeyError``)
        naming it and listing the matrix's ARRs.

        Examples
        --------
        >>> m = FaultSignatureMatrix(("r1", "r2"), (FaultCandidate("a", "sensor", "a"),),
        ...                          ((1,), (0,)))
        >>> m.isolate(["r1"])
        ['a']
        """
        names = alarms if isinstance(alarms, Mapping) else set(alarms)
        for a in sorted(names, key=str):
            self._arr_index(a)
        if not isinstance(alarms, Mapping):
            alarms = {a: a in names for a in self.arrs}
        if not any(alarms.values()):
            return []
        out = []
        for f in self.faults:
            col = dict(zip(self.arrs, self.column(f.name), strict=True))
            if all(bool(col[a]) == bool(v) for a, v in alarms.items()):
                out.append(f.name)
        return sorted(out)

    def table(self) -> str:
        """The matrix as a text table with the Mb and Ib rows."""
        names = self.fault_names
        width = max(4, *(len(n) for n in names))
        head = " " * 8 + "".join(f"{n:>{width + 1}}" for n in names)
        lines = [head]
        for a, row in zip(self.arrs, self.matrix, strict=True):
            lines.append(f"{a:<8}" + "".join(f"{v:>{width + 1}}" for v in row))
        det, iso = self.detectable, self.isolable
        lines.append(f"{'Mb':<8}" + "".join(f"{det[n]:>{width + 1}}" for n in names))
        lines.append(f"{'Ib':<8}" + "".join(f"{iso[n]:>{width + 1}}" for n in names))
        return "\n".join(lines)

    __str__ = table

    def __repr__(self) -> str:
        return self.table()

    def to_latex(self) -> str:
        """The matrix as a LaTeX ``array`` with the Mb and Ib rows."""
        names = [sp.latex(sp.Symbol(n)) for n in self.fault_names]
        cols = "l|" + "c" * len(names)
        rows = [" & ".join(["", *names])]
        for a, row in zip(self.arrs, self.matrix, strict=True):
            rows.append(" & ".join([rf"\mathrm{{{a}}}", *map(str, row)]))
        det, iso = self.detectable, self.isolable
        rows.append(" & ".join([r"M_b", *(str(det[n]) for n in self.fault_names)]))
        rows.append(" & ".join([r"I_b", *(str(iso[n]) for n in self.fault_names)]))
        return rf"\begin{{array}}{{{cols}}}" + r" \\ ".join(rows) + r"\end{array}"

    def _repr_latex_(self) -> str:
        return f"$\\displaystyle {self.to_latex()}$"
