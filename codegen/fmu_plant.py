"""State equations ``dx/dt = f(t, x, u, p)``, ``y = h(t, x, u, p)`` as a Model-Exchange FMU
(FMI 2.0): the plant a diagnosis was derived from, for other tools to simulate.

:class:`PlantEquations` holds the equations as sympy expressions; codegen knows nothing of
bond graphs (:func:`bondgraph.fmi.plant_equations` reads them off a bond graph, and
:func:`bondgraph.fmi.write_plant_fmu` builds a graph's plant FMU).

Model Exchange, not Co-Simulation: the importing tool integrates the equations with its own
solver (fmpy with CVode, a Modelica tool with DASSL, ...), as :func:`bondgraph.simulate`
integrates them with LSODA, so that the two agree to the solvers' tolerances and no second
integrator is written in C here.

Variables (:func:`plant_variables`):

* states: the integral-causality energy variables (``local``, ``continuous``, start 0 as in
  ``simulate``; settable before initialisation) and their derivatives ``der(<state>)``;
* inputs: the sources (MSe/MSf signals), and the switchable faults: ``delta_<p>`` added to
  parameter ``p`` (a :class:`~bondgraph.faults.ParameterChange` ``value * factor + delta``
  is ``delta_p = p (factor - 1) + delta``), ``bias_<sensor>`` added to a sensor's report
  (a :class:`~bondgraph.faults.SensorBias`); switch them as inputs, with an event;
* parameters (``fixed``): the model's parameters (nominal values), each sensor's error bound
  ``bound_<sensor>``, and the noise switch ``noise`` (Boolean, default off), its seed
  ``noise_seed`` (Integer) and period ``noise_period`` (s);
* outputs: the sensors' reported values: the true value, plus the bias, plus (with
  ``noise``) a uniform noise in ``[-bound, bound]`` that is constant on each sample
  interval ``[k T, (k+1) T)`` of the noise period ``T``.

The noise is counter based: sample k of sensor j is ``splitmix64`` of the seed, j and k
(no state, so any solver's order of calls gives the same values); its stream is not
numpy's, so a noisy FMU run differs from ``simulate(seed=...)`` sample by sample while
staying within the same bounds.

Controllers are not exported (the inputs are the sources; close the loop in the importing
tool).

Examples
--------
>>> import sympy as sp
>>> x, U, R, L = sp.symbols("x U R L")
>>> rl = PlantEquations("rl", [x], [U - R * x / L], {"i": x / L}, {"U": U},
...                     {"R": 2.0, "L": 0.1}, {"i": 0.01})
>>> [v.name for v in plant_variables(rl)][:4]
['x', 'der(x)', 'U', 'delta_R']
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import sympy as sp

from codegen.ckernel import c_statements
from codegen.fmu_package import (
    FmuError,
    FmuVariable,
    build_fmu_archive,
    check_fmi_version,
    fmi_skeleton,
    model_description,
    new_guid,
    numbered,
)

__all__ = ["PlantEquations", "generate_plant_fmu", "plant_variables", "write_plant_fmu"]


@dataclass(frozen=True)
class PlantEquations:
    """State equations and sensors, the content of a plant FMU.

    Parameters
    ----------
    name : str
        The plant's name; the FMU's model identifier is ``<name>_plant``.
    states : sequence of sympy.Symbol
        The states ``x``, in order (each starts at 0 unless set).
    rhs : sequence of sympy.Expr
        ``dx/dt``, one per state.
    outputs : mapping of str to sympy.Expr
        The sensors' true values ``y`` by sensor name.
    inputs : mapping of str to sympy.Symbol
        The inputs (sources) by name, and the symbol each is in the equations.
    params : mapping of str to float
        Every parameter the equations read, by symbol name, with its nominal value.
    bounds : mapping of str to float
        Each sensor's error bound (0 or absent: exact).
    labels : mapping of str to str
        What each state belongs to (for the descriptions), optional.
    time : sympy.Symbol, optional
        The time symbol, if the equations read it.

    Examples
    --------
    >>> import sympy as sp
    >>> x, U = sp.symbols("x U")
    >>> PlantEquations("lag", [x], [U - x], {"y": x}, {"U": U}, {}).name
    'lag'
    """

    name: str
    states: Sequence[sp.Symbol]
    rhs: Sequence[sp.Expr]
    outputs: Mapping[str, sp.Expr]
    inputs: Mapping[str, sp.Symbol]
    params: Mapping[str, float]
    bounds: Mapping[str, float] = field(default_factory=dict)
    labels: Mapping[str, str] = field(default_factory=dict)
    time: sp.Symbol | None = None

    def __post_init__(self) -> None:
        if len(self.states) != len(self.rhs):
            raise FmuError(f"{self.name}: {len(self.states)} states but {len(self.rhs)} "
                           "right-hand sides")


def plant_variables(plant: PlantEquations) -> list[FmuVariable]:
    """The plant FMU's variables (numbered), in the order of ``modelDescription.xml``.

    Examples
    --------
    >>> import sympy as sp
    >>> x, U = sp.symbols("x U")
    >>> [v.causality for v in plant_variables(
    ...     PlantEquations("lag", [x], [U - x], {"y": x}, {"U": U}, {}))][:3]
    ['local', 'local', 'input']
    """
    params = list(plant.params)
    sensors = list(plant.outputs)
    v: list[FmuVariable] = []
    for x in plant.states:
        v.append(FmuVariable(str(x), "Real", "local", "continuous", start=0.0, initial="exact",
                             description=f"state of {plant.labels.get(str(x), x)}"))
    for x in plant.states:
        v.append(FmuVariable(f"der({x})", "Real", "local", "continuous", derivative=str(x),
                             initial="calculated", description=f"time derivative of {x}"))
    for u in plant.inputs:
        v.append(FmuVariable(u, "Real", "input", "continuous", start=0.0,
                             description=f"source {u}"))
    for p in params:
        v.append(FmuVariable(f"delta_{p}", "Real", "input", "continuous", start=0.0,
                             description=f"fault: added to parameter {p}"))
    for s in sensors:
        v.append(FmuVariable(f"bias_{s}", "Real", "input", "continuous", start=0.0,
                             description=f"fault: added to what sensor {s} reports"))
    for p in params:
        v.append(FmuVariable(p, "Real", "parameter", "fixed", start=float(plant.params[p]),
                             initial="exact",
                             description=f"parameter {p} (nominal value)"))
    for s in sensors:
        bound = float(plant.bounds.get(s) or 0.0)
        v.append(FmuVariable(f"bound_{s}", "Real", "parameter", "fixed", start=bound,
                             initial="exact", description=f"error bound of sensor {s}"))
    v.append(FmuVariable("noise_period", "Real", "parameter", "fixed", start=1e-3,
                         initial="exact", unit="s",
                         description="the noise is constant on intervals of this length"))
    for s in sensors:
        v.append(FmuVariable(s, "Real", "output", "continuous", initial="calculated",
                             description=f"what sensor {s} reports"))
    v.append(FmuVariable("noise_seed", "Integer", "parameter", "fixed", start=0,
                         initial="exact", description="seed of the sensor noise"))
    v.append(FmuVariable("noise", "Boolean", "parameter", "fixed", start=False,
                         initial="exact", description="add bounded uniform sensor noise"))
    return numbered(v)


def generate_plant_fmu(plant: PlantEquations, guid: str | None = None) -> dict[str, str]:
    """``{file name: text}`` of the plant FMU: ``fmu_<name>_plant.c`` and
    ``modelDescription.xml``; the model identifier is ``<name>_plant``.

    Examples
    --------
    >>> import sympy as sp
    >>> x, U = sp.symbols("x U")
    >>> sorted(generate_plant_fmu(PlantEquations("lag", [x], [U - x], {"y": x}, {"U": U}, {})))
    ['fmu_lag_plant.c', 'modelDescription.xml']
    """
    variables = plant_variables(plant)
    name = f"{plant.name}_plant"
    guid = guid or new_guid()
    model = _plant_c(name, variables, plant)
    return {
        f"fmu_{name}.c": fmi_skeleton(name, variables, guid, "me", model,
                                      n_states=len(plant.states)),
        "modelDescription.xml": model_description(
            name, variables, kind="me", guid=guid, stop_time=1.0,
            description=f"{plant.name}: state equations and sensors (bondgraph-fdi)",
        ),
    }


def _plant_c(
    name: str, variables: list[FmuVariable], plant: PlantEquations
) -> tuple[str, str, str]:
    """(includes, instance members, hooks) of the plant FMU."""
    vr = {v.name: v.vr for v in variables}
    n_real = sum(v.type == "Real" for v in variables)
    n_int = sum(v.type == "Integer" for v in variables)
    subs: dict[sp.Symbol, str] = {}
    if plant.time is not None:
        subs[plant.time] = "c->time"
    for k, x in enumerate(plant.states):
        subs[x] = f"c->x[{k}]"
    for u, usym in plant.inputs.items():
        subs[usym] = f"c->r[{vr[u]}]"
    taken = {"c", "dx", "k", "j", "z", "u", "y", "d", "st"}
    exprs = [sp.sympify(e) for e in plant.rhs]
    outs = [sp.sympify(e) for e in plant.outputs.values()]
    # a parameter by its symbol in the equations (any assumptions), matched by name
    for e in [*exprs, *outs]:
        for sym in e.free_symbols:
            if sym.name in plant.params and sym not in subs:
                p = sym.name
                subs[sym] = f"(c->r[{vr[p]}] + c->r[{vr['delta_' + p]}])"
    extra = set().union(*(e.free_symbols for e in exprs)) - set(subs) if exprs else set()
    extra |= set().union(*(e.free_symbols for e in outs)) - set(subs) if outs else set()
    if extra:
        raise FmuError(f"{name}: symbols {sorted(map(str, extra))} are neither states, inputs "
                       "nor parameters")
    rhs = c_statements(exprs, subs, [f"dx[{k}]" for k in range(len(exprs))], taken, "    ")
    ys = c_statements(outs, subs, [f"y[{k}]" for k in range(len(outs))], taken, "    ")
    n_y = max(1, len(outs))
    seed = f"c->i[{vr['noise_seed'] - n_real}]"
    noise_on = f"c->b[{vr['noise'] - n_real - n_int}]"
    publish = []
    for j, s in enumerate(plant.outputs):
        publish.append(
            f"    c->r[{vr[s]}] = y[{j}] + c->r[{vr['bias_' + s]}]"
            f" + ({noise_on} ? noise_(c, {seed}, {j}, c->r[{vr['bound_' + s]}]) : 0.0);"
        )
    state_copy = [f"    c->r[{vr[str(x)]}] = c->x[{k}];" for k, x in enumerate(plant.states)]
    der_copy = [f"    c->r[{vr[f'der({x})']}] = d[{k}];" for k, x in enumerate(plant.states)]
    init_x = [f"    c->x[{k}] = c->r[{vr[str(x)]}];" for k, x in enumerate(plant.states)]
    start = [f"    c->r[{v.vr}] = {float(v.start)!r};"
             for v in variables if v.type == "Real" and v.start is not None]
    start += [f"    c->i[{v.vr - n_real}] = {int(v.start or 0)};"
              for v in variables if v.type == "Integer"]
    start += [f"    c->b[{v.vr - n_real - n_int}] = {int(bool(v.start))};"
              for v in variables if v.type == "Boolean"]
    start += [f"    c->x[{k}] = 0.0;" for k in range(len(plant.states))]
    checks = []
    for p in plant.params:
        checks.append(f"    if (!isfinite(c->r[{vr[p]}])) {{ log_text(c, "
                      f"\"{name}: parameter is not finite: \", \"{p}\"); return ST_ERROR; }}")
    nx = max(1, len(plant.states))
    nl = "\n"
    hooks = f"""
