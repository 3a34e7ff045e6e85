"""The bank of ARRs a diagnostic bond graph admits: one per minimal overdetermined set.

:func:`bondgraph.arr.derive_arrs` gives one ARR per redundant equation of one causal
reading.  The bank gives every ARR the graph admits.  The graph's equations in diagnostic
(derivative) causality, those of :func:`bondgraph.causality.build_equations` (junction
balances and common variables, constitutive laws, TF/GY relations, sensor relations),
are read as a bipartite structure: each equation, the unknown variables it holds (bond
efforts and flows, junction variables) and the faults it carries (the parameters of its
element that it holds, the sensor of a measurement, the known source it imposes).  Its
minimal structurally overdetermined (MSO) sets are enumerated by the algorithm of
Krysander, Aslund and Nyberg (2008): from the overdetermined part ``M+`` of the
Dulmage-Mendelsohn decomposition, remove one equivalence class of equations at a time
(the equations that leave together), lumping each class into one equation, until the
redundancy is one; each MSO is found once.  Disconnected parts are enumerated apart, so
that independent sub-systems cost the sum of their parts.

Each MSO gives one residual: one equation is kept as the residual and the others are
solved for the unknowns along the fine Dulmage-Mendelsohn blocks of a complete matching
(an algebraic loop is solved as a whole).  Every equation of the MSO is tried as the
residual; the kept one needs no integration (every storage in derivative causality, a law
solved only the ways it can be) and has the lowest derivative order, a junction balance
first at equal order.  An MSO that needs an integration (a storage whose state must be
integrated, a differential loop) is kept in :attr:`ARRBank.unrealised` with its causality
``"integral"``.  The residual of a realised MSO gets its BG-LFT threshold from
:func:`bondgraph.bounds.robust_arr`, as :meth:`BondGraph.arrs` does, so that every bank
entry is an :class:`~bondgraph.relation.ARR` and any chosen set is an
:class:`~bondgraph.arr.ARRSet` (evaluation, signature, code generation).

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> bank = dc_motor_joint().arr_bank()
>>> len(bank), [e.default for e in bank]
(4, ['ARR1', 'ARR2', None, None])
>>> bank.select(rule="isolability").names  # B3, B4: each without one sensor
('B1', 'B2', 'B3', 'B4')
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import networkx as nx
import numpy as np
import sympy as sp

from bondgraph.arr import ARRSet
from bondgraph.bounds import robust_arr
from bondgraph.causality import Equation, build_equations
from bondgraph.elements import Junction, Sensor, Source, t
from bondgraph.errors import DerivationError, UnknownNameError
from bondgraph.graph import Graph
from bondgraph.relation import ARR
from bondgraph.signature import FaultSignatureMatrix
from bondgraph.symbols import graph_namer, positive_parameters, signal_atoms

__all__ = [
    "RULES",
    "ARRBank",
    "BankEntry",
    "StructuralModel",
    "arr_bank",
    "find_msos",
    "overdetermined_part",
    "structural_model",
]

#: The selection rules of :meth:`ARRBank.select`.
RULES = ("isolability", "lowest_order")


# --------------------------------------------------------------------------- structure


@dataclass(frozen=True)
class StructuralModel:
    """The equations of a diagnostic bond graph as a bipartite structure with faults.

    Attributes
    ----------
    graph : Graph
    equations : tuple of Equation
        :func:`bondgraph.causality.build_equations` in derivative causality.
    variables : tuple of frozenset of str
        The unknowns of each equation (measured signals and inputs are known).
    faults : tuple of frozenset of str
        The fault candidates each equation carries (the names of
        :class:`~bondgraph.signature.FaultSignatureMatrix`).
    all_faults : tuple of str
        Every fault candidate of the graph, in the signature's order.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> sm = structural_model(dc_motor_joint())
    >>> sm.redundancy, sorted(sm.faults[sm.index("Ra", "law")])
    (2, ['Ra'])
    """

    graph: Graph
    equations: tuple[Equation, ...]
    variables: tuple[frozenset[str], ...]
    faults: tuple[frozenset[str], ...]
    all_faults: tuple[str, ...]

    def __len__(self) -> int:
        return len(self.equations)

    def index(self, owner: str, role: str) -> int:
        """The position of the first equation of ``owner`` with ``role``."""
        for k, eq in enumerate(self.equations):
            if eq.owner == owner and eq.role == role:
                return k
        raise UnknownNameError(f"{self.graph.name}: no {role} equation of {owner!r}")

    @property
    def redundancy(self) -> int:
        """Structural redundancy of the whole model: equations minus matched variables."""
        plus = overdetermined_part(dict(enumerate(self.variables)))
        sub = {k: self.variables[k] for k in plus}
        return len(plus) - len(frozenset().union(*sub.values())) if sub else 0

    def fault_equations(self, fault: str) -> frozenset[int]:
        """The equations that carry ``fault``."""
        return frozenset(k for k, fs in enumerate(self.faults) if fault in fs)


def _placeholders(variables: Iterable[str]) -> dict[str, sp.Expr]:
    return {v: sp.Function(f"_x{k}")(t) for k, v in enumerate(sorted(variables))}


def structural_model(bg: Graph) -> StructuralModel:
    """The bipartite structure of ``bg``'s diagnostic equations, with their faults.

    Parameters
    ----------
    bg : Graph

    Returns
    -------
    StructuralModel

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> sm = structural_model(dc_motor_joint())
    >>> sorted(sm.faults[sm.index("i", "sensor")])
    ['i']
    """
    eqs, _ = build_equations(bg, "derivative")
    params = {s.name for s in bg.parameters()}
    variables, faults = [], []
    for eq in eqs:
        el = bg[eq.owner]
        variables.append(frozenset(eq.variables))
        if isinstance(el, Sensor):
            fs = {el.name} if eq.role in ("sensor", "sensor-derivative") else set()
        elif isinstance(el, Source):
            fs = {el.name}
        else:
            r = eq.residual(_placeholders(eq.variables))
            own = {s.name for s in el.parameters}
            fs = {s.name for s in r.free_symbols} & own & params
        faults.append(frozenset(fs))
    names: list[str] = []
    for el in bg:
        if isinstance(el, Sensor) or (isinstance(el, Source) and el.known):
            names.append(el.name)
        elif not isinstance(el, Source):
            names.extend(s.name for s in el.parameters)
    return StructuralModel(bg, tuple(eqs), tuple(variables), tuple(faults), tuple(names))


# --------------------------------------------------------------------------- MSO sets


def _matching(struct: Mapping[Any, frozenset[str]]) -> dict[str, Any]:
    """A maximum matching variable -> equation (augmenting paths, Kuhn)."""
    match: dict[str, Any] = {}
    for e in struct:
        seen: set[str] = set()
        stack = [(e, iter(struct[e]))]
        path: list[tuple[Any, str]] = []
        while stack:
            eq, it = stack[-1]
            for v in it:
                if v in seen:
                    continue
                seen.add(v)
                if v not in match:
                    for pe, pv in [*path, (eq, v)]:
                        match[pv] = pe
                    stack = []
                    break
                path.append((eq, v))
                nxt = match[v]
                stack.append((nxt, iter(struct[nxt])))
                break
            else:
                stack.pop()
                if path:
                    path.pop()
    return match


def overdetermined_part(struct: Mapping[Any, frozenset[str]]) -> set[Any]:
    """``M+``: the equations reachable from an unmatched one by alternating paths.

    Parameters
    ----------
    struct : mapping of equation to its set of unknowns

    Returns
    -------
    set
        The structurally overdetermined part of the Dulmage-Mendelsohn decomposition.

    Examples
    --------
    >>> sorted(overdetermined_part({1: {"x"}, 2: {"x", "y"}, 3: {"y"}}))
    [1, 2, 3]
    >>> sorted(overdetermined_part({1: {"x"}, 2: {"x"}, 3: {"x", "y"}}))
    [1, 2]
    """
    match = _matching(struct)
    matched = set(match.values())
    stack = [e for e in struct if e not in matched]
    seen = set(stack)
    while stack:
        e = stack.pop()
        for v in struct[e]:
            nxt = match.get(v)
            if nxt is not None and nxt not in seen:
                seen.add(nxt)
                stack.append(nxt)
    return seen


def _components(struct: Mapping[Any, frozenset[str]]) -> list[set[Any]]:
    g = nx.Graph()
    for e, vs in struct.items():
        g.add_node(("e", e))
        for v in vs:
            g.add_edge(("e", e), ("v", v))
    return [{n[1] for n in c if n[0] == "e"} for c in nx.connected_components(g)]


def find_msos(
    struct: Mapping[Any, Iterable[str]], limit: int | None = None
) -> list[frozenset[Any]]:
    """Every minimal structurally overdetermined subset of a structure.

    Krysander, Aslund and Nyberg's algorithm with lumping: each MSO once, the
    disconnected parts of ``M+`` apart.

    Parameters
    ----------
    struct : mapping of equation to its unknowns
    limit : int, optional
        Give up past this many sets (:class:`~bondgraph.errors.DerivationError`).

    Returns
    -------
    list of frozenset
        The MSO sets, as sets of the mapping's keys.

    Examples
    --------
    >>> sorted(sorted(m) for m in find_msos({1: {"x"}, 2: {"x"}, 3: {"x"}}))
    [[1, 2], [1, 3], [2, 3]]
    """
    full = {e: frozenset(vs) for e, vs in struct.items()}
    plus = overdetermined_part(full)
    out: list[frozenset[Any]] = []
    for comp in _components({e: full[e] for e in plus}):
        lumped = {frozenset([e]): full[e] for e in comp}
        try:
            _find(lumped, set(lumped), out, limit)
        except _TooManyError:
            raise DerivationError(
                f"more than {limit} MSO sets (a part of {len(comp)} equations)"
            ) from None
    return out


class _TooManyError(Exception):
    """More MSO sets than the enumeration's limit."""


