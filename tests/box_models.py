"""Models whose every ARR is checked over its whole parameter box (tests/test_enclosures.py).

Each :class:`BoxModel` holds a factory, the inputs and the run that excite it, and the
parameter values that the simulator cannot take (a zero inertia).  :func:`box_check` runs
the model with the true parameters at given points of the box, concatenates the exact
(noise-free) runs and evaluates the ARRs on them in one call with method ``"exact"``: the
simulator integrates the model in integral causality, independently of the derivation.
"""

from __future__ import annotations

import dataclasses
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from bondgraph import (
    GY,
    MTF,
    BondGraph,
    C,
    De,
    Df,
    I,
    MSe,
    MSf,
    One,
    R,
    Se,
    Simulator,
    Uncertain,
    Zero,
    effort,
    flow,
    signal,
    t,
)
from bondgraph.examples.dc_motor import dc_motor_joint

__all__ = [
    "MODELS",
    "SENSOR_MODELS",
    "BoxModel",
    "box_check",
    "crank",
    "flexible_shaft_motor",
    "rlc",
    "two_tanks",
]


def _build(name: str, elements, bonds, sensor_bounds: Mapping[str, float] | None = None):
    bg = BondGraph(name)
    for el in elements:
        if sensor_bounds and el.name in sensor_bounds:
            el = dataclasses.replace(el, bound=sensor_bounds[el.name])
        bg.add(el)
    for a, b in bonds:
        bg.connect(a, b)
    return bg


def flexible_shaft_motor(sensor_bounds: Mapping[str, float] | None = None) -> BondGraph:
    """The DC motor driving its load through a compliant shaft, with a shaft torque sensor."""
    return _build(
        "flexible_shaft",
        [
            MSe("U"),
            One("je"),
            R("Ra", Uncertain(8.13, 0.5)),
            I("La", Uncertain(0.085, 0.005)),
            GY("K", Uncertain(0.043, 0.004)),
            One("jm"),
            I("Jm", Uncertain(0.03, rel=0.2)),
            R("fm", Uncertain(0.004, rel=0.1)),
            Zero("shaft"),
            C("ks", Uncertain(0.5, rel=0.1)),  # compliance, rad/(N m)
            One("jl"),
            I("Jl", Uncertain(0.05, rel=0.1)),
            R("fl", Uncertain(0.002, lower=0.0018, upper=0.0025)),  # asymmetric interval
            Df("i"),
            Df("omega"),
            Df("omega_l"),
            De("tau_s"),
        ],
        [
            ("U", "je"),
            ("je", "Ra"),
            ("je", "La"),
            ("je", "K"),
            ("K", "jm"),
            ("jm", "Jm"),
            ("jm", "fm"),
            ("jm", "shaft"),
            ("shaft", "ks"),
            ("shaft", "jl"),
            ("jl", "Jl"),
            ("jl", "fl"),
            ("je", "i"),
            ("jm", "omega"),
            ("jl", "omega_l"),
            ("shaft", "tau_s"),
        ],
        sensor_bounds,
    )


def two_tanks(
    outlet_sensor: bool = True, sensor_bounds: Mapping[str, float] | None = None
) -> BondGraph:
    """The two-tank benchmark, the outlet valve as ``sign(Q) Q^2 / Cd2^2``, 5 % bounds.

    With ``outlet_sensor`` the outlet flow ``Qo`` is measured too (the second sensor set);
    without it the levels (pressures) ``p1``, ``p2`` alone.
    """
    e, f = effort, flow
    Cd12, Cd2 = sp.symbols("Cd12 Cd2")
    elements = [
        MSf("Qp"),
        Zero("t1"),
        C("C1", Uncertain(0.05, rel=0.05)),
        De("p1"),
        One("v12"),
        R(
            "V12",
            flow_law=Cd12 * sp.sign(e) * sp.sqrt(sp.Abs(e)),
            params={"Cd12": Uncertain(1e-4, rel=0.05)},
        ),
        Zero("t2"),
        C("C2", Uncertain(0.05, rel=0.05)),
        De("p2"),
        One("out"),
        R("V2", effort_law=sp.sign(f) * f**2 / Cd2**2, params={"Cd2": Uncertain(8e-5, rel=0.05)}),
    ]
    bonds = [
        ("Qp", "t1"),
        ("t1", "C1"),
        ("t1", "p1"),
        ("t1", "v12"),
        ("v12", "V12"),
        ("v12", "t2"),
        ("t2", "C2"),
        ("t2", "p2"),
        ("t2", "out"),
        ("out", "V2"),
    ]
    if outlet_sensor:
        elements.append(Df("Qo"))
        bonds.append(("out", "Qo"))
    name = "two_tanks" if outlet_sensor else "two_tanks_levels"
    return _build(name, elements, bonds, sensor_bounds)