static uint64_t splitmix_(uint64_t z)
{{
    z += 0x9E3779B97F4A7C15ULL;
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ULL;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBULL;
    return z ^ (z >> 31);
}}

/* the noise of sensor j on the sample interval of the current time: uniform in [-b, b] */
static double noise_(Instance *c, int seed, int j, double bound)
{{
    const double T = c->r[{vr['noise_period']}];
    const double kf = floor(c->time / T + 1e-9);
    const uint64_t k = (uint64_t)(int64_t)kf;
    const uint64_t z = splitmix_(splitmix_(splitmix_((uint64_t)(uint32_t)seed) ^ (uint64_t)j) ^ k);
    const double u = (double)(z >> 11) * (1.0 / 9007199254740992.0);
    return bound * (2.0 * u - 1.0);
}}

static void model_start(Instance *c)
{{
{nl.join(start)}
}}

static status_t model_exit_init(Instance *c)
{{
{nl.join(checks)}
    if (!(c->r[{vr['noise_period']}] > 0.0)) {{
        log_error(c, "{name}: noise_period must be positive, got %g",
                  c->r[{vr['noise_period']}], 0.0);
        return ST_ERROR;
    }}
{nl.join(init_x)}
    return ST_OK;
}}

static status_t rhs_(Instance *c, double *dx)
{{
{nl.join(rhs)}
    for (int k = 0; k < {len(exprs)}; ++k)
        if (!isfinite(dx[k])) {{
            log_error(c, "{name}: the state derivatives are not finite at t = %g", c->time,
                      0.0);
            return ST_ERROR;
        }}
    return ST_OK;
}}

