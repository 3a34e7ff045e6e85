"""C99 source for an expression set: one loop over arrays, and the derivative filter.

:func:`generate_c` returns ``<name>.h`` and ``<name>.c`` (libm only):

``int <name>_eval(size_t n_, const double *<sym>..., double *<out>...)``
    The expressions on samples of the signal symbols (derivatives already known).
``int <name>_filter(size_t n_, double dt, const double *raw_<signal>..., double *<sym>...)``
    The state-variable filter: every signal symbol from the raw samples.
``int <name>_eval_raw(size_t n_, double dt, const double *raw_<signal>..., double *<out>...)``
    Both at once, one sample at a time (no scratch arrays).

All return 0, or -1 when ``dt`` is not positive or ``dt/tau > 700``.  The expressions are
printed by sympy's C99 printer after CSE across all of them.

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

from codegen._source import TargetNames, header_lines, output_weights, target_names, write_files
from codegen.ckernel import c_kernel_source, c_statements
from codegen.errors import ExpressionError
from codegen.expressions import ExpressionSet
from codegen.filters import StateVariableFilter

__all__ = ["c_kernel_source", "generate_c", "write_c"]


def _filter_functions(name: str, filt: StateVariableFilter) -> list[str]:
    """C source of the coefficient computation and the one-sample filter step."""
    N = filt.order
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
        f"static void {name}_step(const double Ad[{P}_FILTER_ORDER][{P}_FILTER_ORDER],",
        "        const double *b0, const double *b1, double *x, double u_prev, double u)",
        "{",
        f"    double xn[{P}_FILTER_ORDER];",
        f"    for (int i = 0; i < {P}_FILTER_ORDER; ++i) {{",
        "        double s = b0[i] * u_prev + b1[i] * u;",
        "        for (int l = 0; l < i; ++l) s += Ad[i][l] * x[l];",
        "        xn[i] = Ad[i][i] * x[i] + s;",
        "    }",
        f"    for (int i = 0; i < {P}_FILTER_ORDER; ++i) x[i] = xn[i];",
        "}",
        "",
    ] if N > 0 else []


def _outputs_of_states(filt: StateVariableFilter, state: str, k: int) -> str:
    terms, scale = output_weights(filt, k)
    s = " + ".join(f"({w!r}) * {state}[{j}]" for j, w in terms)
    return f"({s}) * {scale!r}" if k else s


def _loop_function(signature: str, before: list[str], body: list[str]) -> list[str]:
    """A generated function: *before*, then *body* in the loop over the samples; returns 0."""
    loop = ["    for (size_t k_ = 0; k_ < n_; ++k_) {", *body, "    }"]
    return [signature, "{", *before, *loop, "    return 0;", "}", ""]


def _signatures(names: TargetNames) -> tuple[str, str, str]:
    n, syms, raws, outs = names.name, names.syms, names.raws, names.outs
    ev = ", ".join(
        ["size_t n_"] + [f"const double *{s}" for s in syms] + [f"double *{o}" for o in outs]
    )
    fi = ", ".join(
        ["size_t n_", "double dt"] + [f"const double *{r}" for r in raws]
        + [f"double *{s}" for s in syms]
    )
    er = ", ".join(
        ["size_t n_", "double dt"] + [f"const double *{r}" for r in raws]
        + [f"double *{o}" for o in outs]
    )
    return f"int {n}_eval({ev})", f"int {n}_filter({fi})", f"int {n}_eval_raw({er})"


def generate_c(
    exprset: ExpressionSet, estimator: StateVariableFilter | None = None
) -> dict[str, str]:
    """The text of ``<name>.h`` and ``<name>.c`` for *exprset*.

    The header declares the three functions, ``<NAME>_FILTER_ORDER`` and
    ``<NAME>_FILTER_TAU`` of the filter *estimator* carried (default as
    :func:`codegen._source.default_filter`).  ``{file name: text}``, as
    :func:`codegen.generate_target` returns it.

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
    # Locals of the generated functions, and the libm functions they call.
    local = set(raws) | {f"x_{s}" for s in exprset.signals} | {"Ad", "b0", "b1", "j_", "k_", "n_"}
    local |= {f"st_{o}" for o in exprset.names} | {"x_step_", "phi_"}
    local |= {"exp", "fabs", "pow", "sqrt", "sin", "cos", "tan", "log", "fmax", "fmin"}
    clash = used & local
    if clash:
        raise ExpressionError(
            f"names {sorted(clash)} clash with locals or functions of the generated C"
        )
    sig_eval, sig_filter, sig_raw = _signatures(names)
    head = header_lines(exprset, filt, [sig_eval + ";", sig_filter + ";", sig_raw + ";"])
    comment = ["/*"] + [f" * {h}".rstrip() for h in head] + [" */"]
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
        "",
        "/* The expressions on samples of the signal symbols; returns 0. */",
        sig_eval + ";",
        "/* The derivative filter on raw samples; returns 0, or -1 for a bad dt. */",
        sig_filter + ";",
        "/* Filter and expressions in one pass; returns 0, or -1 for a bad dt. */",
        sig_raw + ";",
        "/* The discretised filter x[k+1] = Ad x[k_] + b0 y[k_] + b1 y[k+1]; 0 or -1. */",
        f"int {name}_filter_coefficients(double dt, double Ad[{P}_FILTER_ORDER]"
        f"[{P}_FILTER_ORDER], double b0[{P}_FILTER_ORDER], double b1[{P}_FILTER_ORDER]);",
        "",
        f"#endif /* {P}_H */",
        "",
    ]
    bound = list(exprset.bound_expressions().values())
    syms = exprset.symbols
    taken = used | set(raws) | {"n_", "k_", "dt"}
    ev_body = c_statements(
        bound, {s: f"{s.name}[k_]" for s in syms}, [f"{o}[k_]" for o in exprset.names],
        taken, "        ",
    )
    # eval_raw: the filtered values as locals named after the symbols.
    raw_body = c_statements(
        bound, {s: s.name for s in syms}, [f"{o}[k_]" for o in exprset.names], taken,
        "        ",
    )
    states = {s: f"x_{s}" for s in exprset.signals}
    coef = [
        f"    double Ad[{P}_FILTER_ORDER][{P}_FILTER_ORDER], b0[{P}_FILTER_ORDER], "
        f"b1[{P}_FILTER_ORDER];",
        f"    if ({name}_filter_coefficients(dt, Ad, b0, b1) != 0) return -1;",
        "    if (n_ == 0) return 0;",
    ]
    init = []
    for s, xs in states.items():
        init.append(f"    double {xs}[{P}_FILTER_ORDER];")
        init.append(f"    for (int j_ = 0; j_ < {P}_FILTER_ORDER; ++j_) {xs}[j_] = raw_{s}[0];")
    step = ["        if (k_ > 0) {"] + [
        f"            {name}_step(Ad, b0, b1, {xs}, raw_{s}[k_ - 1], raw_{s}[k_]);"
        for s, xs in states.items()
    ] + ["        }"]

    def outputs(fmt: str) -> list[str]:
        out = []
        for s, syms_s in exprset.signals.items():
            for k, sym in enumerate(syms_s):
                out.append(fmt.format(sym=sym.name, val=_outputs_of_states(filt, states[s], k)))
        return out

    # the start-up term of eval_raw (see ExpressionSet.startup): the outputs on the first raw
    # samples with every derivative zero, and phi = 1 - F[step] from one more filter state
    start_decl: list[str] = []
    start_step: list[str] = []
    start_add: list[str] = []
    if exprset.startup:
        first = {}
        for sname, ssyms in exprset.signals.items():
            first[ssyms[0]] = f"raw_{sname}[0]"
            for sym in ssyms[1:]:
                first[sym] = "0.0"
        used_st = {n for r, a, _ in exprset.startup.values() for n in (r, a)}
        needed = [(o, e) for o, e in zip(exprset.names, bound, strict=True) if o in used_st]
        start_decl = [f"    double st_{o};" for o, _ in needed]
        start_decl += c_statements(
            [e for _, e in needed], first, [f"st_{o}" for o, _ in needed], taken, "    "
        )
        start_decl.append(f"    double x_step_[{P}_FILTER_ORDER] = {{0.0}};")
        phi = _outputs_of_states(filt, "x_step_", 0)
        start_step = [
            f"        if (k_ > 0) {name}_step(Ad, b0, b1, x_step_, k_ == 1 ? 0.0 : 1.0, 1.0);",
            f"        const double phi_ = k_ == 0 ? 1.0 : 1.0 - ({phi});",
        ]
        start_add = [
            f"        {b}[k_] += {side}.0 * (fabs(st_{r}) + st_{a}) * phi_;"
            for b, (r, a, side) in exprset.startup.items()
        ]

    c = [
        *comment,
        f'#include "{name}.h"',
        "",
        "#include <math.h>",
        "",
        *_loop_function(sig_eval, [], ev_body),
        *_filter_functions(name, filt),
        *_loop_function(sig_filter, coef + init, step + outputs("        {sym}[k_] = {val};")),
        *_loop_function(
            sig_raw,
            coef + init + start_decl,
            step + start_step + outputs("        const double {sym} = {val};") + raw_body
            + start_add,
        ),
    ]
    return {f"{name}.h": "\n".join(h), f"{name}.c": "\n".join(c)}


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