def rlc(sensor_bounds: Mapping[str, float] | None = None) -> BondGraph:
    """A series RLC circuit fed by an uncertain source, current and capacitor voltage sensed."""
    return _build(
        "rlc",
        [
            Se("V", Uncertain(12.0, 0.1)),
            One("j1"),
            R("R1", Uncertain(10.0, 0.5)),
            I("L1", Uncertain(0.1, 0.01)),
            Zero("n1"),
            C("C1", Uncertain(1e-3, 1e-4)),
            R("Rl", Uncertain(50.0, rel=0.05)),
            Df("i"),
            De("v"),
        ],
        [
            ("V", "j1"),
            ("j1", "R1"),
            ("j1", "L1"),
            ("j1", "n1"),
            ("n1", "C1"),
            ("n1", "Rl"),
            ("j1", "i"),
            ("n1", "v"),
        ],
        sensor_bounds,
    )


def crank(sensor_bounds: Mapping[str, float] | None = None) -> BondGraph:
    """A motor driving a slider through a crank (MTF ``rc cos(theta)``), all uncertain."""
    rc = sp.Symbol("rc")
    theta = signal("theta")
    return _build(
        "crank",
        [
            MSe("T"),
            One("jm"),
            I("Jm", Uncertain(0.01, rel=0.1)),
            R("bm", Uncertain(0.002, rel=0.2)),
            Df("omega"),
            Df("theta", integral=True),
            MTF("crank", modulus_law=rc * sp.cos(theta), params={"rc": Uncertain(0.05, rel=0.02)}),
            One("jl"),
            I("M", Uncertain(2.0, rel=0.1)),
            R("b", Uncertain(0.3, rel=0.1)),
            Df("v"),
        ],
        [
            ("T", "jm"),
            ("jm", "Jm"),
            ("jm", "bm"),
            ("jm", "omega"),
            ("jm", "theta"),
            ("jm", "crank"),
            ("crank", "jl"),
            ("jl", "M"),
            ("jl", "b"),
            ("jl", "v"),
        ],
        sensor_bounds,
    )


@dataclass
class BoxModel:
    """A model with what runs it: inputs, duration, rate, initial state."""

    name: str
    factory: Callable[[], BondGraph]
    inputs: Mapping[str, object]
    t_end: float
    rate: float
    x0: Mapping[str, float] = field(default_factory=dict)
    #: the lowest value the simulator can take for a parameter whose interval reaches zero
    floor: Mapping[str, float] = field(default_factory=dict)
    _cache: dict = field(default_factory=dict, repr=False)

    @property
    def graph(self) -> BondGraph:
        if "graph" not in self._cache:
            self._cache["graph"] = self.factory()
        return self._cache["graph"]

    @property
    def arrs(self):
        if "arrs" not in self._cache:
            self._cache["arrs"] = self.graph.arrs()
        return self._cache["arrs"]

    @property
    def simulator(self) -> Simulator:
        if "sim" not in self._cache:
            self._cache["sim"] = Simulator(self.graph)
        return self._cache["sim"]

    @property
    def box(self) -> dict[str, Uncertain]:
        """Every uncertain parameter of the graph (element values and law parameters)."""
        return {s.name: v for s, v in self.graph.parameters().items() if isinstance(v, Uncertain)}

    def clip(self, name: str, value: float) -> float:
        return max(value, self.floor.get(name, -np.inf))

    def corners(self) -> list[dict[str, float]]:
        names = sorted(self.box)
        ends = [(self.clip(n, self.box[n].lower), self.box[n].upper) for n in names]
        return [dict(zip(names, c, strict=True)) for c in itertools.product(*ends)]

    def draws(self, n: int, seed: int = 0) -> list[dict[str, float]]:
        rng = np.random.default_rng(seed)
        return [
            {k: float(rng.uniform(self.clip(k, u.lower), u.upper)) for k, u in self.box.items()}
            for _ in range(n)
        ]


