"""C99 source for an expression set: loops over arrays, a state machine, and the filter.

:func:`generate_c` returns ``<name>.h`` and ``<name>.c`` (libm only, no allocation, no
globals):

``int <name>_eval(size_t n_, const double *<sym>..., double *<out>...)``
    The expressions on samples of the signal symbols (derivatives already known).
``int <name>_filter(size_t n_, double dt, const double *raw_<signal>..., double *<sym>...)``
    The state-variable filter: every signal symbol from the raw samples.
``int <name>_eval_raw(size_t n_, double dt, const double *raw_<signal>..., double *<out>...)``
    Both at once, one sample at a time (no scratch arrays).
``<name>_state``, ``<name>_init``, ``<name>_step``, ``<name>_run``
    The same as a state machine for streaming: ``_init(s, dt, raw0)`` starts the filters
    at steady state on the first raw samples, ``_step(s, raw, out)`` takes one sample of
    every raw signal (the first call: the sample given to ``_init``) and writes the output
    vector (residuals, lower bounds, upper bounds, alarm flags, then the other outputs;
    :func:`codegen._source.step_layout`), ``_run(s, n_, raw_<signal>..., <out>...,
    alarm_<alarm>...)`` steps through arrays.  ``_eval_raw`` is ``_init`` and ``_run``.

Return codes: 0; -1 for a bad ``dt`` (not positive, or ``dt/tau > 700``); -2 for a raw
sample that is not finite (the state is left at the last good sample); -3 when the first
``_step`` is not given the samples of ``_init``.  The expressions are printed by sympy's
C99 printer after CSE across all of them.

Examples
--------
>>> import sympy as sp
>>> x, k = sp.symbols("x k")
>>> es = ExpressionSet("gain", {"y": k * x}, {"x": [x]}, {k: 2.0})
>>> sorted(generate_c(es))
['gain.c', 'gain.h']
"""

from __future__ import annotations

from pathlib import Path

from codegen._source import (
    TargetNames,
    header_lines,
    output_weights,
    step_layout,
    step_layout_lines,
    target_names,
    write_files,
)
from codegen.ckernel import c_kernel_source, c_statements
from codegen.errors import ExpressionError
from codegen.expressions import ExpressionSet
from codegen.filters import StateVariableFilter

__all__ = ["c_kernel_source", "generate_c", "write_c"]

#: Return codes of the generated functions, as the header documents them.
RETURN_CODES = {
    0: "success",
    -1: "dt not positive or dt/tau > 700",
    -2: "a raw sample is not finite (NaN or inf); the state stays at the last good sample",
    -3: "the first step was not given the raw samples of init",
}


def _coefficients_function(name: str) -> list[str]:
    """C source of the filter's discretisation, ``<name>_filter_coefficients``."""
    P = name.upper()
    return [
        f"int {name}_filter_coefficients(double dt, double Ad[{P}_FILTER_ORDER][{P}_FILTER_ORDER],",
        f"        double b0[{P}_FILTER_ORDER], double b1[{P}_FILTER_ORDER])",
        "{",
        f"    const double a = dt / {P}_FILTER_TAU;",
        "    if (!(a > 0.0 && a <= 700.0)) return -1;",
        "    const double e = exp(-a);",
        f"    double c[{P}_FILTER_ORDER];",
        "    c[0] = e;",
        f"    for (int d = 1; d < {P}_FILTER_ORDER; ++d) c[d] = c[d - 1] * a / d;",
        f"    for (int i = 0; i < {P}_FILTER_ORDER; ++i)",
        f"        for (int j = 0; j < {P}_FILTER_ORDER; ++j) Ad[i][j] = j <= i ? c[i - j] : 0.0;",
        "    /* positive series: b0[i] = e sum_{m>i} a^m/m! (i+1)/(m+1), b1[i] ... (m-i)/(m+1) */",
        f"    for (int i = 0; i < {P}_FILTER_ORDER; ++i) {{",
        "        double term = e;",
        "        for (int m = 1; m <= i + 1; ++m) term *= a / m;",
        "        double s0 = 0.0, s1 = 0.0;",
        "        for (int m = i + 1;; ++m) {",
        "            if (m > i + 1) term *= a / m;",
        "            s0 += term * (i + 1.0) / (m + 1.0);",
        "            s1 += term * (double)(m - i) / (m + 1.0);",
        "            if ((m > a && term < 1e-17 * (s0 + s1)) || m > 100000) break;",
        "        }",
        "        b0[i] = s0;",
        "        b1[i] = s1;",
        "    }",
        "    return 0;",
        "}",
        "",
    ]