def _find(
    model: dict[frozenset, frozenset[str]],
    allowed: set[frozenset],
    out: list,
    limit: int | None = None,
) -> None:
    if limit is not None and len(out) > limit:
        raise _TooManyError
    nvars = len(frozenset().union(*model.values()))
    if len(model) - nvars == 1:
        out.append(frozenset().union(*model))
        return
    # equivalence classes: the equations that leave M+ together with each one
    classes: list[set[frozenset]] = []
    placed: set[frozenset] = set()
    keys = list(model)
    for e in keys:
        if e in placed:
            continue
        rest = overdetermined_part({k: model[k] for k in keys if k != e})
        cls = set(keys) - rest
        placed |= cls
        classes.append(cls)
    # lump each class into one equation over the variables it shares with the rest
    lumped: dict[frozenset, frozenset[str]] = {}
    lumped_allowed: set[frozenset] = set()
    for cls in classes:
        key = frozenset().union(*cls)
        inner = frozenset().union(*(model[k] for k in cls))
        outer = frozenset().union(*(model[k] for k in keys if k not in cls))
        lumped[key] = inner & outer
        if cls <= allowed:
            lumped_allowed.add(key)
    tried: set[frozenset] = set()
    for key in list(lumped):
        if key not in lumped_allowed:
            continue
        child = {k: v for k, v in lumped.items() if k != key}
        _find(child, lumped_allowed - tried - {key}, out, limit)
        tried.add(key)