def box_check(model: BoxModel, points: Sequence[Mapping[str, float]], *, skip: int = 1):
    """Simulate at every parameter point and evaluate every ARR on the exact data.

    Returns ``(ratios, alarms)``: arrays of shape (points, ARRs) of max |r|/a and of
    whether the ARR alarmed, over each run after its first ``skip`` samples.
    """
    arrs = model.arrs
    runs = [
        model.simulator.run(
            model.t_end, model.inputs, model.rate, params=p, seed=0, x0=model.x0 or None
        )
        for p in points
    ]
    n = len(runs[0].t)
    dt = 1.0 / model.rate
    data: dict[str, np.ndarray] = {"t": np.arange(n * len(runs)) * dt}
    ders: dict[str, np.ndarray] = {}
    for name in runs[0].signals():
        data[name] = np.concatenate([r.signals()[name] for r in runs])
    for name in runs[0].true_derivatives:
        ders[name] = np.concatenate([r.true_derivatives[name] for r in runs])
    ev = arrs.evaluate(data, method="exact", derivatives=ders)
    ratios = np.zeros((len(runs), len(arrs)))
    alarms = np.zeros((len(runs), len(arrs)), dtype=bool)
    for j, a in enumerate(arrs.names):
        r = np.abs(ev.residuals[a]).reshape(len(runs), n)[:, skip:]
        th = ev.thresholds[a].reshape(len(runs), n)[:, skip:]
        with np.errstate(divide="ignore", invalid="ignore"):
            q = np.where(th > 0, r / th, np.where(r > 0, np.inf, 0.0))
        ratios[:, j] = q.max(axis=1)
        alarms[:, j] = ev.alarms[a].reshape(len(runs), n)[:, skip:].any(axis=1)
    return ratios, alarms


#: the tanks' pump, slowly varying, and their initial levels (tank 1 above tank 2)
TANKS_INPUT = {"Qp": 1e-4 * (1 + sp.sin(0.05 * t) / 2)}
TANKS_X0 = {"q_C1": 0.05 * 2.0, "q_C2": 0.05 * 1.0}


def _chirp(amplitude: float) -> sp.Expr:
    """A sweep from 1 Hz up: every signal changes sign, so every vertex is the worst somewhere."""
    return amplitude * sp.sin(2 * sp.pi * (1 + 8 * t) * t)


MODELS: dict[str, BoxModel] = {
    m.name: m
    for m in (
        BoxModel(
            "dc_motor",
            dc_motor_joint,
            {"U": _chirp(24.0)},
            0.15,
            500.0,
            floor={"Jm": 1e-4},  # the interval reaches Jm = 0, which the plant cannot take
        ),
        BoxModel("flexible_shaft", flexible_shaft_motor, {"U": _chirp(24.0)}, 0.15, 500.0),
        BoxModel(
            "two_tanks",
            two_tanks,
            TANKS_INPUT,
            60.0,
            5.0,
            x0=TANKS_X0,
        ),
        BoxModel(
            "two_tanks_levels",
            lambda: two_tanks(outlet_sensor=False),
            TANKS_INPUT,
            60.0,
            5.0,
            x0=TANKS_X0,
        ),
        BoxModel("rlc", rlc, {}, 0.05, 2000.0),
        BoxModel("crank", crank, {"T": _chirp(0.5)}, 0.25, 400.0),
    )
}


#: The same models with error bounds on their sensors (tests/test_sensor_enclosures.py): the
#: sensor part of each threshold must hold with every error at its bound and the parameters
#: anywhere in the box.  The bounds are a few per mille of each signal's range.
SENSOR_MODELS: dict[str, BoxModel] = {
    m.name: m
    for m in (
        BoxModel(
            "dc_motor_sensors",
            lambda: dc_motor_joint(current_bound=0.02, speed_bound=0.05),
            {"U": _chirp(24.0)},
            0.15,
            500.0,
            floor={"Jm": 1e-4},
        ),
        BoxModel(
            "flexible_shaft_sensors",
            lambda: flexible_shaft_motor(
                {"i": 0.02, "omega": 0.05, "omega_l": 0.05, "tau_s": 0.002}
            ),
            {"U": _chirp(24.0)},
            0.15,
            500.0,
        ),
        BoxModel(
            "two_tanks_sensors",
            lambda: two_tanks(sensor_bounds={"p1": 0.01, "p2": 0.01, "Qo": 1e-6}),
            TANKS_INPUT,
            60.0,
            5.0,
            x0=TANKS_X0,
        ),
        BoxModel(
            "two_tanks_levels_sensors",
            lambda: two_tanks(outlet_sensor=False, sensor_bounds={"p1": 0.01, "p2": 0.01}),
            TANKS_INPUT,
            60.0,
            5.0,
            x0=TANKS_X0,
        ),
        BoxModel("rlc_sensors", lambda: rlc({"i": 0.005, "v": 0.02}), {}, 0.05, 2000.0),
        BoxModel(
            "crank_sensors",
            lambda: crank({"omega": 0.01, "theta": 0.002, "v": 0.001}),
            {"T": _chirp(0.5)},
            0.25,
            400.0,
        ),
    )
}
