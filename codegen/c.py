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

__all__ = ["FUSED_STREAM_MIN", "FUSED_TILE", "c_kernel_source", "generate_c",
           "generate_fused_c", "write_c"]

#: Samples per block of ``<name>_run``: the filtered signals of a block stay in L1.
RUN_BLOCK = 128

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


def _lag_update(order: int, x: str, u_prev: str, u: str, indent: str) -> list[str]:
    """One sample of a lag chain on scalar locals: states ``x{i}_`` (*x* formatted with i).

    ``x[i] <- Ad[i][i] x[i] + (b0[i] u_prev + b1[i] u + sum_{l<i} Ad[i][l] x[l])`` for
    every ``i`` at once, the coefficients the locals ``A<i>_<l>_``, ``B0<i>_``, ``B1<i>_``.
    """
    new = [f"{x.format(i)}n" for i in range(order)]
    lines = []
    for i in range(order):
        acc = f"B0{i}_ * {u_prev} + B1{i}_ * {u}"
        for l_ in range(i):
            acc = f"({acc}) + A{i}_{l_}_ * {x.format(l_)}"
        lines.append(f"{indent}const double {new[i]} = A{i}_{i}_ * {x.format(i)} + ({acc});")
    lines += [f"{indent}{x.format(i)} = {new[i]};" for i in range(order)]
    return lines


def _scalar_locals(exprset: ExpressionSet, order: int) -> set[str]:
    """The names of the scalar locals of ``<name>_run`` and ``<name>_filter``."""
    n_raw, n_out = len(exprset.signals), len(exprset.expressions)
    names = {f"x{j}_{i}_" for j in range(n_raw) for i in range(order)}
    names |= {f"{x}n" for x in names} | {f"xs{i}_" for i in range(order)}
    names |= {f"xs{i}_n" for i in range(order)} | {f"st{m}_" for m in range(n_out)}
    names |= {f"u{j}_" for j in range(n_raw)} | {f"v{j}_" for j in range(n_raw)}
    names |= {f"o{k}_" for k in range(n_out)} | {f"B0{i}_" for i in range(order)}
    names |= {f"B1{i}_" for i in range(order)} | {f"f{m}_" for m in range(len(exprset.symbols))}
    names |= {f"fl{k}_" for k in range(len(exprset.alarms))}
    return names | {f"A{i}_{j}_" for i in range(order) for j in range(i + 1)}


def _coefficient_locals(order: int, state: str) -> list[str]:
    """The filter's coefficients as constant locals, read from the state *state*."""
    lines = [
        f"    const double A{i}_{l_}_ = {state}->Ad[{i}][{l_}];"
        for i in range(order) for l_ in range(i + 1)
    ]
    lines += [f"    const double B0{i}_ = {state}->b0[{i}], B1{i}_ = {state}->b1[{i}];"
              for i in range(order)]
    return lines


