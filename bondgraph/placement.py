"""Sensor placement: the cheapest sets of added sensors that detect and isolate faults.

A candidate sensor is an effort sensor (``De``) or a flow sensor (``Df``, an encoder with
``integral``) either on a named junction (a ``Df`` on a 1-junction, a ``De`` on a
0-junction) or on a named bond, where a junction of the right kind is put in to hold it
(a 0-junction for the effort of the bond, a 1-junction for its flow), each with a cost.
The goal is the structural detectability and single-fault isolability of the chosen faults
(:func:`bondgraph.isolability.structural_isolability`): fault i told from fault j for
every ordered pair, every fault detectable.

The search is exact: the graph with every candidate is built once; a subset of candidates
is the same structure without the measurement equations of the sensors left out (their
no-power equations stay, so that their junctions are unchanged).  Structural isolability
only grows when a sensor is added, so the subsets are enumerated by increasing cost, and
a subset that holds a solution is never evaluated: the first solutions are the cheapest,
and with ``minimal="all"`` every inclusion-minimal set is found.  Each subset is checked
pair by pair, stopping at the first pair it cannot tell apart.  Enumeration rather than a
hitting-set program because the requirement (an equation of i in the overdetermined part
of the model without j's) is not a union of per-sensor contributions: two sensors may
isolate a pair together that neither isolates alone.  When even every candidate together
cannot reach the goal, the result says which pairs stay apart and the search aims at the
best reachable isolability.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> cands = [Candidate("uL", "De", bond=("je", "La"), cost=1.0),
...          Candidate("uR", "De", bond=("je", "Ra"), cost=2.0)]
>>> p = place_sensors(dc_motor_joint(), cands, faults=["Ra", "La"])
>>> p.complete, p.cheapest
(True, [('uL',)])
"""

from __future__ import annotations

import itertools
import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bondgraph.bank import StructuralModel, overdetermined_part, structural_model
from bondgraph.elements import De, Df, One, Zero
from bondgraph.errors import ModelError, UnknownNameError
from bondgraph.graph import Graph

__all__ = [
    "Candidate",
    "Placement",
    "load_candidates",
    "place_sensors",
    "sensors_command",
    "with_sensors",
]

#: Most candidates, besides those every solution needs, the exact search takes (2**16
#: subsets at worst).
MAX_CANDIDATES = 16


@dataclass(frozen=True)
class Candidate:
    """A sensor that may be added.

    Attributes
    ----------
    name : str
        The new sensor's (and its signal's) name.
    kind : {"De", "Df"}
    junction : str, optional
        The junction it goes on.
    bond : (str, str), optional
        The bond (tail, head) it goes on, instead of a junction.
    cost : float
    integral : bool
        A ``Df`` that measures the displacement (an encoder).
    bound : float, optional
        The sensor's error bound.

    Examples
    --------
    >>> Candidate("tau", "De", bond=("jm", "N"), cost=5.0).where
    'bond jm -> N'
    """

    name: str
    kind: str
    junction: str | None = None
    bond: tuple[str, str] | None = None
    cost: float = 1.0
    integral: bool = False
    bound: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("De", "Df"):
            raise ModelError(f"candidate sensor {self.name!r}: kind must be De or Df")
        if (self.junction is None) == (self.bond is None):
            raise ModelError(f"candidate sensor {self.name!r}: give a junction or a bond")
        if not self.cost >= 0:
            raise ModelError(f"candidate sensor {self.name!r}: the cost must be >= 0")
        if self.bond is not None:
            object.__setattr__(self, "bond", tuple(self.bond))

    @property
    def where(self) -> str:
        """Where it goes, for reports."""
        if self.junction is not None:
            return f"junction {self.junction}"
        return f"bond {self.bond[0]} -> {self.bond[1]}"


