"""The bond-graph side of the FMU targets: the ARR set's residual generator with its sensor
bounds as FMU parameters, and what ``bondgraph codegen --target fmu|fmu-plant`` runs.

The rest of :mod:`codegen` knows nothing of bond graphs; this module reads an ARR set
(:class:`bondgraph.arr.ARRSet`) and a graph through their public attributes and imports
:mod:`bondgraph` inside its functions only.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> sorted(sensor_bound_scaling(dc_motor_joint(0.005, 0.01).arrs()).items())[:2]
[('zeta_i', ('bound_i', 0)), ('zeta_i_d1', ('bound_i', 1))]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from codegen.fmu import write_fmu
from codegen.fmu_plant import write_plant_fmu

__all__ = ["run_fmu_target", "sensor_bound_scaling", "write_arrs_fmu"]


def sensor_bound_scaling(arrs: Any) -> dict[str, tuple[str, int]]:
    """``{bound symbol: ("bound_<sensor>", order)}`` for every sensor-bound symbol of *arrs*.

    Each ``zeta_*`` symbol of an ARR stands for a sensor's error bound (order 0) or the
    bound on its k-th derivative (the sensor bound times the filter's noise gain of order
    k); the FMU makes ``bound_<sensor>`` the parameter and these calculated parameters.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> sensor_bound_scaling(dc_motor_joint().arrs())
    {}
    """
    from bondgraph.symbols import SensorBound

    out: dict[str, tuple[str, int]] = {}
    for a in arrs:
        for sym, meaning in a.bounds.items():
            if isinstance(meaning, SensorBound):
                out[str(sym)] = (f"bound_{meaning.sensor}", int(meaning.order))
    return out


def write_arrs_fmu(
    arrs: Any,
    out_dir: str | Path,
    *,
    tau: float | None = None,
    dt: float = 1e-3,
    fmi: int = 2,
) -> Path:
    """The residual-generator FMU of the ARR set *arrs*, as ``bondgraph codegen`` writes it.

    The set is :func:`bondgraph.cli.compile_codegen`'s (the code the C target writes: no
    sampling-bound inputs, ARRs as derived), its inputs the sensors and sources; its
    residuals, bounds and alarms are ``arrs.evaluate(data, method="filter",
    commute=False, sampling_bound=False)``'s.

    Examples
    --------
    >>> import tempfile
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> write_arrs_fmu(dc_motor_joint().arrs(), tempfile.mkdtemp()).name
    'dc_motor_joint.fmu'
    """
    from bondgraph.cli import compile_codegen

    es, est = compile_codegen(arrs, tau)
    present = {p.name for p in es.params}
    scaled = {p: v for p, v in sensor_bound_scaling(arrs).items() if p in present}
    return write_fmu(es, out_dir, est, dt=dt, fmi=fmi, scaled=scaled)


def run_fmu_target(args: argparse.Namespace) -> int:
    """``bondgraph codegen MODULE:FACTORY --target fmu|fmu-plant [--fmi 2|3] --out DIR``.

    Examples
    --------
    >>> run_fmu_target  # doctest: +ELLIPSIS
    <function run_fmu_target at ...>
    """
    from bondgraph.cli import CLIError, load_factory

    if not args.dt > 0:
        raise CLIError(f"--dt must be positive, got {args.dt}")
    if args.tau is not None and not args.tau > 0:
        raise CLIError(f"--tau must be positive, got {args.tau}")
    bg = load_factory(args.model)
    if args.target == "fmu-plant":
        path = write_plant_fmu(bg, args.out, fmi=args.fmi)
        print(f"{bg.name}: the plant as a Model-Exchange FMU (FMI {args.fmi}.0)")
    else:
        arrs = bg.arrs()
        path = write_arrs_fmu(arrs, args.out, tau=args.tau, dt=args.dt, fmi=args.fmi)
        print(f"{arrs.model}: {len(arrs)} ARR(s) as a Co-Simulation FMU (FMI {args.fmi}.0), "
              f"dt = {args.dt:g} s")
    print(path)
    return 0