# --------------------------------------------------------------------------- residuals


class _UnrealisableError(Exception):
    """The kept equations cannot be solved without an integration (or an inverse)."""


def _solve_mso(sm: StructuralModel, rest: Sequence[int]) -> tuple[dict[str, sp.Expr], list[str]]:
    """Solve the just-determined equations ``rest`` for their unknowns, block by block.

    Returns the values and the storages used in derivative causality; raises
    :class:`_UnrealisableError` naming the element that needs an integration or an inverse.
    """
    struct = {k: sm.variables[k] for k in rest}
    match = _matching(struct)
    if len(match) != len(rest):
        raise _UnrealisableError("the kept equations are not just determined")
    solves = {e: v for v, e in match.items()}
    g = nx.DiGraph()
    g.add_nodes_from(rest)
    for e in rest:
        for v in struct[e]:
            if v != solves[e]:
                g.add_edge(match[v], e)
    cond = nx.condensation(g)
    values: dict[str, sp.Expr] = {}
    storages: list[str] = []
    for comp in nx.topological_sort(cond):
        members = sorted(cond.nodes[comp]["members"])
        if len(members) == 1:
            (e,) = members
            eq, v = sm.equations[e], solves[e]
            if v not in eq.solvers:
                what = "integration" if eq.role == "storage" else "inverse"
                raise _UnrealisableError(f"{eq.owner} ({eq.role}) would need an {what}")
            try:
                values[v] = eq.solvers[v](values)
            except (ArithmeticError, ValueError, TypeError, DerivationError) as exc:
                raise _UnrealisableError(f"{eq.owner}: {exc}") from None
            if eq.role == "storage":
                storages.append(eq.owner)
            continue
        unknowns = [solves[e] for e in members]
        ph = {v: sp.Function(f"_loop{i}")(t) for i, v in enumerate(unknowns)}
        res = [sm.equations[e].residual({**values, **ph}) for e in members]
        if any(r.has(sp.Derivative(f, t)) for r in res for f in ph.values()):
            owners = ", ".join(sorted({sm.equations[e].owner for e in members}))
            raise _UnrealisableError(f"the loop through {owners} is differential (an integration)")
        syms = [sp.Dummy(f"u{i}") for i in range(len(unknowns))]
        rep = {ph[v]: s for v, s in zip(unknowns, syms, strict=True)}
        try:
            A, b = sp.linear_eq_to_matrix([r.xreplace(rep) for r in res], syms)
            if A.det() == 0:
                raise ValueError("singular")
        except ValueError:  # NonlinearError is one, and "singular"
            owners = ", ".join(sorted({sm.equations[e].owner for e in members}))
            msg = f"the loop through {owners} is nonlinear or singular"
            raise _UnrealisableError(msg) from None
        sol = A.LUsolve(b)
        for v, x in zip(unknowns, sol, strict=True):
            values[v] = x
        storages.extend(sm.equations[e].owner for e in members if sm.equations[e].role == "storage")
    return values, storages


