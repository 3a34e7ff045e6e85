"""The graph itself: elements, bonds, lookup, composition and validation.

:class:`Graph` is the data structure every analysis reads; it knows nothing of causality,
equations or ARRs.  Users build a :class:`bondgraph.model.BondGraph`, which is a
:class:`Graph` with those analyses as methods (``bg.arrs()``); the analyses themselves take
any :class:`Graph`, such as the expanded BG-LFT graph.

Examples
--------
>>> from bondgraph.elements import Se, R, One
>>> bg = Graph("rc")
>>> s, j, r = bg.add(Se("V", 1.0)), bg.add(One("j")), bg.add(R("R1", 10.0))
>>> bg.connect(s, j), bg.connect(j, r)
(Bond(1, 'V' -> 'j'), Bond(2, 'j' -> 'R1'))
>>> bg.validate()
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

from bondgraph.elements import Element, IField, Junction, One, Sensor, TwoPort
from bondgraph.errors import ModelError

__all__ = ["Bond", "Graph"]


@dataclass(frozen=True)
class Bond:
    """A power bond: power flows from ``tail`` to ``head``; numbered from 1 per graph.

    Examples
    --------
    >>> Bond(1, "U", "je")
    Bond(1, 'U' -> 'je')
    """

    index: int
    tail: str
    head: str

    def other(self, name: str) -> str:
        """The element at the other end of the bond from ``name``."""
        return self.head if name == self.tail else self.tail

    def __repr__(self) -> str:
        return f"Bond({self.index}, {self.tail!r} -> {self.head!r})"


class Graph:
    """A named set of bond-graph elements joined by power bonds.

    Parameters
    ----------
    name : str
        The model's name (used in generated code and reports).

    Examples
    --------
    >>> from bondgraph.elements import MSe, One, R
    >>> bg = Graph("demo")
    >>> u = bg.add(MSe("U"))
    >>> bg["U"] is u
    True
    """

    def __init__(self, name: str) -> None:
        if not isinstance(name, str) or not name:
            raise ModelError(f"a {type(self).__name__} needs a non-empty name")
        self.name = name
        self._elements: dict[str, Element] = {}
        self._bonds: list[Bond] = []
        self._by_element: dict[str, list[Bond]] = {}

    # -- building ------------------------------------------------------------------------------

    def add(self, element: Element) -> Element:
        """Add an element and return it; its name must be new in this graph."""
        if not isinstance(element, Element):
            raise ModelError(f"{self.name}: can only add bond-graph elements, got {element!r}")
        if element.name in self._elements:
            raise ModelError(f"{self.name}: duplicate element name {element.name!r}")
        self._elements[element.name] = element
        return element

    def _resolve(self, item: Element | str) -> str:
        name = item.name if isinstance(item, Element) else item
        if not isinstance(name, str) or name not in self._elements:
            raise ModelError(f"{self.name}: unknown element {name!r}")
        if isinstance(item, Element) and self._elements[name] != item:
            raise ModelError(
                f"{self.name}: element {name!r} given is not the one in the graph "
                f"({item!r} vs {self._elements[name]!r})"
            )
        return name

    def connect(self, a: Element | str, b: Element | str) -> Bond:
        """Join ``a`` to ``b`` by a bond along which power flows from ``a`` to ``b``."""
        tail, head = self._resolve(a), self._resolve(b)
        if tail == head:
            raise ModelError(f"{self.name}: a bond from {tail!r} to itself")
        bond = Bond(len(self._bonds) + 1, tail, head)
        self._bonds.append(bond)
        self._by_element.setdefault(tail, []).append(bond)
        self._by_element.setdefault(head, []).append(bond)
        return bond

    def include(self, other: Graph, suffix: str = "", prefix: str = "") -> dict[str, Element]:
        """Copy a sub-model into this graph with renamed elements, parameters and signals.

        Every name ``x`` of ``other`` (elements, law parameters, signals) becomes
        ``prefix + x + suffix``; the copies are returned by their *original* names so that
        the caller can connect them.

        Examples
        --------
        >>> from bondgraph.elements import One, R
        >>> sub = Graph("joint"); j = sub.add(One("j")); r = sub.add(R("Ra", 1.0))
        >>> _ = sub.connect(j, r)
        >>> big = Graph("two"); parts = big.include(sub, suffix="1")
        >>> parts["Ra"].name, big.bonds
        ('Ra1', [Bond(1, 'j1' -> 'Ra1')])
        """
        if not suffix and not prefix:
            raise ModelError(f"{self.name}: include {other.name!r} with a suffix or a prefix")
        names: dict[str, str] = {}
        for el in other._elements.values():
            names[el.name] = prefix + el.name + suffix
            for sym in el.parameters:
                names.setdefault(sym.name, prefix + sym.name + suffix)
        clashes = [names[n] for n in other._elements if names[n] in self._elements]
        if clashes:
            raise ModelError(f"{self.name}: duplicate element name {clashes[0]!r}")
        out = {}
        for el in other._elements.values():
            out[el.name] = self.add(el.renamed(names))
        for bond in other._bonds:
            self.connect(names[bond.tail], names[bond.head])
        return out

    # -- lookup --------------------------------------------------------------------------------

    def __getitem__(self, name: str) -> Element:
        try:
            return self._elements[name]
        except KeyError:
            raise ModelError(f"{self.name}: unknown element {name!r}") from None

    def __contains__(self, name: object) -> bool:
        return name in self._elements

    def __iter__(self) -> Iterator[Element]:
        return iter(self._elements.values())

    def __len__(self) -> int:
        return len(self._elements)

    @property
    def elements(self) -> dict[str, Element]:
        """The elements by name, in the order they were added."""
        return dict(self._elements)

    @property
    def bonds(self) -> list[Bond]:
        """The bonds in the order they were made."""
        return list(self._bonds)

    def bonds_of(self, name: str) -> list[Bond]:
        """The bonds touching element ``name``, in bond order."""
        self._resolve(name)
        return list(self._by_element.get(name, ()))

    def of_type(self, *types: type) -> list[Element]:
        """The elements that are instances of ``types``, in order."""
        return [e for e in self._elements.values() if isinstance(e, types)]

    # -- validation ----------------------------------------------------------------------------

    def validate(self) -> None:
        """Check the structure; raise :class:`ModelError` naming the element or bond at fault.

        Checks: every element has the right number of bonds (open ports, one-ports with
        two bonds, two-ports with one bond in and one out, junctions with at least two
        bonds), and every sensor sits on a junction of the right kind.
        """
        if not self._elements:
            raise ModelError(f"{self.name}: the graph has no elements")
        self._check_parameter_names()
        for el in self._elements.values():
            bonds = self.bonds_of(el.name)
            n = len(bonds)
            if isinstance(el, Junction):
                if n < 2:
                    raise ModelError(
                        f"{self.name}: {el.kind}-junction {el.name!r} has {n} bond(s); "
                        "a junction needs at least two"
                    )
            elif isinstance(el, TwoPort):
                ins = [b for b in bonds if b.head == el.name]
                outs = [b for b in bonds if b.tail == el.name]
                if len(ins) != 1 or len(outs) != 1:
                    raise ModelError(
                        f"{self.name}: {el.kind} {el.name!r} needs one bond in (port 1) and one "
                        f"out (port 2); it has {len(ins)} in and {len(outs)} out"
                    )
            elif isinstance(el, IField):
                n_c = len(el.coordinates)
                if n != n_c or any(b.head != el.name for b in bonds):
                    raise ModelError(
                        f"{self.name}: IField {el.name!r} needs {n_c} bond(s) into it, one per "
                        f"coordinate {el.coordinates}; it has {n} "
                        f"({sum(b.head == el.name for b in bonds)} in)"
                    )
                for b, c in zip(bonds, el.coordinates, strict=True):
                    if not isinstance(self._elements[b.tail], One):
                        raise ModelError(
                            f"{self.name}: port {c!r} of IField {el.name!r} must come from a "
                            f"1-junction (its displacement is {c}), not from {b.tail!r}"
                        )
            elif el.n_ports == 1:
                if n == 0:
                    raise ModelError(f"{self.name}: {el.kind} {el.name!r} has an open port")
                if n > 1:
                    raise ModelError(
                        f"{self.name}: one-port {el.kind} {el.name!r} has {n} bonds "
                        f"({', '.join(str(b.index) for b in bonds)}); it takes one"
                    )
            if isinstance(el, Sensor):
                other = self._elements[bonds[0].other(el.name)]
                want = "1" if el.kind == "Df" else "0"
                if not isinstance(other, Junction):
                    raise ModelError(
                        f"{self.name}: sensor {el.name!r} must sit on a junction, "
                        f"not on {other.kind} {other.name!r}"
                    )
                if other.kind != want:
                    raise ModelError(
                        f"{self.name}: {el.kind} sensor {el.name!r} must sit on a {want}-junction "
                        f"(it measures the common {'flow' if want == '1' else 'effort'}); "
                        f"{other.name!r} is a {other.kind}-junction"
                    )

    def _check_parameter_names(self) -> None:
        """A parameter symbol must mean one thing: one value, and not another element's name."""
        owner: dict[str, tuple[str, object]] = {}
        for el in self._elements.values():
            for sym, value in el.parameters.items():
                name = sym.name
                if name in self._elements and name != el.name:
                    raise ModelError(
                        f"{self.name}: parameter {name!r} of {el.kind} {el.name!r} has the name "
                        f"of element {name!r}: rename one of them"
                    )
                if name in owner and owner[name][1] != value:
                    raise ModelError(
                        f"{self.name}: parameter {name!r} is given {owner[name][1]!r} by "
                        f"{owner[name][0]!r} and {value!r} by {el.name!r}: one symbol, one value"
                    )
                owner.setdefault(name, (el.name, value))

    def parameters(self) -> dict:
        """Every parameter symbol of the graph with its value (None when symbolic)."""
        out = {}
        for el in self._elements.values():
            out.update(el.parameters)
        return out

    def __repr__(self) -> str:
        return (
            f"{type(self).__name__}({self.name!r}: {len(self._elements)} elements, "
            f"{len(self._bonds)} bonds)"
        )

    def summary(self) -> str:
        """A text listing of elements and bonds."""
        lines = [repr(self)]
        lines += [f"  {el!r}" for el in self._elements.values()]
        lines += [f"  {b!r}" for b in self._bonds]
        return "\n".join(lines)
