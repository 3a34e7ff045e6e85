"""FMI export of a bond graph: its ARR set's residual generator with the sensor bounds as
FMU parameters, its plant's state equations, and ``bondgraph codegen --target fmu|fmu-plant``.

The FMUs themselves are built by :mod:`codegen.fmu` (Co-Simulation, FMI 2.0 and 3.0) and
:mod:`codegen.fmu_plant` (Model Exchange, FMI 2.0); this module reads what they need off a
bond graph (docs/fmi.md).

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> sorted(sensor_bound_scaling(dc_motor_joint(0.005, 0.01).arrs()).items())[:2]
[('zeta_i', ('bound_i', 0)), ('zeta_i_d1', ('bound_i', 1))]
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

from bondgraph.arr import ARRSet
from bondgraph.cliutil import CLIError
from bondgraph.elements import t as time_symbol
from bondgraph.graph import Graph
from bondgraph.simulate import Simulator, _param_values
from bondgraph.symbols import SensorBound
from codegen.expressions import ExpressionSet
from codegen.filters import StateVariableFilter
from codegen.fmu import write_fmu
from codegen.fmu_package import FmuError
from codegen.fmu_plant import PlantEquations
from codegen.fmu_plant import write_plant_fmu as write_equations_fmu

__all__ = [
    "plant_equations",
    "run_fmu_target",
    "sensor_bound_scaling",
    "write_arrs_fmu",
    "write_plant_fmu",
]


def sensor_bound_scaling(arrs: ARRSet) -> dict[str, tuple[str, int]]:
    """``{bound symbol: ("bound_<sensor>", order)}`` for every sensor-bound symbol of *arrs*.

    Each ``zeta_*`` symbol of an ARR stands for a sensor's error bound (order 0) or the
    bound on its k-th derivative (the sensor bound times the filter's noise gain of order
    k, :class:`bondgraph.symbols.SensorBound`); the FMU makes ``bound_<sensor>`` the
    parameter and these calculated parameters.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> sensor_bound_scaling(dc_motor_joint().arrs())
    {}
    """
    out: dict[str, tuple[str, int]] = {}
    for a in arrs:
        for sym, meaning in a.bounds.items():
            if isinstance(meaning, SensorBound):
                out[str(sym)] = (f"bound_{meaning.sensor}", int(meaning.order))
    return out


def write_arrs_fmu(
    arrs: ARRSet,
    exprset: ExpressionSet,
    out_dir: str | Path,
    estimator: StateVariableFilter | None = None,
    *,
    dt: float = 1e-3,
    fmi: int = 2,
) -> Path:
    """The residual-generator FMU of *exprset*, compiled from the ARR set *arrs*.

    *exprset* is :func:`bondgraph.cli.compile_codegen`'s set (what ``bondgraph codegen``
    builds) or that of :func:`bondgraph.evaluation.raw_inputs`; the sensor bounds it reads
    become the FMU parameters ``bound_<sensor>`` (:func:`sensor_bound_scaling`).  See
    :func:`codegen.fmu.write_fmu`.

    Examples
    --------
    >>> import tempfile
    >>> from bondgraph.cli import compile_codegen
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arrs = dc_motor_joint(0.005, 0.01).arrs()
    >>> es, est = compile_codegen(arrs)
    >>> write_arrs_fmu(arrs, es, tempfile.mkdtemp(), est).name
    'dc_motor_joint.fmu'
    """
    present = {p.name for p in exprset.params}
    scaled = {p: v for p, v in sensor_bound_scaling(arrs).items() if p in present}
    return write_fmu(exprset, out_dir, estimator, dt=dt, fmi=fmi, scaled=scaled)


def plant_equations(bg: Graph) -> PlantEquations:
    """The state equations and sensors of *bg* as the simulator integrates them.

    States start at rest (0) as in :func:`bondgraph.simulate`; the parameters are the
    nominal values; each sensor carries its error bound.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> plant = plant_equations(dc_motor_joint(0.005, 0.01))
    >>> [str(x) for x in plant.states], dict(plant.bounds)
    (['p_La', 'p_Jm'], {'i': 0.005, 'omega': 0.01})
    """
    sim = Simulator(bg)
    se = sim.equations
    values = _param_values(se, None)
    missing = [s.name for s in sim.param_symbols if s.name not in values]
    if missing:
        raise FmuError(f"{bg.name}: parameter(s) {', '.join(missing)} have no value")
    return PlantEquations(
        name=bg.name,
        states=list(se.states),
        rhs=list(se.rhs),
        outputs=dict(se.outputs),
        inputs={u: se.input_symbols[u] for u in se.inputs},
        params={s.name: values[s.name] for s in sim.param_symbols},
        bounds={s: float(getattr(sim.sensors.get(s), "bound", None) or 0.0)
                for s in se.outputs},
        labels=dict(se.state_elements),
        time=time_symbol,
    )


def write_plant_fmu(bg: Graph, out_dir: str | Path, *, fmi: int = 2) -> Path:
    """Build ``<out_dir>/<name>_plant.fmu``: *bg*'s plant as a Model-Exchange FMU.

    See :mod:`codegen.fmu_plant` for its variables, faults and noise.

    Examples
    --------
    >>> import tempfile
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> write_plant_fmu(dc_motor_joint(), tempfile.mkdtemp()).name
    'dc_motor_joint_plant.fmu'
    """
    return write_equations_fmu(plant_equations(bg), out_dir, fmi=fmi)


def run_fmu_target(args: argparse.Namespace, bg: Graph, compile_codegen: Callable[..., Any]) -> int:
    """``bondgraph codegen MODULE:FACTORY --target fmu|fmu-plant [--fmi 2|3] --out DIR``.

    *bg* is the loaded model, *compile_codegen* the CLI's compiler of its ARR set
    (:func:`bondgraph.cli.compile_codegen`, passed in: this module does not import the CLI).

    Examples
    --------
    >>> run_fmu_target  # doctest: +ELLIPSIS
    <function run_fmu_target at ...>
    """
    if not args.dt > 0:
        raise CLIError(f"--dt must be positive, got {args.dt}")
    if args.tau is not None and not args.tau > 0:
        raise CLIError(f"--tau must be positive, got {args.tau}")
    if args.target == "fmu-plant":
        path = write_plant_fmu(bg, args.out, fmi=args.fmi)
        print(f"{bg.name}: the plant as a Model-Exchange FMU (FMI {args.fmi}.0)")
    else:
        arrs = bg.arrs()
        es, est = compile_codegen(arrs, args.tau)
        path = write_arrs_fmu(arrs, es, args.out, est, dt=args.dt, fmi=args.fmi)
        print(f"{arrs.model}: {len(arrs)} ARR(s) as a Co-Simulation FMU (FMI {args.fmi}.0), "
              f"dt = {args.dt:g} s")
    print(path)
    return 0