def _order(r: sp.Expr) -> int:
    return max((k for _, k in signal_atoms(r)), default=0)


def _preference(sm: StructuralModel, k: int) -> int:
    """Which kept equation reads best as the ARR: a junction balance, then the rest."""
    eq = sm.equations[k]
    el = sm.graph[eq.owner]
    if isinstance(el, Junction) and eq.role == "balance":
        return 0
    return 1 if eq.role in ("storage", "law") else 2


#: Above this many equations an MSO set's residual is kept on a junction balance only.
_LARGE = 20


def _realise(sm: StructuralModel, mso: frozenset[int]):
    """The best residual of one MSO: (r, kept equation, storages) or the reason it fails."""
    best = None
    reason = ""
    order = sorted(mso, key=lambda k: (_preference(sm, k), k))
    if len(mso) > _LARGE:  # a large set: the junction balances only, as bg.arrs() keeps
        order = [k for k in order if _preference(sm, k) == 0] or order
    for k in order:
        eq = sm.equations[k]
        if eq.role in ("common", "no-power") and len(mso) > 2:
            continue  # an identity of the junction: the same relation as its neighbours'

        try:
            values, storages = _solve_mso(sm, [e for e in mso if e != k])
        except _UnrealisableError as exc:
            reason = str(exc)
            continue
        r = eq.residual(values)
        if r == 0 or not signal_atoms(r):
            reason = f"the residual on {eq.owner} vanishes"
            continue
        key = (_order(r), _preference(sm, k), sp.count_ops(r))
        if best is None or key < best[0]:
            best = (key, r, k, storages)
    if best is None:
        return None, reason
    return best[1:], ""


# --------------------------------------------------------------------------- the bank


@dataclass(eq=False)
class BankEntry:
    """One MSO set of the bank and the ARR it gives.

    Attributes
    ----------
    name : str
        ``B1``, ``B2``, ... (realised entries first, by derivative order and size).
    equations : frozenset of int
        The MSO, as positions in :attr:`ARRBank.structure` (empty for an ARR taken from
        the default set where the enumeration was cut).
    elements : tuple of str
        The elements whose equations it holds (its structural support).
    causality : str
        ``"algebraic"`` (no storage, no derivative), ``"derivative"`` (storages in
        derivative causality: derivatives of measured signals) or ``"integral"`` (some
        storage must integrate: not realised as an ARR here).
    order : int
        The highest derivative order of a measured signal in the residual (-1 if not
        realised).
    junction : str
        The element whose equation is kept as the residual ("" if not realised).
    residual : sympy.Expr or None
        The nominal residual.
    default : str or None
        The name of the ARR of :meth:`BondGraph.arrs` it equals (up to a factor).
    reason : str
        Why an ``"integral"`` entry has no ARR.
    faults : tuple of str
        The faults the residual is sensitive to (the signature's rules).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> e = dc_motor_joint().arr_bank()["B1"]
    >>> e.causality, e.order, e.default, e.junction
    ('derivative', 1, 'ARR1', 'je')
    """

    name: str
    equations: frozenset[int]
    elements: tuple[str, ...]
    causality: str
    order: int
    junction: str = ""
    residual: sp.Expr | None = None
    default: str | None = None
    reason: str = ""
    faults: tuple[str, ...] = ()
    _build: Any = field(default=None, repr=False)

    @property
    def realised(self) -> bool:
        """True when the entry has a residual (the derivative-free filter evaluates it)."""
        return self.residual is not None

    @cached_property
    def arr(self) -> ARR | None:
        """The relation with its BG-LFT threshold (bounded on first use)."""
        return None if self._build is None else self._build(self)


@dataclass(frozen=True)
class _Row:
    """A raw residual with what the signature reads of an ARR (residual, support, signals)."""

    residual: sp.Expr | None
    support: tuple[str, ...]

    @property
    def signals(self) -> tuple[str, ...]:
        return _signals(self.residual)