def _lag_function(name: str) -> list[str]:
    """The one-sample step of a lag chain, its coefficients read from the state."""
    P = name.upper()
    return [
        f"static void {name}_lag_step(const {name}_state *s, double *x, double u_prev, double u)",
        "{",
        f"    double xn[{P}_FILTER_ORDER];",
        f"    for (int i = 0; i < {P}_FILTER_ORDER; ++i) {{",
        "        double v = s->b0[i] * u_prev + s->b1[i] * u;",
        "        for (int l = 0; l < i; ++l) v += s->Ad[i][l] * x[l];",
        "        xn[i] = s->Ad[i][i] * x[i] + v;",
        "    }",
        f"    for (int i = 0; i < {P}_FILTER_ORDER; ++i) x[i] = xn[i];",
        "}",
        "",
    ]


def _outputs_of_states(filt: StateVariableFilter, state: str, k: int) -> str:
    terms, scale = output_weights(filt, k)
    s = " + ".join(f"({w!r}) * {state}[{j}]" for j, w in terms)
    return f"({s}) * {scale!r}" if k else s


def _loop_function(signature: str, before: list[str], body: list[str]) -> list[str]:
    """A generated function: *before*, then *body* in the loop over the samples; returns 0."""
    loop = ["    for (size_t k_ = 0; k_ < n_; ++k_) {", *body, "    }"]
    return [signature, "{", *before, *loop, "    return 0;", "}", ""]


def _signatures(names: TargetNames, alarms: list[str]) -> dict[str, str]:
    n, syms, raws, outs = names.name, names.syms, names.raws, names.outs
    cin = [f"const double *{r}" for r in raws]
    ev = ", ".join(
        ["size_t n_"] + [f"const double *{s}" for s in syms] + [f"double *{o}" for o in outs]
    )
    fi = ", ".join(["size_t n_", "double dt", *cin] + [f"double *{s}" for s in syms])
    er = ", ".join(["size_t n_", "double dt", *cin] + [f"double *{o}" for o in outs])
    run = ", ".join(
        [f"{n}_state *s", "size_t n_", *cin] + [f"double *{o}" for o in outs]
        + [f"unsigned char *alarm_{a}" for a in alarms]
    )
    return {
        "eval": f"int {n}_eval({ev})",
        "filter": f"int {n}_filter({fi})",
        "eval_raw": f"int {n}_eval_raw({er})",
        "init": f"int {n}_init({n}_state *s, double dt, const double *raw0)",
        "step": f"int {n}_step({n}_state *s, const double *raw, double *out)",
        "run": f"int {n}_run({run})",
    }


def _state_header(exprset: ExpressionSet, n_startup: int) -> list[str]:
    """The header's macros and the typedef of the state."""
    name = exprset.name
    P = name.upper()
    layout = step_layout(exprset)
    lines = [
        f"#define {P}_N_RAW {len(exprset.signals)}",
        f"#define {P}_N_ALARMS {len(exprset.alarms)}",
        f"#define {P}_N_OUT {len(layout)}",
        "/* raw[] of init and step: the raw signals in this order */",
    ]
    lines += [f"#define {P}_RAW_{s.upper()} {k}" for k, s in enumerate(exprset.signals)]
    lines.append("/* out[] of step: the outputs and alarm flags at these indices */")
    lines += [
        f"#define {P}_OUT_{'ALARM_' if kind == 'alarm' else ''}{n.upper()} {k}"
        for k, (kind, n) in enumerate(layout)
    ]
    lines += [
        "",
        "/* The state of the streaming evaluation: fixed size, no pointers; copy it freely. */",
        "typedef struct {",
        f"    double Ad[{P}_FILTER_ORDER][{P}_FILTER_ORDER];  /* the discretised filter */",
        f"    double b0[{P}_FILTER_ORDER], b1[{P}_FILTER_ORDER];",
        f"    double x[{P}_N_RAW][{P}_FILTER_ORDER];  /* the lag chain of every raw signal */",
        f"    double u[{P}_N_RAW];  /* the last raw samples */",
        f"    double raw0[{P}_N_RAW];  /* the first raw samples */",
        f"    double x_step[{P}_FILTER_ORDER];  /* the chain on a unit step: start-up decay */",
    ]
    if n_startup:
        lines.append(
            f"    double st[{n_startup}];  /* outputs on raw0, derivatives zero (start-up) */"
        )
    lines += [
        "    size_t k;  /* samples stepped since init */",
        f"}} {name}_state;",
        "",
    ]
    return lines