def _outputs_of_states(filt: StateVariableFilter, state: str, k: int) -> str:
    """Output *k* of the filter from its states, *state* formatted with the state index."""
    terms, scale = output_weights(filt, k)
    s = " + ".join(f"({w!r}) * {state.format(j)}" for j, w in terms)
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
    # restrict: the arrays of run do not overlap (the loop over a block is vectorised)
    run = ", ".join(
        [f"{n}_state *s", "size_t n_"] + [f"const double *restrict {r}" for r in raws]
        + [f"double *restrict {o}" for o in outs]
        + [f"unsigned char *restrict alarm_{a}" for a in alarms]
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
    local |= {"isfinite", "NULL", "k0_", "w_", "fl_", "s_", "m_", "q_", "ph_", "ok_"}
    local |= {f"alarm_{a}" for a in alarms}
    local |= _scalar_locals(exprset, filt.order)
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
        f"#define {P}_RUN_BLOCK {RUN_BLOCK}  /* samples per block of run's L1 buffers */",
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

    # symbols no expression reads: their arguments are kept, marked unused for -Wextra
    read_any = set().union(*(e.free_symbols for e in bound))
    unread = [f"    (void){s_.name};" for s_ in syms if s_ not in read_any]
    ev_body = c_statements(
        bound, {s: f"{s.name}[k_]" for s in syms}, [f"{o}[k_]" for o in exprset.names],
        taken, "        ",
    )
    # run: the state in scalar locals (registers), written back at the end; by blocks of
    # RUN_BLOCK samples, the recursion first (the filtered symbols into block buffers that
    # stay in L1), then the expressions and alarms over the block (no recursion: vectorised)
    N = filt.order
    n_raw = len(raws)
    xs = {j: f"x{j}_{{}}_" for j in range(n_raw)}
    rec = [f"            const double v{j}_ = {r}[k_ + j_];" for j, r in enumerate(raws)]
    direct = {j for j, sname in enumerate(exprset.signals) if sname in exprset.unfiltered}
    for j in range(n_raw):
        if j not in direct:  # an unfiltered signal keeps its state: raw0
            rec += _lag_update(N, xs[j], f"u{j}_", f"v{j}_", "            ")
    if exprset.startup:
        rec.append("            const double w_ = k0_ + k_ + j_ == 1 ? 0.0 : 1.0;")
        rec += _lag_update(N, "xs{}_", "w_", "1.0", "            ")
    rec += [f"            u{j}_ = v{j}_;" for j in range(n_raw)]
    # the block ends before its first non-finite sample: a check without a branch per sample
    finite = " && ".join(f"isfinite({r}[k_ + q_])" for r in raws)
    check = [
        "        int ok_ = 1;",
        f"        for (size_t q_ = 0; q_ < m_; ++q_) ok_ &= {finite} ? 1 : 0;",
        "        if (!ok_) {",
        f"            for (size_t q_ = 0; q_ < m_; ++q_) if (!({finite})) {{",
        "                m_ = q_;",
        "                rc_ = -2;",
        "                break;",
        "            }",
        "        }",
    ]
    # the first sample: the state is init's, only checked against the samples given to it
    same = " || ".join(f"{r}[0] != s->raw0[{j}]" for j, r in enumerate(raws))
    first0 = [
        "        if (k0_ + k_ == 0 && m_ > 0) {",
        f"            if ({same}) {{",
        "                rc_ = -3;",
        "                break;",
        "            }",
    ]
    # the symbols the expressions read (a signal may enter through its derivative only)
    read = set().union(*(e.free_symbols for e in bound))
    sym_names = [s_.name for s_ in syms if s_ in read]
    keep, now = [], []  # the first sample from the state (raw0), the others
    for j, syms_s in enumerate(exprset.signals.values()):
        for k, sym in enumerate(syms_s):
            if sym in read:
                f = f"f{len(keep)}_[j_]"
                keep.append(f"{f} = {_outputs_of_states(filt, xs[j], k)};")
                now.append(f"{f} = v{j}_;" if j in direct else keep[-1])
    rec += [f"            {line}" for line in now]
    first0 += [f"            {line}" for line in keep]
    if exprset.startup:
        phi = _outputs_of_states(filt, "xs{}_", 0)
        rec.append(f"            ph_[j_] = 1.0 - ({phi});")
        first0.append("            ph_[0] = 1.0;")
    first0 += ["            j_ = 1;", "        }"]
    ev = [f"            const double {n} = f{m}_[q_];" for m, n in enumerate(sym_names)]
    ev.append("            double " + ", ".join(f"o{k}_" for k in range(len(bound))) + ";")
    ev += c_statements(
        bound, {s_: s_.name for s_ in syms}, [f"o{k}_" for k in range(len(bound))], taken,
        "            ",
    )
    if exprset.startup:
        ev.append("            const double phi_ = ph_[q_];")
        ev += [
            f"            o{index[b_]}_ += {side}.0 * (fabs(st{st_index[r]}_) "
            f"+ st{st_index[a_]}_) * phi_;"
            for b_, (r, a_, side) in exprset.startup.items()
        ]
    ev += [f"            {o}[k_ + q_] = o{k}_;" for k, o in enumerate(exprset.names)]
    ev += [
        f"            fl{k}_[q_] = {name}_alarm("
        + ", ".join(f"o{index[v]}_" for v in exprset.alarms[al]) + ");"
        for k, al in enumerate(alarms)
    ]
    # the flags through a block buffer, so that the loop above has no branch (vectorised)
    copy = [
        f"        if (alarm_{al}) for (size_t q_ = 0; q_ < j_; ++q_) "
        f"alarm_{al}[k_ + q_] = fl{k}_[q_];"
        for k, al in enumerate(alarms)
    ]
    load = ["    int rc_ = 0;", "    size_t k_ = 0;", "    const size_t k0_ = s->k;"]
    load += _coefficient_locals(N, "s")
    load += [f"    double x{j}_{i}_ = s->x[{j}][{i}];" for j in range(n_raw) for i in range(N)]
    load += [f"    double u{j}_ = s->u[{j}];" for j in range(n_raw)]
    if exprset.startup:
        load += [f"    double xs{i}_ = s->x_step[{i}];" for i in range(N)]
        load += [f"    const double st{m}_ = s->st[{m}];" for m in range(len(used_st))]
    buffers = [f"f{m}_[{P}_RUN_BLOCK]" for m in range(len(sym_names))]
    if exprset.startup:
        buffers.append(f"ph_[{P}_RUN_BLOCK]")
    flag_buffers = [f"fl{k}_[{P}_RUN_BLOCK]" for k in range(len(alarms))]
    store = [f"    s->x[{j}][{i}] = x{j}_{i}_;" for j in range(n_raw) for i in range(N)]
    store += [f"    s->u[{j}] = u{j}_;" for j in range(n_raw)]
    if exprset.startup:
        store += [f"    s->x_step[{i}] = xs{i}_;" for i in range(N)]
    store += ["    s->k = k0_ + k_;", "    return rc_;"]
    run = [
        sig["run"],
        "{",
        *load,
        "    while (k_ < n_) {",
        f"        size_t m_ = n_ - k_ < {P}_RUN_BLOCK ? n_ - k_ : {P}_RUN_BLOCK;",
        f"        double {', '.join(buffers)};",
        *([f"        unsigned char {', '.join(flag_buffers)};"] if alarms else []),
        "        size_t j_ = 0;",
        *check,
        *first0,
        "        for (; j_ < m_; ++j_) {",
        *rec,
        "        }",
        "        for (size_t q_ = 0; q_ < j_; ++q_) {",
        *ev,
        "        }",
        *copy,
        "        k_ += j_;",
        "        if (rc_ != 0) break;",
        "    }",
        *store,
        "}",
        "",
    ]
    alarm_rule = _alarm_function(exprset)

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
    pos = {n: k for k, (kind, n) in enumerate(layout) if kind == "output"}
    apos = {n: k for k, (kind, n) in enumerate(layout) if kind == "alarm"}
    step = [
        sig["step"],
        "{",
        *([f"    unsigned char fl_[{P}_N_ALARMS] = {{0}};"] if alarms else []),
        f"    const int rc_ = {name}_run(s, 1, "
        + ", ".join([f"raw + {j}" for j in range(n_raw)]
                    + [f"out + {pos[o]}" for o in exprset.names]
                    + [f"fl_ + {k}" for k in range(len(alarms))]) + ");",
        "    if (rc_ != 0) return rc_;",
        *[f"    out[{apos[al]}] = fl_[{k}];" for k, al in enumerate(alarms)],
        "    return 0;",
        "}",
        "",
    ]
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
        *_loop_function(sig["eval"], unread, ev_body),
        *_coefficients_function(name),
        *_filter_function(exprset, filt, sig["filter"]),
        *alarm_rule,
        *init,
        *run,
        *step,
        *eval_raw,
    ]
    return {f"{name}.h": "\n".join(h), f"{name}.c": "\n".join(c)}