def load_candidates(path: str | Path) -> list[Candidate]:
    """Candidate sensors from a JSON or TOML file.

    The file holds a list ``candidates`` of tables with ``name``, ``type`` (``De`` or
    ``Df``), ``junction`` or ``bond`` (``[tail, head]``), ``cost`` and optionally
    ``integral`` and ``bound``; a JSON file may be the list itself.

    Examples
    --------
    >>> import tempfile, os
    >>> d = tempfile.mkdtemp(); p = os.path.join(d, "c.toml")
    >>> _ = open(p, "w").write('[[candidates]]\\nname = "wl"\\ntype = "Df"\\n'
    ...                        'junction = "jl"\\ncost = 2\\n')
    >>> load_candidates(p)[0].junction
    'jl'
    """
    path = Path(path)
    text = path.read_text()
    if path.suffix.lower() == ".toml":
        import tomllib

        data: Any = tomllib.loads(text)
    else:
        data = json.loads(text)
    rows = data["candidates"] if isinstance(data, dict) else data
    out = []
    for row in rows:
        bad = set(row) - {"name", "type", "junction", "bond", "cost", "integral", "bound"}
        if bad:
            raise ModelError(f"{path}: unknown candidate field(s) {', '.join(sorted(bad))}")
        out.append(
            Candidate(
                row["name"],
                row["type"],
                row.get("junction"),
                tuple(row["bond"]) if "bond" in row else None,
                float(row.get("cost", 1.0)),
                bool(row.get("integral", False)),
                row.get("bound"),
            )
        )
    return out


def with_sensors(bg: Graph, candidates: Sequence[Candidate]) -> Graph:
    """A copy of ``bg`` with the candidate sensors added.

    A sensor on a bond splits it with a new junction ``<name>_j`` (0 for an effort, 1 for
    a flow) that keeps the bond's direction.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> g = with_sensors(dc_motor_joint(), [Candidate("uL", "De", bond=("je", "La"))])
    >>> [b for b in g.bonds if "uL" in (b.tail, b.head) or "uL_j" in (b.tail, b.head)]
    [Bond(3, 'je' -> 'uL_j'), Bond(13, 'uL_j' -> 'La'), Bond(14, 'uL_j' -> 'uL')]
    """
    out = type(bg)(bg.name)
    for el in bg:
        out.add(el)
    split = {c.bond: c for c in candidates if c.bond is not None}
    for c in candidates:
        if c.name in bg:
            raise ModelError(f"{bg.name}: candidate sensor {c.name!r} is already an element")
        if c.junction is not None and c.junction not in bg:
            raise UnknownNameError(f"{bg.name}: candidate {c.name!r} on unknown junction "
                                   f"{c.junction!r}")
    found = set()
    later = []
    for b in bg.bonds:
        c = split.get((b.tail, b.head))
        if c is None:
            out.connect(b.tail, b.head)
            continue
        found.add(c.bond)
        j = out.add((Zero if c.kind == "De" else One)(f"{c.name}_j"))
        out.connect(b.tail, j.name)
        later.append((j.name, b.head))
    for tail, head in later:
        out.connect(tail, head)
    for key, c in split.items():
        if key not in found:
            raise UnknownNameError(
                f"{bg.name}: candidate {c.name!r} on a bond {key[0]} -> {key[1]} that the "
                "graph does not hold"
            )
    for c in candidates:
        sensor = De(c.name, c.bound) if c.kind == "De" else Df(c.name, c.bound, c.integral)
        out.add(sensor)
        out.connect(c.junction if c.junction is not None else f"{c.name}_j", c.name)
    return out