class _Rows:
    """The few attributes :meth:`FaultSignatureMatrix.from_arrs` reads, for raw residuals."""

    def __init__(self, graph: Graph, rows: Sequence[tuple[str, sp.Expr, tuple[str, ...]]]):
        self.graph = graph
        self.names = tuple(n for n, _, _ in rows)
        self._rows = [_Row(r, sup) for _, r, sup in rows]

    def __iter__(self):
        return iter(self._rows)


def _signals(residual: sp.Expr | None) -> tuple[str, ...]:
    """The measured signals and inputs a raw residual reads (as :attr:`ARR.signals`)."""
    return () if residual is None else tuple(sorted({n for n, _ in signal_atoms(residual)}))


def _signature(bg: Graph, rows) -> FaultSignatureMatrix:
    return FaultSignatureMatrix.from_arrs(_Rows(bg, rows))


def _same_relation(a: sp.Expr, b: sp.Expr, seed: int = 0) -> bool:
    """True when ``a = c(theta) b``, a factor of parameters only (checked at random points)."""
    if set(signal_atoms(a)) != set(signal_atoms(b)):
        return False
    atoms = signal_atoms(a)
    order = sorted(atoms.values(), key=lambda x: not isinstance(x, sp.Derivative))
    syms = sorted((a.free_symbols | b.free_symbols) - {t}, key=str)
    rng = np.random.default_rng(seed)
    for _ in range(2):
        rep = {s: sp.Float(rng.uniform(0.5, 2.0)) for s in syms}
        pa, pb = a.xreplace(rep), b.xreplace(rep)
        ratios = []
        for _ in range(3):
            va, vb = pa, pb
            for x in order:
                val = sp.Float(rng.uniform(-2.0, 2.0))
                va, vb = va.xreplace({x: val}), vb.xreplace({x: val})
            try:
                fa, fb = complex(va), complex(vb)
            except TypeError:
                return False
            if abs(fb) < 1e-12:
                if abs(fa) > 1e-12:
                    return False
                continue
            ratios.append(fa / fb)
        if not ratios or any(abs(r - ratios[0]) > 1e-9 * abs(ratios[0]) for r in ratios):
            return False
    return True