def _alarm_function(exprset: ExpressionSet) -> list[str]:
    """``static unsigned char <name>_alarm(r, lo, hi)``: the rule of ``exceeds`` ([] without
    alarms)."""
    if not exprset.alarms:
        return []
    return [
        f"static unsigned char {exprset.name}_alarm(double r, double lo, double hi)",
        "{",
        "    const double l_ = fabs(lo), h_ = fabs(hi);  /* fmax is a libm call */",
        f"    const double tol_ = {float(exprset.alarm_rtol)!r} * (l_ > h_ ? l_ : h_);",
        "    return (r < lo - tol_) | (r > hi + tol_);  /* no branch: vectorised */",
        "}",
        "",
    ]


def _filter_function(exprset: ExpressionSet, filt: StateVariableFilter, signature: str):
    """``<name>_filter``: the filtered signal symbols of raw arrays (the lag update of run)."""
    name = exprset.name
    N = filt.order
    before = [
        f"    {name}_state s_;",
        f"    if ({name}_filter_coefficients(dt, s_.Ad, s_.b0, s_.b1) != 0) return -1;",
        "    if (n_ == 0) return 0;",
        *_coefficient_locals(N, "(&s_)"),
    ]
    body = []
    for j, sname in enumerate(exprset.signals):
        if sname not in exprset.unfiltered:
            before += [f"    double x{j}_{i}_ = raw_{sname}[0];" for i in range(N)]
    body.append("        if (k_ > 0) {")
    for j, sname in enumerate(exprset.signals):
        if sname not in exprset.unfiltered:
            body += _lag_update(N, f"x{j}_{{}}_", f"raw_{sname}[k_ - 1]", f"raw_{sname}[k_]",
                                "            ")
    body.append("        }")
    for j, (sname, syms_s) in enumerate(exprset.signals.items()):
        for k, sym in enumerate(syms_s):
            value = _outputs_of_states(filt, f"x{j}_{{}}_", k)
            if sname in exprset.unfiltered:
                value = f"raw_{sname}[k_]"
            body.append(f"        {sym.name}[k_] = {value};")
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