@dataclass
class Placement:
    """The result of :func:`place_sensors`.

    Attributes
    ----------
    model : str
    faults : tuple of str
        The faults to detect and isolate.
    candidates : tuple of Candidate
    solutions : list of tuple of str
        The sets found (inclusion-minimal), by increasing cost.
    complete : bool
        True when the goal (every fault detectable, every pair told apart both ways) is
        reachable with the candidates.
    unreachable : list of (str, str)
        With every candidate: ``(f, "")`` for an undetectable fault, ``(f, g)`` for a
        fault f that cannot be told from g.
    evaluated : int
        How many subsets were checked.

    Examples
    --------
    >>> p = Placement("m", ("a",), (Candidate("s", "Df", junction="j", cost=2.0),),
    ...               [("s",)], True, [])
    >>> p.cheapest, p.cost(("s",))
    ([('s',)], 2.0)
    """

    model: str
    faults: tuple[str, ...]
    candidates: tuple[Candidate, ...]
    solutions: list[tuple[str, ...]]
    complete: bool
    unreachable: list[tuple[str, str]]
    evaluated: int = 0
    _costs: dict[str, float] = field(default_factory=dict, repr=False)

    def cost(self, sensors: Sequence[str]) -> float:
        """The cost of a set of candidates."""
        costs = {c.name: c.cost for c in self.candidates}
        return float(sum(costs[s] for s in sensors))

    @property
    def cheapest(self) -> list[tuple[str, ...]]:
        """The solutions of least cost."""
        if not self.solutions:
            return []
        low = min(self.cost(s) for s in self.solutions)
        return [s for s in self.solutions if self.cost(s) <= low + 1e-12]

    def to_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {
            "model": self.model,
            "faults": list(self.faults),
            "complete": self.complete,
            "solutions": [{"sensors": list(s), "cost": self.cost(s)} for s in self.solutions],
            "unreachable": [list(p) for p in self.unreachable],
            "evaluated": self.evaluated,
        }

    def __str__(self) -> str:
        lines = [f"sensor placement on {self.model} for {', '.join(self.faults)}:"]
        if not self.complete:
            lines.append(
                "  no set of the candidates isolates every fault; even with all of them: "
                + "; ".join(f"{f} undetectable" if not g else f"{f} not told from {g}"
                            for f, g in self.unreachable)
            )
            lines.append("  the sets below reach the best isolability the candidates allow")
        if not self.solutions:
            lines.append("  no candidate needed" if self.complete else "  no set")
        for s in self.solutions:
            lines.append(f"  cost {self.cost(s):g}: {', '.join(s) or '(none)'}")
        lines.append(f"  ({self.evaluated} subsets checked)")
        return "\n".join(lines)

    __repr__ = __str__


def _missing(
    sm: StructuralModel,
    faults: Sequence[str],
    removed: frozenset[int],
    detect: Sequence[str],
    pairs: Sequence[tuple[str, str]],
    stop: bool = False,
) -> list[tuple[str, str]]:
    """The goals the structure without ``removed`` misses: ``(f, "")`` an undetectable
    fault, ``(f, g)`` a fault not told from g; with ``stop``, at most the first."""
    eqs = {f: sm.fault_equations(f) - removed for f in faults}
    base = {k: v for k, v in enumerate(sm.variables) if k not in removed}
    out: list[tuple[str, str]] = []
    if detect:
        whole = overdetermined_part(base)
        out.extend((f, "") for f in detect if not eqs[f] & whole)
        if stop and out:
            return out[:1]
    by_g: dict[str, list[str]] = {}
    for f, g in pairs:
        by_g.setdefault(g, []).append(f)
    for g, fs in by_g.items():
        plus = overdetermined_part({k: v for k, v in base.items() if k not in eqs[g]})
        out.extend((f, g) for f in fs if not eqs[f] & plus)
        if stop and out:
            return out[:1]
    return out