static status_t model_derivatives(Instance *c, double *dx)
{{
    return rhs_(c, dx);
}}

static status_t model_outputs(Instance *c)
{{
    double y[{n_y}], d[{nx}];
    status_t st = rhs_(c, d);
    if (st != ST_OK) return st;
{nl.join(ys)}
{nl.join(state_copy)}
{nl.join(der_copy)}
{nl.join(publish)}
    return ST_OK;
}}
"""
    return "#include <stdint.h>", "", hooks


def write_plant_fmu(plant: PlantEquations, out_dir: str | Path, *, fmi: int = 2) -> Path:
    """Build ``<out_dir>/<name>_plant.fmu``, the Model-Exchange FMU of *plant*.

    Needs gcc and fmpy (the FMI headers).  Only FMI 2.0 is built (*fmi* 3 raises
    :class:`~codegen.fmu_package.FmuError`).  For a bond graph:
    :func:`bondgraph.fmi.write_plant_fmu`.

    Examples
    --------
    >>> import sympy as sp, tempfile
    >>> x, U = sp.symbols("x U")
    >>> lag = PlantEquations("lag", [x], [U - x], {"y": x}, {"U": U}, {})
    >>> write_plant_fmu(lag, tempfile.mkdtemp()).name
    'lag_plant.fmu'
    """
    check_fmi_version(fmi, f"{plant.name} plant", versions=(2,))
    files = generate_plant_fmu(plant)
    xml = files.pop("modelDescription.xml")
    name = f"{plant.name}_plant"
    return build_fmu_archive(name, Path(out_dir) / f"{name}.fmu", xml, files)
