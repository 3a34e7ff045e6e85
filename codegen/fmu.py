"""The residual generator as a Co-Simulation FMU (FMI 2.0), built on the generated C state
machine (:mod:`codegen.c`: ``<name>_init``, ``<name>_step``).

:func:`generate_fmu` returns the FMU's sources and ``modelDescription.xml``,
:func:`write_fmu` builds ``<name>.fmu`` (gcc, :func:`codegen.fmu_package.build_fmu_archive`).

Variables (value references: the Reals first, then the Integers, then the Booleans):

* inputs (Real, continuous): the raw signals of the set, in the order of the C header
  (``exprset.signals``);
* parameters (Real, ``variability="fixed"``, settable until ``fmi2ExitInitializationMode``):
  every parameter of the set (nominal values, deviations ``Delta_*``), the filter time
  constant ``tau``, the sample time ``dt``, and, for the parameters named in *scaled*, their
  base values (e.g. a sensor's error bound), the scaled ones becoming calculated parameters
  ``base * gain_k / tau^k`` (the filter's noise gain of order k);
* outputs (discrete): every output of the set in the order of the step vector
  (:func:`codegen._source.step_layout`: residuals, lows, highs, then the others), the alarm
  flags ``alarm_<ARR>`` (Boolean), and the verdict: ``alarm_count`` (how many alarms are
  raised) and ``first_alarm`` (1 + the index of the first raised alarm in alarm order, 0
  when none) (Integers).

Timing: a sample is taken at ``fmi2ExitInitializationMode`` (the inputs at the start
time; the outputs then are the residuals of that sample, the state not advanced) and at
the start of every ``fmi2DoStep(t, h)``: the outputs after the step (at ``t + h``) are the
residuals of the sample taken at ``t``.  ``h`` must be ``dt`` (relative 1e-9), otherwise
``fmi2Error`` with a logged message; a non-finite input is ``fmi2Error`` too (the C's return
code -2), and the instance is then in its error state.

How parameters reach the C: the generated C inlines the set's parameters, so the FMU
compiles a set in which every parameter is an unfiltered raw signal of its own (fed the
parameter's value at every sample) and every derivative symbol of order k is multiplied by
``(tau0/tau)^k`` (``tau0`` the filter's time constant at generation; the filter's
coefficients are recomputed for ``tau`` at initialisation), so that ``tau`` is a parameter
as well.  At the generation values the factor is exactly 1.

Examples
--------
>>> import sympy as sp
>>> from codegen.expressions import ExpressionSet
>>> x, dx, k = sp.symbols("x dx k")
>>> es = ExpressionSet("osc", {"r": dx + k * x}, {"x": [x, dx]}, {k: 3.0})
>>> files = generate_fmu(es, dt=1e-3)
>>> sorted(files)
['fmu_osc.c', 'modelDescription.xml', 'osc.c', 'osc.h']
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import sympy as sp

from codegen._source import default_filter, step_layout
from codegen.c import generate_c
from codegen.errors import ExpressionError
from codegen.expressions import ExpressionSet
from codegen.filters import StateVariableFilter
from codegen.fmu_fmi3 import fmi3_skeleton, model_description3
from codegen.fmu_package import (
    FmuError,
    FmuVariable,
    build_fmu_archive,
    c_string,
    check_fmi_version,
    fmi_skeleton,
    model_description,
    new_guid,
    numbered,
)

__all__ = ["FMU_TARGETS", "fmu_exprset", "generate_fmu", "write_fmu"]

#: The FMU targets of ``bondgraph codegen --target``.
FMU_TARGETS = ("fmu", "fmu-plant")


def _free_name(base: str, taken: set[str]) -> str:
    name = base
    while name in taken:
        name += "_"
    return name


def fmu_exprset(exprset: ExpressionSet, filt: StateVariableFilter) -> tuple[ExpressionSet, str]:
    """The set the FMU's C is generated from, and the name of its ``tau0/tau`` input.

    Every parameter of *exprset* becomes an unfiltered raw signal (after the set's own
    signals, in parameter order), every derivative symbol of order k is multiplied by
    ``ratio^k``, ``ratio`` (the returned name) an unfiltered raw signal fed ``tau0/tau``.

    Examples
    --------
    >>> import sympy as sp
    >>> x, dx, k = sp.symbols("x dx k")
    >>> es, ratio = fmu_exprset(ExpressionSet("o", {"r": dx + k * x}, {"x": [x, dx]}, {k: 3.0}),
    ...                         StateVariableFilter(0.01, 2))
    >>> list(es.signals), ratio, es.expressions["r"]
    (['x', 'k', 'tau_ratio'], 'tau_ratio', dx*tau_ratio + k*x)
    """
    taken = {s.name for s in exprset.symbols} | {p.name for p in exprset.params}
    taken |= set(exprset.names) | set(exprset.signals)
    ratio = _free_name("tau_ratio", taken)
    rsym = sp.Symbol(ratio)
    sub = {}
    for syms in exprset.signals.values():
        for k, s in enumerate(syms[1:], start=1):
            sub[s] = s * rsym**k
    exprs = {n: e.xreplace(sub) for n, e in exprset.expressions.items()}
    signals = dict(exprset.signals)
    for p in exprset.params:
        if p.name in signals:  # pragma: no cover - ExpressionSet refuses it already
            raise ExpressionError(f"{exprset.name}: parameter {p} has the name of a signal")
        signals[p.name] = (p,)
    signals[ratio] = (rsym,)
    unfiltered = (*exprset.unfiltered, *(p.name for p in exprset.params), ratio)
    es = ExpressionSet(
        exprset.name, exprs, signals, {}, exprset.description, dict(exprset.startup),
        dict(exprset.alarms), exprset.alarm_rtol, unfiltered,
    )
    upper = [s.upper() for s in es.signals]
    dup = sorted({s for s in es.signals if upper.count(s.upper()) > 1})
    if dup:
        raise ExpressionError(
            f"{exprset.name}: signals and parameters {dup} differ only in case (their C macros "
            "would clash)"
        )
    return es, ratio


def _variables(
    exprset: ExpressionSet,
    filt: StateVariableFilter,
    dt: float,
    scaled: Mapping[str, tuple[str, int]],
    fmi: int = 2,
) -> tuple[list[FmuVariable], dict[str, tuple[str, float, int]]]:
    """The FMU's variables and, per scaled parameter, (its base, gain * tau^k, k)."""
    params = {p.name: v for p, v in exprset.params.items()}
    for p, (_base, k) in scaled.items():
        if p not in params:
            raise FmuError(f"{exprset.name}: scaled parameter {p!r} is not a parameter of the set")
        if not isinstance(k, int) or k < 0 or k >= filt.order:
            raise FmuError(f"{exprset.name}: scaled parameter {p!r}: order {k!r} not in the filter")
    factors: dict[str, tuple[str, float, int]] = {}
    bases: dict[str, float] = {}
    for p, (base, k) in scaled.items():
        gain = filt.noise_gain(k)
        factors[p] = (base, gain * filt.tau**k, k)
        value = params[p] / gain
        if base in bases and abs(bases[base] - value) > 1e-12 * max(1.0, abs(value)):
            raise FmuError(f"{exprset.name}: base {base!r} of scaled parameters has two values")
        bases.setdefault(base, value)
    taken = set(exprset.signals) | set(params) | set(exprset.names)
    for name in ("tau", "dt", *bases, "alarm_count", "first_alarm", "time"):
        if name in taken:
            raise FmuError(f"{exprset.name}: FMU variable {name!r} is also a signal or output")
    v: list[FmuVariable] = []
    if fmi == 3:  # FMI 3.0 requires the independent variable: value reference 0
        v.append(FmuVariable("time", "Real", "independent", "continuous",
                             description="simulation time", unit="s"))
    for s in exprset.signals:
        v.append(FmuVariable(s, "Real", "input", "continuous", start=0.0,
                             description=f"raw signal {s}"))
    for p, val in params.items():
        if p in factors:
            continue
        v.append(FmuVariable(p, "Real", "parameter", "fixed", start=val, initial="exact",
                             description=f"parameter {p}"))
    for base, val in bases.items():
        v.append(FmuVariable(base, "Real", "parameter", "fixed", start=val, initial="exact",
                             description="base of the scaled parameters "
                             + ", ".join(p for p, f in factors.items() if f[0] == base)))
    v.append(FmuVariable("tau", "Real", "parameter", "fixed", start=filt.tau, initial="exact",
                         unit="s", description="time constant of the derivative filter"))
    v.append(FmuVariable("dt", "Real", "parameter", "fixed", start=dt, initial="exact",
                         unit="s", description="sample time: the communication step size"))
    for p, (base, _g, k) in factors.items():
        v.append(FmuVariable(p, "Real", "calculatedParameter", "fixed", initial="calculated",
                             description=f"{base} times the filter's noise gain of order {k}"))
    alarms = list(exprset.alarms)
    for kind, n in step_layout(exprset):
        if kind == "output":
            v.append(FmuVariable(n, "Real", "output", "discrete", initial="calculated",
                                 description=f"output {n} of the last sample"))
    for a in alarms:
        v.append(FmuVariable(f"alarm_{a}", "Boolean", "output", "discrete", initial="calculated",
                             description=f"alarm {a}: {exprset.alarms[a][0]} outside its bounds"))
    if alarms:
        v.append(FmuVariable("alarm_count", "Integer", "output", "discrete",
                             initial="calculated", description="how many alarms are raised"))
        v.append(FmuVariable("first_alarm", "Integer", "output", "discrete",
                             initial="calculated",
                             description="1 + index of the first raised alarm, 0 if none"))
    return numbered(v), factors