def place_sensors(
    bg: Graph,
    candidates: Sequence[Candidate],
    faults: Sequence[str] | None = None,
    *,
    detect_only: bool = False,
    minimal: str = "cheapest",
    max_solutions: int = 50,
) -> Placement:
    """The cheapest sets of candidate sensors that detect and isolate ``faults``.

    Parameters
    ----------
    bg : Graph
    candidates : sequence of Candidate
    faults : sequence of str, optional
        Fault candidates of ``bg`` (parameters, sensors, known sources); all by default.
        The added sensors' own faults are not part of the goal.
    detect_only : bool
        Detection only (no isolation).
    minimal : {"cheapest", "all"}
        ``"cheapest"``: every set of least cost; ``"all"``: every inclusion-minimal set
        (up to ``max_solutions``), by increasing cost.
    max_solutions : int

    Returns
    -------
    Placement

    Raises
    ------
    UnknownNameError
        A fault that is no candidate of the graph, a junction or bond it does not hold.
    ModelError
        More than :data:`MAX_CANDIDATES` candidates besides the necessary ones, a
        malformed candidate.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> c = [Candidate("tau", "De", bond=("jm", "fm"), cost=1.0)]
    >>> place_sensors(dc_motor_joint(), c, faults=["Jm", "fm"]).cheapest
    [('tau',)]
    """
    if minimal not in ("cheapest", "all"):
        raise ModelError(f"{bg.name}: minimal must be 'cheapest' or 'all', got {minimal!r}")
    names = [c.name for c in candidates]
    if len(set(names)) != len(names):
        raise ModelError(f"{bg.name}: two candidate sensors share a name")
    full = with_sensors(bg, candidates)
    sm = structural_model(full)
    own = structural_model(bg).all_faults
    if faults is None:
        faults = own
    for f in faults:
        if f not in own:
            raise UnknownNameError(f"{bg.name}: no fault candidate {f!r} (have {', '.join(own)})")
    faults = tuple(faults)
    measure = {
        c.name: frozenset(
            k for k, eq in enumerate(sm.equations)
            if eq.owner == c.name and eq.role in ("sensor", "sensor-derivative")
        )
        for c in candidates
    }
    every = [(f, g) for f in faults for g in faults if f != g]
    missing = _missing(sm, faults, frozenset(), faults, every)
    goal_detect = [] if not faults else [f for f in faults if (f, "") not in missing]
    goal_pairs = []
    if not detect_only:
        goal_pairs = [
            (f, g) for f in faults for g in faults if f != g and (f, g) not in missing
        ]
    unreachable = [p for p in missing if not detect_only or not p[1]]
    # a candidate without which even all the others miss a goal is in every solution
    necessary = [
        c for c in candidates
        if _missing(sm, faults, measure[c.name], goal_detect, goal_pairs, stop=True)
    ]
    evaluated = len(candidates)
    order = sorted((c for c in candidates if c not in necessary), key=lambda c: (c.cost, c.name))
    if len(order) > MAX_CANDIDATES:
        raise ModelError(
            f"{bg.name}: {len(order)} candidate sensors besides the {len(necessary)} every "
            f"solution needs; the exact search takes at most {MAX_CANDIDATES}"
        )
    subsets = sorted(
        (
            (*necessary, *s)
            for k in range(len(order) + 1)
            for s in itertools.combinations(order, k)
        ),
        key=lambda s: (sum(c.cost for c in s), len(s), [c.name for c in s]),
    )
    solutions: list[frozenset[str]] = []
    best: float | None = None
    for s in subsets:
        chosen = frozenset(c.name for c in s)
        cost = sum(c.cost for c in s)
        if minimal == "cheapest" and best is not None and cost > best + 1e-12:
            break
        if len(solutions) >= max_solutions:
            break
        if any(sol <= chosen for sol in solutions):
            continue
        removed = frozenset().union(*(measure[n] for n in names if n not in chosen))
        evaluated += 1
        if not _missing(sm, faults, removed, goal_detect, goal_pairs, stop=True):
            solutions.append(chosen)
            best = cost if best is None else best
    rank = {c.name: k for k, c in enumerate(candidates)}
    sols = [tuple(sorted(s, key=rank.__getitem__)) for s in solutions]
    return Placement(bg.name, faults, tuple(candidates), sols, not unreachable, unreachable,
                     evaluated)


def sensors_command(args: Any, load: Any) -> int:
    """``bondgraph sensors MODULE:FACTORY --candidates FILE [--faults ...] [--json]``."""
    bg = load(args.model)
    p = place_sensors(bg, load_candidates(args.candidates), args.faults or None,
                      detect_only=args.detect_only, minimal="all")
    print(json.dumps(p.to_json(), indent=2) if args.json else str(p))
    return 0
