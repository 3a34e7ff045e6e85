"""What the runs of a campaign draw: fault families, fault and run specs, the draw itself.

A :class:`RunSpec` holds everything one run draws (its noise seed, the true parameter
values, the injected :class:`FaultSpec`) as plain values, so that it travels to worker
processes.  :func:`draw_runs` builds a campaign's specs from one seed: every
:class:`~bondgraph.uncertainty.Uncertain` parameter drawn uniformly inside its interval
(or a narrower box, ``limits``) or at a random corner of it, faults of chosen
:class:`FaultFamily` swept over magnitudes with onset times drawn in a window.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bondgraph.errors import DataError
from bondgraph.faults import ActuatorFault, Fault, ParameterChange, SensorBias
from bondgraph.uncertainty import Uncertain

__all__ = ["FaultFamily", "FaultSpec", "RunSpec", "draw_runs"]

_DRAWS = ("uniform", "corner", "mixed", "nominal")

@dataclass(frozen=True)
class FaultFamily:
    """A family of faults: one kind on one target, with its reference magnitude.

    Parameters
    ----------
    name : str
        The family's label in the table and the statistics (``"current-sensor"``).
    kind : {"sensor", "parameter", "actuator"}
        A sensor bias, an additive parameter change, or an input offset.
    target : str
        The sensor, parameter or input name.
    reference : float
        The reference magnitude (the paper's): swept magnitudes are multiples of it.

    Examples
    --------
    >>> FaultFamily("resistance", "parameter", "Ra2", 2.0).fault(1.5, at=6.0)
    ParameterChange(parameter='Ra2', delta=3.0, at=6.0, factor=1.0)
    """

    name: str
    kind: str
    target: str
    reference: float

    def __post_init__(self) -> None:
        if self.kind not in ("sensor", "parameter", "actuator"):
            raise DataError(
                f"fault family {self.name!r}: kind must be sensor, parameter or actuator, "
                f"got {self.kind!r}"
            )
        if not (math.isfinite(self.reference) and self.reference != 0.0):
            raise DataError(f"fault family {self.name!r}: reference magnitude must be non-zero")

    def fault(self, relative: float, at: float) -> Fault:
        """The fault of ``relative`` times the reference magnitude, from time ``at``."""
        return FaultSpec(
            self.name, self.kind, self.target, relative * self.reference, relative, at
        ).to_fault()


@dataclass(frozen=True)
class FaultSpec:
    """The fault one run injects (plain values: it travels to worker processes).

    Attributes
    ----------
    family : str
    kind : str
    target : str
    magnitude : float
        In the target's own unit (A for a current bias, ohm for a resistance change).
    relative : float
        ``magnitude`` over the family's reference magnitude.
    at : float
        Onset time (s).

    Examples
    --------
    >>> FaultSpec("current-sensor", "sensor", "i2", 0.6, 1.0, 6.0).to_fault()
    SensorBias(sensor='i2', bias=0.6, at=6.0)
    """

    family: str
    kind: str
    target: str
    magnitude: float
    relative: float
    at: float

    def to_fault(self) -> Fault:
        """The :class:`~bondgraph.faults.Fault` to pass to the simulator."""
        if self.kind == "sensor":
            return SensorBias(self.target, self.magnitude, at=self.at)
        if self.kind == "parameter":
            return ParameterChange(self.target, delta=self.magnitude, at=self.at)
        return ActuatorFault(self.target, offset=self.magnitude, at=self.at)


@dataclass(frozen=True)
class RunSpec:
    """Everything one run draws: reproducible from these values alone.

    Attributes
    ----------
    index : int
        Position in the campaign (the table is sorted by it).
    seed : int
        Seed of the run's sensor noise.
    params : dict of str to float
        The true plant's parameter values (the drawn ones; others stay nominal).
    draw : str
        How they were drawn: ``"uniform"``, ``"corner"`` or ``"nominal"``.
    fault : FaultSpec or None

    Examples
    --------
    >>> RunSpec(0, 7, {"Ra": 8.0}, "uniform").to_row()
    {'index': 0, 'seed': 7, 'draw': 'uniform', 'family': None, 'fault_kind': None, \
'fault_target': None, 'magnitude': None, 'relative': None, 'onset': None, 'param.Ra': 8.0}
    """

    index: int
    seed: int
    params: dict[str, float] = field(default_factory=dict)
    draw: str = "nominal"
    fault: FaultSpec | None = None

    @property
    def faults(self) -> list[Fault]:
        """The fault list for the simulator (empty for a healthy run)."""
        return [] if self.fault is None else [self.fault.to_fault()]

    def to_row(self) -> dict[str, Any]:
        """The spec's columns of the table."""
        f = self.fault
        row: dict[str, Any] = {
            "index": self.index,
            "seed": self.seed,
            "draw": self.draw,
            "family": f.family if f else None,
            "fault_kind": f.kind if f else None,
            "fault_target": f.target if f else None,
            "magnitude": f.magnitude if f else None,
            "relative": f.relative if f else None,
            "onset": f.at if f else None,
        }
        row.update({f"param.{k}": v for k, v in self.params.items()})
        return row


def _uncertain_parameters(parameters) -> dict[str, Uncertain]:
    if hasattr(parameters, "parameters") and callable(parameters.parameters):
        parameters = parameters.parameters()
    out = {}
    for name, value in parameters.items():
        if isinstance(value, Uncertain) and value.lower != value.upper:
            out[str(name)] = value
    return dict(sorted(out.items()))


def _box(unc: Mapping[str, Uncertain], limits: Mapping[str, tuple[float, float]] | None):
    lo = np.array([u.lower for u in unc.values()])
    hi = np.array([u.upper for u in unc.values()])
    for name, (a, b) in (limits or {}).items():
        if name not in unc:
            raise DataError(f"limits name {name!r}, not an uncertain parameter of the model")
        k = list(unc).index(name)
        if not lo[k] <= float(a) <= float(b) <= hi[k]:
            raise DataError(
                f"limits of {name!r}: [{a}, {b}] must lie inside its interval [{lo[k]}, {hi[k]}]"
            )
        lo[k], hi[k] = float(a), float(b)
    return lo, hi


def _draw_params(rng: np.random.Generator, unc: Mapping[str, Uncertain], box, how: str):
    if how == "nominal" or not unc:
        return {}
    lo, hi = box
    if how == "corner":
        values = np.where(rng.random(len(unc)) < 0.5, lo, hi)
    else:
        values = rng.uniform(lo, hi)
    return {k: float(v) for k, v in zip(unc, values, strict=True)}


def draw_runs(
    parameters,
    *,
    healthy: int,
    faulty: int = 0,
    families: Sequence[FaultFamily] = (),
    magnitudes: Sequence[float] = (1.0,),
    onset: tuple[float, float] = (0.0, 0.0),
    draw: str = "mixed",
    corner_fraction: float = 0.5,
    limits: Mapping[str, tuple[float, float]] | None = None,
    seed: int = 0,
) -> list[RunSpec]:
    """The specs of a campaign, all drawn from ``numpy.random.default_rng(seed)``.

    Parameters
    ----------
    parameters : BondGraph or mapping
        The model (its :meth:`~bondgraph.model.BondGraph.parameters`) or a mapping of
        parameter names to values; every :class:`Uncertain` one is drawn.
    healthy : int
        Runs without a fault (first in the list).
    faulty : int
        Runs with one fault each, dealt round-robin over the cells family x magnitude
        (family fastest, magnitudes in the order given), so that every cell gets
        ``faulty // cells`` runs or one more.
    families : sequence of FaultFamily
    magnitudes : sequence of float
        Multiples of each family's reference magnitude.
    onset : (float, float)
        Window of the onset times, drawn uniformly.
    draw : {"mixed", "uniform", "corner", "nominal"}
        Parameter values uniform in ``[lower, upper]``, at a random corner of the box
        (each parameter at its lower or upper bound with probability 1/2), a mix (each run
        a corner with probability ``corner_fraction``), or all nominal.
    corner_fraction : float
    limits : mapping of str to (float, float), optional
        A narrower box for named parameters, inside their uncertainty interval: for a
        bound that reaches a physically impossible value (an inertia of 0, whose plant
        cannot be simulated), the draw's corner is then ``limits`` instead.
    seed : int

    Returns
    -------
    list of RunSpec

    Examples
    --------
    >>> from bondgraph import Uncertain
    >>> specs = draw_runs({"R": Uncertain(1.0, 0.1)}, healthy=3, draw="corner", seed=0)
    >>> sorted({round(s.params["R"], 12) for s in specs}) in ([0.9, 1.1], [0.9], [1.1])
    True
    """
    if draw not in _DRAWS:
        raise DataError(f"draw must be one of {', '.join(_DRAWS)}, got {draw!r}")
    if healthy < 0 or faulty < 0:
        raise DataError(f"run counts must be >= 0, got healthy={healthy}, faulty={faulty}")
    if faulty and not (families and magnitudes):
        raise DataError("faulty runs need at least one fault family and one magnitude")
    lo_t, hi_t = (float(x) for x in onset)
    if hi_t < lo_t:
        raise DataError(f"onset window [{lo_t}, {hi_t}] is empty")
    unc = _uncertain_parameters(parameters)
    box = _box(unc, limits)
    rng = np.random.default_rng(seed)
    cells = [(fam, float(m)) for m in magnitudes for fam in families]
    specs = []
    for index in range(healthy + faulty):
        run_seed = int(rng.integers(0, 2**31 - 1))
        how = draw
        if draw == "mixed":
            how = "corner" if rng.random() < corner_fraction else "uniform"
        params = _draw_params(rng, unc, box, how)
        fault = None
        if index >= healthy:
            fam, rel = cells[(index - healthy) % len(cells)]
            at = float(rng.uniform(lo_t, hi_t))
            fault = FaultSpec(fam.name, fam.kind, fam.target, rel * fam.reference, rel, at)
        specs.append(RunSpec(index, run_seed, params, how if unc else "nominal", fault))
    return specs