def generate_c(
    exprset: ExpressionSet, estimator: StateVariableFilter | None = None
) -> dict[str, str]:
    """The text of ``<name>.h`` and ``<name>.c`` for *exprset*.

    The header declares the functions, ``<NAME>_FILTER_ORDER`` and ``<NAME>_FILTER_TAU``
    of the filter *estimator* carried (default as :func:`codegen._source.default_filter`),
    the state ``<name>_state`` and the layout of the step's input and output vectors
    (``<NAME>_RAW_<SIGNAL>``, ``<NAME>_OUT_<OUTPUT>``, ``<NAME>_OUT_ALARM_<ALARM>``).
    ``{file name: text}``, as :func:`codegen.generate_target` returns it.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> src = generate_c(ExpressionSet("sq", {"y": x**2}, {"x": [x]}))
    >>> "y[k_] = (x[k_]*x[k_]);" in src["sq.c"]
    True
    """
    names = target_names(exprset, estimator)
    filt, name, _, raws, _ = names
    P = name.upper()
    used = {s.name for s in exprset.symbols} | set(exprset.names) | {p.name for p in exprset.params}
    alarms = list(exprset.alarms)
    # Locals of the generated functions, and the libm functions they call.
    local = set(raws) | {"Ad", "b0", "b1", "j_", "k_", "n_", "s", "raw", "raw0", "out"}
    local |= {"o_", "u_", "l_", "rc_", "tol_", "phi_", "i_", "d_"}
    local |= {"isfinite", "NULL"} | {f"alarm_{a}" for a in alarms}
    local |= {"exp", "fabs", "pow", "sqrt", "sin", "cos", "tan", "log", "fmax", "fmin"}
    clash = used & local
    if clash:
        raise ExpressionError(
            f"names {sorted(clash)} clash with locals or functions of the generated C"
        )
    sig = _signatures(names, alarms)
    codes = [f"  {k}: {v}" for k, v in RETURN_CODES.items()]
    head = header_lines(exprset, filt, [v + ";" for v in sig.values()])
    head += [*step_layout_lines(exprset), "Return codes:", *codes]
    comment = ["/*"] + [f" * {h}".rstrip() for h in head] + [" */"]

    bound = list(exprset.bound_expressions().values())
    syms = exprset.symbols
    taken = used | local
    index = {o: k for k, o in enumerate(exprset.names)}
    states = {s: f"s->x[{j}]" for j, s in enumerate(exprset.signals)}

    # the start-up term (see ExpressionSet.startup): the outputs on the first raw samples
    # with every derivative zero, kept in the state, and phi = 1 - F[step] from x_step
    used_st = sorted({n for r, a, _ in exprset.startup.values() for n in (r, a)}, key=index.get)
    st_index = {o: k for k, o in enumerate(used_st)}
    first = {}
    for j, ssyms in enumerate(exprset.signals.values()):
        first[ssyms[0]] = f"raw0[{j}]"
        for sym in ssyms[1:]:
            first[sym] = "0.0"
    init_st = c_statements(
        [bound[index[o]] for o in used_st], first, [f"s->st[{st_index[o]}]" for o in used_st],
        taken, "    ",
    ) if used_st else []

    h = [
        *comment,
        f"#ifndef {P}_H",
        f"#define {P}_H",
        "",
        "#include <stddef.h>",
        "",
        f"#define {P}_N_OUTPUTS {len(exprset.names)}",
        f"#define {P}_FILTER_ORDER {filt.order}",
        f"#define {P}_FILTER_TAU {filt.tau!r}",
        *_state_header(exprset, len(used_st)),
        "/* The expressions on samples of the signal symbols; returns 0. */",
        sig["eval"] + ";",
        "/* The derivative filter on raw samples; returns 0, or -1 for a bad dt. */",
        sig["filter"] + ";",
        "/* Filter and expressions in one pass (init, then run); 0, -1 or -2. */",
        sig["eval_raw"] + ";",
        "/* Start at steady state on the first raw samples raw0[N_RAW]; 0, -1 or -2. */",
        sig["init"] + ";",
        "/* One sample raw[N_RAW] (the first: raw0 again) into out[N_OUT]; 0, -2 or -3. */",
        sig["step"] + ";",
        "/* n_ samples of arrays from s on; alarm flags 0/1 (NULL: not written); 0, -2, -3. */",
        sig["run"] + ";",
        "/* The discretised filter x[k+1] = Ad x[k_] + b0 y[k_] + b1 y[k+1]; 0 or -1. */",
        f"int {name}_filter_coefficients(double dt, double Ad[{P}_FILTER_ORDER]"
        f"[{P}_FILTER_ORDER], double b0[{P}_FILTER_ORDER], double b1[{P}_FILTER_ORDER]);",
        "",
        f"#endif /* {P}_H */",
        "",
    ]

    ev_body = c_statements(
        bound, {s: f"{s.name}[k_]" for s in syms}, [f"{o}[k_]" for o in exprset.names],
        taken, "        ",
    )
    # the core: one sample of every raw signal (u_) into the outputs in output order (o_)
    finite = " || ".join(f"!isfinite(u_[{j}])" for j in range(len(raws)))
    core = [
        f"static int {name}_core({name}_state *s, const double *u_, double *o_)",
        "{",
        f"    if ({finite}) return -2;",
        "    if (s->k > 0) {",
        *[f"        {name}_lag_step(s, {xs}, s->u[{j}], u_[{j}]);"
          for j, xs in enumerate(states.values())],
        *([f"        {name}_lag_step(s, s->x_step, s->k == 1 ? 0.0 : 1.0, 1.0);"]
          if exprset.startup else []),
        "    } else {",
        f"        for (int j_ = 0; j_ < {P}_N_RAW; ++j_) if (u_[j_] != s->raw0[j_]) return -3;",
        "    }",
        f"    for (int j_ = 0; j_ < {P}_N_RAW; ++j_) s->u[j_] = u_[j_];",
    ]
    for sname, syms_s in exprset.signals.items():
        for k, sym in enumerate(syms_s):
            core.append(
                f"    const double {sym.name} = {_outputs_of_states(filt, states[sname], k)};"
            )
    core += c_statements(
        bound, {s: s.name for s in syms}, [f"o_[{k}]" for k in range(len(bound))], taken, "    "
    )
    if exprset.startup:
        phi = _outputs_of_states(filt, "s->x_step", 0)
        core.append(f"    const double phi_ = s->k == 0 ? 1.0 : 1.0 - ({phi});")
        core += [
            f"    o_[{index[b]}] += {side}.0 * (fabs(s->st[{st_index[r]}]) "
            f"+ s->st[{st_index[a]}]) * phi_;"
            for b, (r, a, side) in exprset.startup.items()
        ]
    core += ["    s->k += 1;", "    return 0;", "}", ""]
    rtol = repr(float(exprset.alarm_rtol))
    alarm_rule = [
        f"static unsigned char {name}_alarm(double r, double lo, double hi)",
        "{",
        f"    const double tol_ = {rtol} * fmax(fabs(lo), fabs(hi));",
        "    return r < lo - tol_ || r > hi + tol_;",
        "}",
        "",
    ] if alarms else []

    init = [
        sig["init"],
        "{",
        f"    if ({name}_filter_coefficients(dt, s->Ad, s->b0, s->b1) != 0) return -1;",
        f"    for (int j_ = 0; j_ < {P}_N_RAW; ++j_) {{",
        "        if (!isfinite(raw0[j_])) return -2;",
        "        s->raw0[j_] = s->u[j_] = raw0[j_];",
        f"        for (int i_ = 0; i_ < {P}_FILTER_ORDER; ++i_) s->x[j_][i_] = raw0[j_];",
        "    }",
        f"    for (int i_ = 0; i_ < {P}_FILTER_ORDER; ++i_) s->x_step[i_] = 0.0;",
        *init_st,
        "    s->k = 0;",
        "    return 0;",
        "}",
        "",
    ]
    layout = step_layout(exprset)
    step = [
        sig["step"],
        "{",
        f"    double o_[{P}_N_OUTPUTS];",
        f"    const int rc_ = {name}_core(s, raw, o_);",
        "    if (rc_ != 0) return rc_;",
    ]
    for k, (kind, n) in enumerate(layout):
        if kind == "alarm":
            r, lo, hi = (index[v] for v in exprset.alarms[n])
            step.append(f"    out[{k}] = {name}_alarm(o_[{r}], o_[{lo}], o_[{hi}]);")
        else:
            step.append(f"    out[{k}] = o_[{index[n]}];")
    step += ["    return 0;", "}", ""]
    # run: a local copy of the state, so that the compiler keeps it in registers
    run_body = [
        f"        const double u_[{P}_N_RAW] = {{{', '.join(f'{r}[k_]' for r in raws)}}};",
        f"        double o_[{P}_N_OUTPUTS];",
        f"        const int rc_ = {name}_core(&l_, u_, o_);",
        "        if (rc_ != 0) {",
        "            *s = l_;",
        "            return rc_;",
        "        }",
        *[f"        {o}[k_] = o_[{k}];" for k, o in enumerate(exprset.names)],
        *[f"        if (alarm_{a}) alarm_{a}[k_] = {name}_alarm("
          + ", ".join(f"o_[{index[v]}]" for v in exprset.alarms[a]) + ");" for a in alarms],
    ]
    run = _loop_function(sig["run"], [f"    {name}_state l_ = *s;"], run_body)
    run[-3:-2] = ["    *s = l_;", "    return 0;"]
    outs = ", ".join(exprset.names)
    eval_raw = [
        sig["eval_raw"],
        "{",
        f"    {name}_state l_;",
        "    if (n_ == 0) {",
        "        const double d_ = dt / " + f"{P}_FILTER_TAU;",
        "        return d_ > 0.0 && d_ <= 700.0 ? 0 : -1;",
        "    }",
        f"    const double u_[{P}_N_RAW] = {{{', '.join(f'{r}[0]' for r in raws)}}};",
        f"    const int rc_ = {name}_init(&l_, dt, u_);",
        "    if (rc_ != 0) return rc_;",
    ]
    nulls = "".join(", NULL" for _ in alarms)
    eval_raw += [f"    return {name}_run(&l_, n_, {', '.join(raws)}, {outs}{nulls});", "}", ""]
    c = [
        *comment,
        f'#include "{name}.h"',
        "",
        "#include <math.h>",
        "",
        *_loop_function(sig["eval"], [], ev_body),
        *_coefficients_function(name),
        *_lag_function(name),
        *_filter_function(exprset, filt, sig["filter"]),
        *core,
        *alarm_rule,
        *init,
        *step,
        *run,
        *eval_raw,
    ]
    return {f"{name}.h": "\n".join(h), f"{name}.c": "\n".join(c)}