#: Samples per tile of the fused kernel (:func:`generate_fused_c`): the tile's filtered
#: signals and outputs stay in L1 (a few kB), the expressions over a tile are vectorised.
FUSED_TILE = 64

#: Samples from which the fused kernel writes its outputs with non-temporal stores: a
#: record this long does not fit in cache anyway, and the stores skip the read of every
#: output line before it is written (on x86-64, where SSE2 gives them).
FUSED_STREAM_MIN = 1 << 15


def _fused_tile(
    exprset: ExpressionSet, filt: StateVariableFilter, bound: list, taken: set[str],
    startup: dict[str, int], phi: bool,
) -> list[str]:
    """One tile of the fused kernel: the recursion over the tile's samples, then the
    expressions, start-up term (if *phi*) and alarm rule over the tile, then the stores."""
    name, T = exprset.name, "T_"
    N, raws = filt.order, [f"raw_{s}" for s in exprset.signals]
    direct = {j for j, s in enumerate(exprset.signals) if s in exprset.unfiltered}
    read = set().union(*(e.free_symbols for e in bound))
    xs = {j: f"x{j}_{{}}_" for j in range(len(raws))}
    tiles, first, now = [], [], []
    for j, syms_s in enumerate(exprset.signals.values()):
        for k, sym in enumerate(syms_s):
            if sym in read:
                f = f"f{len(tiles)}_"
                tiles.append((f, sym.name))
                if j in direct:
                    first.append(f"{f}[0] = {raws[j]}[0];")
                    now.append(f"{f}[j_] = v{j}_;")
                else:
                    value = _outputs_of_states(filt, xs[j], k)
                    first.append(f"{f}[0] = {value};")
                    now.append(f"{f}[j_] = {value};")
    rec = [f"const double v{j}_ = {r}[k_ + j_];" for j, r in enumerate(raws)]
    for j in range(len(raws)):
        rec += _lag_update(N, xs[j], f"u{j}_", f"v{j}_", "") if j not in direct else [
            f"chk_ += v{j}_;"]
    if phi:  # the unit chain at rest on 1, its input 0 from the second sample on
        rec.append("const double w_ = k_ + j_ == 1 ? 1.0 : 0.0;")
        rec += _lag_update(N, "p{}_", "w_", "0.0", "")
    rec += [f"u{j}_ = v{j}_;" for j in range(len(raws)) if j not in direct] + now
    if phi:
        rec.append(f"ph_[j_] = {_outputs_of_states(filt, 'p{}_', 0)};")
        first.append("ph_[0] = 1.0;")
    bufs = [f for f, _ in tiles] + (["ph_"] if phi else [])
    outs = [f"o{k}_" for k in range(len(bound))]
    ev = [f"const double {n} = {f}[j_];" for f, n in tiles]
    ev.append("double " + ", ".join(f"e{k}_" for k in range(len(bound))) + ";")
    ev += c_statements(bound, {s_: s_.name for s_ in exprset.symbols},
                       [f"e{k}_" for k in range(len(bound))], taken, "")
    index = {o: k for k, o in enumerate(exprset.names)}
    if phi:
        ev.append("const double phi_ = ph_[j_];")
        ev += [f"e{index[b]}_ += {'-' if side < 0 else ''}c{startup[b]}_ * phi_;"
               for b, (_, _, side) in exprset.startup.items()]
    ev += [f"o{k}_[j_] = e{k}_;" for k in range(len(bound))]
    ev += [f"fl{k}_[j_] = {name}_alarm(" + ", ".join(f"e{index[v]}_" for v in spec) + ");"
           for k, spec in enumerate(exprset.alarms.values())]
    i8, i12 = " " * 8, " " * 12
    lines = [
        f"{i8}const size_t m_ = n_ - k_ < {T} ? n_ - k_ : {T};",
        f"{i8}double {', '.join(f'{b}[{T}]' for b in [*bufs, *outs])};",
    ]
    if exprset.alarms:
        lines.append(f"{i8}unsigned char "
                     + ", ".join(f"fl{k}_[{T}]" for k in range(len(exprset.alarms))) + ";")
    lines += [f"{i8}size_t j0_ = 0;", f"{i8}if (k_ == 0) {{  /* the state is the first sample's */"]
    lines += [i12 + x for x in first] + [f"{i12}j0_ = 1;", f"{i8}}}"]
    lines += [f"{i8}for (size_t j_ = j0_; j_ < m_; ++j_) {{", *[i12 + x for x in rec], f"{i8}}}"]
    lines += [f"{i8}for (size_t j_ = 0; j_ < m_; ++j_) {{", *[i12 + x for x in ev], f"{i8}}}"]
    lines += [f"{i8}{name}_put({o} + k_, o{k}_, m_, nt_);" for k, o in enumerate(exprset.names)]
    lines += [f"{i8}for (size_t j_ = 0; j_ < m_; ++j_) alarm_{a}[k_ + j_] = fl{k}_[j_];"
              for k, a in enumerate(exprset.alarms)]
    return [*lines, f"{i8}k_ += m_;"]