def generate_fmu(
    exprset: ExpressionSet,
    estimator: StateVariableFilter | None = None,
    *,
    dt: float = 1e-3,
    scaled: Mapping[str, tuple[str, int]] | None = None,
    guid: str | None = None,
    fmi: int = 2,
) -> dict[str, str]:
    """The sources and ``modelDescription.xml`` of the residual generator's FMU.

    Parameters
    ----------
    exprset : ExpressionSet
        The residual generator (e.g. :func:`bondgraph.cli.compile_codegen`, or the set of
        :func:`bondgraph.evaluation.raw_inputs`).
    estimator : StateVariableFilter, optional
        The derivative filter (default as :func:`codegen.generate_target`).
    dt : float
        The default sample time (the parameter ``dt``, the default experiment's step).
    scaled : mapping of str to (str, int), optional
        Parameters that are a base value times the filter's noise gain of order k (the
        sensor bounds of derivative order k): ``{parameter: (base name, k)}``.
    guid : str, optional
        The FMU's GUID (FMI 3.0: instantiation token; default: a fresh one).
    fmi : {2, 3}
        The FMI version: the same model C, the FMI functions and model description of
        FMI 2.0 or of FMI 3.0 (Reals as Float64, Integers as Int32).

    Returns
    -------
    dict of str to str
        ``{file name: text}``: ``<name>.h``, ``<name>.c``, ``fmu_<name>.c`` and
        ``modelDescription.xml``.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> files = generate_fmu(ExpressionSet("sq", {"y": x**2}, {"x": [x]}))
    >>> 'name="y"' in files["modelDescription.xml"]
    True
    """
    if not (dt > 0):
        raise FmuError(f"{exprset.name}: dt must be positive, got {dt}")
    check_fmi_version(fmi, exprset.name)
    filt = default_filter(exprset, estimator)
    scaled = dict(scaled or {})
    variables, factors = _variables(exprset, filt, dt, scaled, fmi)
    ces, ratio = fmu_exprset(exprset, filt)
    files = generate_c(ces, filt)
    guid = guid or new_guid()
    model = _model_c(exprset, ces, ratio, variables, factors)
    name = exprset.name
    what = f"{name}: residuals, thresholds and alarms (bondgraph-fdi)"
    if fmi == 3:
        files[f"fmu_{name}.c"] = fmi3_skeleton(name, variables, guid, model)
        files["modelDescription.xml"] = model_description3(
            name, variables, token=guid, step_size=dt, description=what
        )
        return files
    files[f"fmu_{name}.c"] = fmi_skeleton(name, variables, guid, "cs", model)
    files["modelDescription.xml"] = model_description(
        name, variables, kind="cs", guid=guid, step_size=dt, description=what
    )
    return files