@dataclass
class ARRBank(Sequence):
    """Every ARR a diagnostic bond graph admits, one per MSO set; select sets from it.

    Attributes
    ----------
    graph : Graph
    structure : StructuralModel
    entries : list of BankEntry
        Realised entries first (``B1``...), then the ``"integral"`` ones.
    cut : tuple of str
        Coupling elements whose equations were left out of the enumeration because a
        part had more MSO sets than ``limit`` (the default ARRs through them are added).
    defaults : ARRSet
        ``bg.arrs()``, the default set.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> bank = dc_motor_joint().arr_bank()
    >>> [e.name for e in bank if e.default]
    ['B1', 'B2']
    """

    graph: Graph
    structure: StructuralModel
    entries: list[BankEntry]
    cut: tuple[str, ...]
    defaults: ARRSet = field(repr=False)

    def __getitem__(self, key):
        if isinstance(key, str):
            for e in self.entries:
                if e.name == key:
                    return e
            raise UnknownNameError(
                f"{self.graph.name}: no bank entry {key!r} (have {', '.join(self.names)})"
            )
        return self.entries[key]

    def __len__(self) -> int:
        return len(self.entries)

    def __iter__(self) -> Iterator[BankEntry]:
        return iter(self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(e.name for e in self.entries)

    @property
    def realised(self) -> list[BankEntry]:
        """The entries with an ARR."""
        return [e for e in self.entries if e.realised]

    @property
    def unrealised(self) -> list[BankEntry]:
        """The MSO sets that need an integration (no ARR in derivative causality)."""
        return [e for e in self.entries if not e.realised]

    @cached_property
    def signature(self) -> FaultSignatureMatrix:
        """The fault signature of the realised entries (no threshold needed)."""
        return self.signature_of(self.realised)

    @cached_property
    def arrset(self) -> ARRSet:
        """Every realised entry as one :class:`~bondgraph.arr.ARRSet`."""
        return self.select([e.name for e in self.realised])

    def select(
        self,
        names: Sequence[str] | None = None,
        *,
        rule: str | None = None,
        faults: Sequence[str] | None = None,
    ) -> ARRSet:
        """An ARR set chosen from the bank, by name or by a rule.

        Parameters
        ----------
        names : sequence of str, optional
            Bank entries (``B3``) or default ARR names (``ARR2``).
        rule : {"isolability", "lowest_order"}, optional
            ``"isolability"``: the fewest ARRs that keep every detection and every
            isolation the whole bank gives (exact, a minimum hitting set solved as an
            integer program), ties broken by the lowest sum of derivative orders.
            ``"lowest_order"``: the same isolability with the lowest highest derivative
            order first, then the fewest ARRs.
        faults : sequence of str, optional
            The faults whose detection and isolation count (all by default).

        Returns
        -------
        ARRSet
            ARRs named after their bank entries.

        Raises
        ------
        UnknownNameError
            An unknown entry, ARR or fault name (listing the known ones).
        DerivationError
            Neither or both of ``names`` and ``rule``, an unknown rule, or an entry
            without an ARR.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> dc_motor_joint().arr_bank().select(["ARR1", "B3"]).names
        ('B1', 'B3')
        """
        return _arrset(self, self.choose(names, rule=rule, faults=faults))

    def choose(
        self,
        names: Sequence[str] | None = None,
        *,
        rule: str | None = None,
        faults: Sequence[str] | None = None,
    ) -> list[BankEntry]:
        """The entries :meth:`select` takes, without bounding their thresholds.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> [e.name for e in dc_motor_joint().arr_bank().choose(rule="lowest_order")]
        ['B1', 'B2', 'B3', 'B4']
        """
        if (names is None) == (rule is None):
            raise DerivationError(f"{self.graph.name}: give either names or a rule to select")
        if rule is not None:
            return self._by_rule(rule, faults)
        chosen = []
        for n in names:
            by_default = [e for e in self.entries if e.default == n]
            e = by_default[0] if by_default else self[n]
            if not e.realised:
                raise DerivationError(
                    f"{self.graph.name}: bank entry {e.name} has no ARR ({e.reason})"
                )
            chosen.append(e)
        return chosen

    def signature_of(self, entries: Sequence[BankEntry | str]) -> FaultSignatureMatrix:
        """The fault signature of some realised entries (no threshold needed)."""
        picked = [self[e] if isinstance(e, str) else e for e in entries]
        return _signature(self.graph, [(e.name, e.residual, e.elements) for e in picked])

    def _by_rule(self, rule: str, faults: Sequence[str] | None) -> list[BankEntry]:
        if rule not in RULES:
            raise DerivationError(
                f"{self.graph.name}: unknown selection rule {rule!r} (use one of {RULES})"
            )
        pool = self.realised
        names = self.structure.all_faults
        if faults is not None:
            for f in faults:
                if f not in names:
                    raise UnknownNameError(
                        f"{self.graph.name}: no fault candidate {f!r} (have {', '.join(names)})"
                    )
            names = tuple(faults)
        needs = _requirements(pool, names)
        if rule == "isolability":
            return _hitting_set(pool, needs, [1000 + e.order for e in pool])
        for cap in sorted({e.order for e in pool}):
            sub = [e for e in pool if e.order <= cap]
            names_in = {e.name for e in sub}
            cut = [need & names_in for need in needs]
            if all(cut):
                return _hitting_set(sub, cut, [1000 + e.order for e in sub])
        return list(pool)  # pragma: no cover - the whole pool always meets its needs

    def __str__(self) -> str:
        lines = [f"ARR bank of {self.graph.name}: {len(self.realised)} ARR(s)"]
        if self.unrealised:
            lines[0] += f", {len(self.unrealised)} MSO set(s) needing an integration"
        if self.cut:
            lines.append("  enumeration cut at: " + ", ".join(self.cut))
        for e in self.entries:
            tag = f" = {e.default}" if e.default else ""
            if e.realised:
                lines.append(
                    f"  {e.name}{tag} (on {e.junction}, {e.causality}, order {e.order}): "
                    f"r = {e.residual}"
                )
            else:
                lines.append(f"  {e.name} ({e.causality}): {e.reason}")
        return "\n".join(lines)

    __repr__ = __str__


def _requirements(pool: Sequence[BankEntry], faults: Sequence[str]) -> list[frozenset[str]]:
    """For each detection and each ordered isolation the pool gives, the entries giving it."""
    sens = {e.name: set(e.faults) for e in pool}
    needs: list[frozenset[str]] = []
    for f in faults:
        hit = frozenset(n for n, s in sens.items() if f in s)
        if hit:
            needs.append(hit)
        for g in faults:
            if g == f:
                continue
            tell = frozenset(n for n, s in sens.items() if f in s and g not in s)
            if tell:
                needs.append(tell)
    return sorted(set(needs), key=sorted)


def _hitting_set(
    pool: Sequence[BankEntry], needs: Sequence[frozenset[str]], cost: Sequence[float]
) -> list[BankEntry]:
    """The cheapest subset of ``pool`` meeting every need (an exact 0/1 program)."""
    from scipy.optimize import Bounds, LinearConstraint, milp

    if not needs:
        return []
    index = {e.name: k for k, e in enumerate(pool)}
    A = np.zeros((len(needs), len(pool)))
    for i, need in enumerate(needs):
        for n in need:
            A[i, index[n]] = 1.0
    res = milp(
        c=np.asarray(cost, dtype=float),
        constraints=LinearConstraint(A, lb=np.ones(len(needs)), ub=np.inf),
        integrality=np.ones(len(pool)),
        bounds=Bounds(0, 1),
    )
    if not res.success:  # pragma: no cover - every need has a member
        raise DerivationError(f"no selection meets the requirements: {res.message}")
    return [e for e, x in zip(pool, res.x, strict=True) if x > 0.5]


def _arrset(bank: ARRBank, chosen: Sequence[BankEntry]) -> ARRSet:
    bg = bank.graph
    arrs = [e.arr for e in chosen]
    monitored = set().union(*(set(a.support) for a in arrs)) if arrs else set()
    unmonitored = tuple(el.name for el in bg if el.name not in monitored)
    read = {n for a in arrs for n in a.signals}
    non_redundant = tuple(s.name for s in bg.of_type(Sensor) if s.name not in read)
    out = ARRSet(bg.name, arrs, unmonitored, non_redundant, bank.defaults.causality, bg)
    for i, a in enumerate(out.arrs):
        out.arrs[i] = dataclasses.replace(a, sensitive_to=out.signature.sensitive_to(a.name))
    return out


def _distances(struct: Mapping[int, frozenset[str]], start: set[int]) -> dict[int, int]:
    """Breadth-first distance of each equation from ``start`` through shared unknowns."""
    by_var: dict[str, list[int]] = {}
    for k, vs in struct.items():
        for v in vs:
            by_var.setdefault(v, []).append(k)
    dist = {k: 0 for k in start}
    queue = deque(dist)
    while queue:
        e = queue.popleft()
        for v in struct[e]:
            for n in by_var[v]:
                if n not in dist:
                    dist[n] = dist[e] + 1
                    queue.append(n)
    return dist


def _one_mso(struct: Mapping[int, frozenset[str]], keep: frozenset[int]) -> frozenset[int] | None:
    """An MSO subset of ``M+`` of ``struct`` that holds an equation of ``keep``.

    Every equation of a PSO set lies in one of its MSO subsets, so removing, one at a
    time, each equation whose removal leaves an equation of ``keep`` in ``M+`` ends on an
    MSO set; the farthest equations from ``keep`` go first, which leaves a set close
    around it.
    """
    cur = overdetermined_part(struct)
    if not cur & keep:
        return None
    dist = _distances({k: struct[k] for k in cur}, set(cur & keep))
    for e in sorted(cur, key=lambda k: (-dist.get(k, len(struct)), k)):
        if e not in cur or (e in keep and len(cur & keep) == 1):
            continue
        rest = overdetermined_part({k: struct[k] for k in cur if k != e})
        if rest & keep:
            cur = rest
    return frozenset(cur)


def _isolating_msos(
    sm: StructuralModel, covered: Sequence[set[str]]
) -> list[frozenset[int]]:
    """MSO sets for the isolations the structure allows and ``covered`` misses.

    For each ordered pair (f, g) that no fault set of ``covered`` tells apart (f in it, g
    not) but the structure does, one MSO set of the model without g's equations that
    holds an equation of f (:func:`_one_mso`); each new set counts for the next pairs.
    """
    sets = [set(c) for c in covered]
    faults = [f for f in sm.all_faults if sm.fault_equations(f)]
    out: list[frozenset[int]] = []
    for g in faults:
        ge = sm.fault_equations(g)
        kept = {k: v for k, v in enumerate(sm.variables) if k not in ge}
        for f in faults:
            if f == g or any(f in c and g not in c for c in sets):
                continue
            mso = _one_mso(kept, sm.fault_equations(f))
            if mso is None or mso in out:
                continue
            out.append(mso)
            sets.append(set().union(*(sm.faults[k] for k in mso)))
    return out


def _coupling_elements(sm: StructuralModel, comp: set[int]) -> list[str]:
    """Multi-port storages of a part: what couples its sub-systems."""
    owners = {sm.equations[k].owner for k in comp if sm.equations[k].role == "storage"}
    return sorted(o for o in owners if len(sm.graph.bonds_of(o)) > 1)


def arr_bank(bg: Graph, *, limit: int = 100) -> ARRBank:
    """The bank of every ARR ``bg`` admits: one per MSO set of its diagnostic equations.

    Parameters
    ----------
    bg : Graph
    limit : int
        Most MSO sets enumerated in one connected part.  A part with more (the coupled
        arm of a robot: the SCARA has 340 748) is enumerated again without the equations
        of its multi-port storages (the coupling), and the default ARRs through them are
        added: :attr:`ARRBank.cut` names what was cut.

    Returns
    -------
    ARRBank

    Raises
    ------
    DerivationError
        As :func:`bondgraph.arr.derive_arrs` (no sensor, no redundancy, a law that
        cannot be inverted).

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> print(arr_bank(dc_motor_joint()))  # doctest: +ELLIPSIS
    ARR bank of dc_motor_joint: 4 ARR(s)
      B1 = ARR1 (on je, derivative, order 1): r = -K*omega(t) - La*Derivative(i(t), t) ...
    """
    defaults = bg.arrs() if hasattr(bg, "arrs") else _derive_default(bg)
    sm = structural_model(bg)
    full = dict(enumerate(sm.variables))
    plus = overdetermined_part(full)
    msos: list[frozenset[int]] = []
    cut: list[str] = []
    for comp in _components({e: full[e] for e in plus}):
        part = {e: full[e] for e in comp}
        try:
            msos.extend(find_msos(part, limit))
        except DerivationError:
            coupling = _coupling_elements(sm, comp)
            if not coupling:
                raise
            cut.extend(coupling)
            kept = {e: v for e, v in part.items() if sm.equations[e].owner not in coupling}
            local = find_msos(kept, limit)
            covered = [set().union(*(sm.faults[k] for k in m)) for m in local]
            covered += [set(a.sensitive_to) for a in defaults if set(a.support) & set(coupling)]
            msos.extend(local)
            msos.extend(_isolating_msos(sm, covered))
    params = bg.parameters()
    positive = positive_parameters(params)
    bounded = {s.name: s.bound for s in bg.of_type(Sensor) if s.bound}
    namer = graph_namer(bg)

    def build(entry: BankEntry) -> ARR:
        arr = robust_arr(
            entry.name, entry.junction, entry.residual, params, positive, bounded,
            set(entry.elements), namer, bg,
        )
        return dataclasses.replace(arr, sensitive_to=entry.faults)

    found = []
    for mso in msos:
        got, reason = _realise(sm, mso)
        elements = tuple(sorted({sm.equations[k].owner for k in mso}))
        found.append((mso, elements, got, reason))
    realised = [f for f in found if f[2] is not None]
    realised.sort(key=lambda f: (_order(f[2][0]), len(f[0]), f[1]))
    rows = []
    for mso, elements, (r, k, storages), _ in realised:
        owner = sm.equations[k].owner
        if isinstance(bg[owner], Sensor):
            owner = bg.bonds_of(owner)[0].other(owner)
        kind = "derivative" if storages or _order(r) else "algebraic"
        rows.append((mso, elements, kind, _order(r), owner, r, None))
    # the default ARRs through a cut coupling are kept as they are
    for a in defaults:
        if set(a.support) & set(cut):
            kind = "derivative" if _order(a.residual) else "algebraic"
            rows.append((frozenset(), a.support, kind, _order(a.residual), a.junction,
                         a.residual, a.name))
    names = [f"B{n}" for n in range(1, len(rows) + 1)]
    signature = _signature(bg, [(n, row[5], row[1]) for n, row in zip(names, rows, strict=True)])
    entries: list[BankEntry] = []
    taken: set[str] = {row[6] for row in rows if row[6]}
    for name, (mso, elements, kind, order, owner, r, default) in zip(names, rows, strict=True):
        if default is None:
            default = next(
                (a.name for a in defaults
                 if a.name not in taken and _same_relation(r, a.residual)),
                None,
            )
            if default:
                taken.add(default)
        entries.append(
            BankEntry(name, mso, elements, kind, order, owner, r, default, "",
                      signature.sensitive_to(name), build)
        )
    for mso, elements, _, reason in (f for f in found if f[2] is None):
        name = f"B{len(entries) + 1}"
        entries.append(BankEntry(name, mso, elements, "integral", -1, reason=reason))
    return ARRBank(bg, sm, entries, tuple(cut), defaults)


def _derive_default(bg: Graph) -> ARRSet:
    from bondgraph.arr import derive_arrs

    return derive_arrs(bg)