def generate_fused_c(exprset: ExpressionSet, estimator: StateVariableFilter | None = None) -> str:
    """C99 source of ``<name>_fused``: raw samples to outputs and alarm flags in one pass.

    ``int <name>_fused(size_t n_, const double *raw_<signal>..., double dt,
    double *<output>..., unsigned char *alarm_<alarm>...)`` (the arrays must not overlap)
    starts every filter at steady state on the first sample and goes through the samples
    once, by tiles of :data:`FUSED_TILE`: the exact discretised recursion of the filters
    (every derivative order from one state vector per signal) over the tile's samples,
    then the expressions, the start-up term (while the decay ``phi = 1 - F[step]``, run as
    the unit chain decaying from rest on 1, is above 1e-300) and the alarm rule over the
    tile, written straight to the outputs (non-temporal stores from
    :data:`FUSED_STREAM_MIN` samples on, where SSE2 has them).  Nothing of the record's
    length but the outputs is written.  Returns 0; -1 for a bad ``dt``; -2 when a state
    (or the sum of an unfiltered signal) is not finite at the end: a non-finite raw sample
    stays in the recursion, so one check at the end finds it (the caller looks for it).

    Parameters
    ----------
    exprset : ExpressionSet
        The expressions, start-up term and alarms.
    estimator : StateVariableFilter, optional
        Default as :func:`codegen._source.default_filter`.

    Returns
    -------
    str
        The source (``<math.h>`` and, on x86-64, ``<emmintrin.h>``; clean under
        ``gcc -std=c99 -Wall -Wextra -Wpedantic -Werror``).

    Examples
    --------
    >>> import sympy as sp
    >>> x, dx = sp.symbols("x dx")
    >>> src = generate_fused_c(ExpressionSet("d", {"r": dx}, {"x": [x, dx]}))
    >>> "int d_fused(size_t n_, const double *restrict raw_x, double dt," in src
    True
    """
    filt, name, _, raws, outs = target_names(exprset, estimator)
    P, N, alarms = name.upper(), filt.order, list(exprset.alarms)
    exprset_signals = list(exprset.signals)
    local = {"Ad", "b0", "b1", "n_", "k_", "j_", "j0_", "m_", "nt_", "live_", "chk_", "w_",
             "ph_", "phi_", "d", "t", "nt", "isfinite", "fabs", "exp"}
    local |= {f"{n}{k}_" for k in range(max(len(outs), len(exprset.symbols)) + 1)
              for n in ("e", "o", "f", "fl", "c", "st", "p", "p")}
    local |= {f"p{i}_n" for i in range(N)} | _scalar_locals(exprset, N)
    local |= set(raws) | {f"alarm_{a}" for a in alarms}
    used = {s.name for s in exprset.symbols} | set(outs)
    clash = used & (local - set(outs))
    if clash:
        raise ExpressionError(f"names {sorted(clash)} clash with locals of the fused C kernel")
    bound = list(exprset.bound_expressions().values())
    taken = used | local
    index = {o: k for k, o in enumerate(outs)}
    # the start-up constants: |r| + a on the first samples, every derivative zero
    pairs = sorted({(r, a) for r, a, _ in exprset.startup.values()}, key=lambda p: index[p[0]])
    startup = {b: pairs.index((r, a)) for b, (r, a, _) in exprset.startup.items()}
    used_st = sorted({o for p in pairs for o in p}, key=index.get)
    first = {}
    for j, ssyms in enumerate(exprset.signals.values()):
        first[ssyms[0]] = f"{raws[j]}[0]"
        first.update({sym: "0.0" for sym in ssyms[1:]})
    st = [f"st{m}_" for m in range(len(used_st))]
    init_st = [f"    double {', '.join(st)};"] if st else []
    init_st += c_statements([bound[index[o]] for o in used_st], first, st, taken, "    ")
    init_st += [f"    const double c{m}_ = fabs(st{used_st.index(r)}_) + st{used_st.index(a)}_;"
                for m, (r, a) in enumerate(pairs)]
    args = ", ".join(
        ["size_t n_", *[f"const double *restrict {r}" for r in raws], "double dt"]
        + [f"double *restrict {o}" for o in outs]
        + [f"unsigned char *restrict alarm_{a}" for a in alarms]
    )
    aligned = " | ".join(f"(size_t){o}" for o in outs)
    # a non-finite raw sample stays in its chain's states (or the sum of an unfiltered one)
    states = [f"x{j}_{i}_" for j, s in enumerate(exprset.signals) if s not in exprset.unfiltered
              for i in range(N)]
    body = [
        f"int {name}_fused({args})",
        "{",
        f"    double Ad[{P}_FILTER_ORDER][{P}_FILTER_ORDER], b0[{P}_FILTER_ORDER], "
        f"b1[{P}_FILTER_ORDER];",
        f"    if ({name}_filter_coefficients(dt, Ad, b0, b1) != 0) return -1;",
        "    if (n_ == 0) return 0;",
    ]
    body += [f"    const double A{i}_{l_}_ = Ad[{i}][{l_}];"
             for i in range(N) for l_ in range(i + 1)]
    body += [f"    const double B0{i}_ = b0[{i}], B1{i}_ = b1[{i}];" for i in range(N)]
    for j, r in enumerate(raws):
        if exprset_signals[j] in exprset.unfiltered:
            continue
        body.append(f"    double u{j}_ = {r}[0];")
        body += [f"    double x{j}_{i}_ = {r}[0];" for i in range(N)]
    body += [*init_st, "    double chk_ = 0.0;"]
    if exprset.startup:
        body += [f"    double p{i}_ = 1.0;" for i in range(N)]
    body += [
        "#if defined(__SSE2__)",
        f"    const int nt_ = n_ >= {FUSED_STREAM_MIN} && (({aligned}) & 15) == 0;",
        "#else",
        "    const int nt_ = 0;",
        "#endif",
        "    size_t k_ = 0;",
    ]
    if exprset.startup:
        body += [
            "    int live_ = 1;  /* the start-up term: while phi's chain is above 1e-300 */",
            "    while (live_ && k_ < n_) {",
            *_fused_tile(exprset, filt, bound, taken, startup, True),
            "        live_ = " + " || ".join(f"fabs(p{i}_) >= 1e-300" for i in range(N)) + ";",
            "    }",
        ]
    body += [
        "    while (k_ < n_) {",
        *_fused_tile(exprset, filt, bound, taken, startup, False),
        "    }",
        "#if defined(__SSE2__)",
        "    if (nt_) _mm_sfence();",
        "#endif",
        *[f"    chk_ += {s_};" for s_ in states],
        "    return isfinite(chk_) ? 0 : -2;",
        "}",
        "",
    ]
    put = [
        f"static void {name}_put(double *restrict d, const double *restrict t, size_t m, "
        "int nt)",
        "{",
        "#if defined(__SSE2__)",
        "    if (nt && m == T_) {  /* a whole tile, 16-byte aligned: stream it */",
        "        for (size_t j = 0; j < T_; j += 2) _mm_stream_pd(d + j, _mm_loadu_pd(t + j));",
        "        return;",
        "    }",
        "#else",
        "    (void)nt;",
        "#endif",
        "    for (size_t j = 0; j < m; ++j) d[j] = t[j];",
        "}",
        "",
    ]
    return "\n".join([
        f"/* {name}: raw samples to outputs and alarm flags in one pass (codegen.c."
        "generate_fused_c) */",
        "#include <stddef.h>",
        "#include <math.h>",
        "#if defined(__SSE2__)",
        "#include <emmintrin.h>",
        "#endif",
        "",
        f"#define {P}_FILTER_ORDER {N}",
        f"#define {P}_FILTER_TAU {filt.tau!r}",
        f"#define T_ {FUSED_TILE}",
        "",
        *_coefficients_function(name),
        *_alarm_function(exprset),
        *put,
        *body,
    ])