def _model_c(
    exprset: ExpressionSet,
    ces: ExpressionSet,
    ratio: str,
    variables: list[FmuVariable],
    factors: Mapping[str, tuple[str, float, int]],
) -> tuple[str, str, str]:
    """(includes, instance members, hooks) of the residual generator's FMU."""
    n = exprset.name
    P = n.upper()
    vr = {v.name: v.vr for v in variables}
    n_real = sum(v.type == "Real" for v in variables)
    n_int = sum(v.type == "Integer" for v in variables)
    members = "\n".join([
        f"    {n}_state s;",
        f"    double raw[{P}_N_RAW];",
        "    int started;  /* 0 until the first doStep */",
    ])
    start = [f"    c->r[{v.vr}] = {float(v.start)!r};"
             for v in variables if v.type == "Real" and v.start is not None]
    fill = []
    for j, s in enumerate(ces.signals):
        if s == ratio:
            fill.append(f"    c->raw[{j}] = {P}_FILTER_TAU / c->r[{vr['tau']}];")
        else:
            fill.append(f"    c->raw[{j}] = c->r[{vr[s]}];")
    derived = []
    for p, (base, g, k) in factors.items():
        derived.append(
            f"    c->r[{vr[p]}] = c->r[{vr[base]}] * {g!r} / pow(c->r[{vr['tau']}], {k});"
        )
    signal_names = ", ".join(c_string(s) for s in ces.signals)
    layout = step_layout(exprset)
    outs = []
    alarms = list(exprset.alarms)
    for k, (kind, name) in enumerate(layout):
        if kind == "output":
            outs.append(f"    c->r[{vr[name]}] = out[{k}];")
        else:
            j = alarms.index(name)
            b = vr[f"alarm_{name}"] - n_real - n_int
            outs += [
                f"    c->b[{b}] = out[{k}] != 0.0;",
                f"    if (out[{k}] != 0.0) {{ ++count; if (!first) first = {j + 1}; }}",
            ]
    if alarms:
        outs += [f"    c->i[{vr['alarm_count'] - n_real}] = count;",
                 f"    c->i[{vr['first_alarm'] - n_real}] = first;"]
    else:
        outs += ["    (void)count;", "    (void)first;"]
    hooks = f"""
static const char *const raw_names_[] = {{{signal_names}}};

static void model_start(Instance *c)
{{
{chr(10).join(start)}
    c->started = 0;
}}

/* the raw vector of the C state machine: the inputs, the parameters, tau0/tau */
static void fill_raw_(Instance *c)
{{
{chr(10).join(fill)}
}}

static void publish_(Instance *c, const double *out)
{{
    int count = 0, first = 0;
{chr(10).join(outs)}
}}

/* -2 of init or step: name the raw signal (input or parameter) that is not finite */
static status_t not_finite_(Instance *c, const char *when)
{{
    for (int j = 0; j < {P}_N_RAW; ++j)
        if (!isfinite(c->raw[j])) {{
            char msg[256];
            snprintf(msg, sizeof msg, "{n}: %s: %s is not finite (%g) at t = %g", when,
                     raw_names_[j], c->raw[j], c->time);
            log_text(c, "", msg);
            return ST_ERROR;
        }}
    log_text(c, "{n}: a raw sample is not finite at ", when);
    return ST_ERROR;
}}

/* init on the current inputs: the filter at steady state, the coefficients for tau */
static status_t start_filter_(Instance *c)
{{
    const double dt = c->r[{vr['dt']}], tau = c->r[{vr['tau']}];
    if (!(dt > 0.0 && tau > 0.0 && dt / tau <= 700.0)) {{
        log_error(c, "{n}: dt = %g and tau = %g must be positive with dt/tau <= 700", dt, tau);
        return ST_ERROR;
    }}
    fill_raw_(c);
    const int rc = {n}_init(&c->s, dt * {P}_FILTER_TAU / tau, c->raw);
    if (rc == -2) return not_finite_(c, "initialisation");
    if (rc != 0) {{
        log_error(c, "{n}: the filter cannot be discretised for dt = %g, tau = %g", dt, tau);
        return ST_ERROR;
    }}
    return ST_OK;
}}

static status_t model_exit_init(Instance *c)
{{
{chr(10).join(derived)}
    status_t st = start_filter_(c);
    if (st != ST_OK) return st;
    /* the outputs at the start time: the first sample, the state not advanced */
    {n}_state peek = c->s;
    double out[{P}_N_OUT];
    if ({n}_step(&peek, c->raw, out) != 0) return not_finite_(c, "initialisation");
    publish_(c, out);
    return ST_OK;
}}

static status_t model_do_step(Instance *c, double t, double h)
{{
    const double dt = c->r[{vr['dt']}];
    if (!(fabs(h - dt) <= 1e-9 * dt)) {{
        log_error(c, "{n}: the communication step size %.17g is not the sample time "
                  "dt = %.17g (one step per sample)", h, dt);
        return ST_ERROR;
    }}
    c->time = t;
    fill_raw_(c);
    if (!c->started) {{
        int same = 1;
        for (int j = 0; j < {P}_N_RAW; ++j) same &= c->raw[j] == c->s.raw0[j];
        if (!same) {{  /* the inputs changed after initialisation: start on them */
            status_t st = start_filter_(c);
            if (st != ST_OK) return st;
        }}
        c->started = 1;
    }}
    double out[{P}_N_OUT];
    const int rc = {n}_step(&c->s, c->raw, out);
    if (rc == -2) return not_finite_(c, "doStep");
    if (rc != 0) {{
        log_error(c, "{n}: the state machine returned %g at t = %g", (double)rc, t);
        return ST_ERROR;
    }}
    publish_(c, out);
    return ST_OK;
}}
"""
    return f'#include "{n}.h"', members, hooks


def write_fmu(
    exprset: ExpressionSet,
    out_dir: str | Path,
    estimator: StateVariableFilter | None = None,
    *,
    dt: float = 1e-3,
    fmi: int = 2,
    scaled: Mapping[str, tuple[str, int]] | None = None,
) -> Path:
    """Build ``<out_dir>/<name>.fmu``, the residual generator's Co-Simulation FMU.

    Parameters as :func:`generate_fmu`; *fmi* is the FMI version, 2 or 3.  Needs gcc and
    fmpy (the FMI headers).

    Returns
    -------
    Path
        The ``.fmu`` file.

    Examples
    --------
    >>> import sympy as sp, tempfile
    >>> x = sp.Symbol("x")
    >>> write_fmu(ExpressionSet("sq", {"y": x**2}, {"x": [x]}), tempfile.mkdtemp()).name
    'sq.fmu'
    """
    files = generate_fmu(exprset, estimator, dt=dt, scaled=scaled, fmi=fmi)
    xml = files.pop("modelDescription.xml")
    return build_fmu_archive(exprset.name, Path(out_dir) / f"{exprset.name}.fmu", xml, files,
                             fmi=fmi)