def _filter_function(exprset: ExpressionSet, filt: StateVariableFilter, signature: str):
    """``<name>_filter``: the filtered signal symbols of raw arrays, through the state."""
    name = exprset.name
    P = name.upper()
    raws = [f"raw_{s}" for s in exprset.signals]
    states = {s: f"s->x[{j}]" for j, s in enumerate(exprset.signals)}
    before = [
        f"    {name}_state l_, *s = &l_;",
        f"    if ({name}_filter_coefficients(dt, s->Ad, s->b0, s->b1) != 0) return -1;",
        "    if (n_ == 0) return 0;",
    ]
    for j, r in enumerate(raws):
        before.append(f"    for (int i_ = 0; i_ < {P}_FILTER_ORDER; ++i_) s->x[{j}][i_] = {r}[0];")
    body = ["        if (k_ > 0) {"] + [
        f"            {name}_lag_step(s, {xs}, raw_{sname}[k_ - 1], raw_{sname}[k_]);"
        for sname, xs in states.items()
    ] + ["        }"]
    for sname, syms_s in exprset.signals.items():
        for k, sym in enumerate(syms_s):
            body.append(f"        {sym.name}[k_] = {_outputs_of_states(filt, states[sname], k)};")
    return _loop_function(signature, before, body)


def write_c(
    exprset: ExpressionSet, out_dir: str | Path, estimator: StateVariableFilter | None = None
) -> list[Path]:
    """Write ``<name>.h`` and ``<name>.c`` of :func:`generate_c` into *out_dir*.

    The same as ``codegen.write_target("c", exprset, out_dir, estimator)``.

    Examples
    --------
    >>> import sympy as sp, tempfile
    >>> x = sp.Symbol("x")
    >>> es = ExpressionSet("sq", {"y": x}, {"x": [x]})
    >>> [p.name for p in write_c(es, tempfile.mkdtemp())]
    ['sq.h', 'sq.c']
    """
    return write_files(generate_c(exprset, estimator), out_dir)
