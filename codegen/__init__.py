"""Fast evaluators and source code for named sympy expressions over sampled signals.

``codegen`` knows nothing of bond graphs.  An :class:`ExpressionSet` names expressions
over raw signals (and the symbols of their derivatives) and parameters; it compiles into
vectorised evaluators (:func:`compile_expressions`), is evaluated derivative-free on raw
samples (:func:`evaluate_filtered` with a :class:`StateVariableFilter`), and is written
out as C99, Octave/MATLAB or standalone Python (:func:`write_target`, :data:`TARGETS`), or
built into an FMI 2.0 or 3.0 FMU (:func:`write_fmu`, ``write_target("fmu", ...)``; state
equations as a plant FMU: :func:`write_plant_fmu`; a bond graph's: :mod:`bondgraph.fmi`).

Layers
------
Each module imports only from modules of lower layers, at module level and inside
functions alike, so there is no import cycle (``tests/test_codegen_layers.py`` checks it):

1. ``errors`` (the exceptions), ``cse`` (CSE with temporaries clear of taken names),
   ``pyruntime`` (the numpy-only runtime a generated Python module carries)
2. ``threads`` (the thread pool), ``ckernel`` (C99 printing and the kernel of the C backend),
   ``fmu_package`` (FMU variables, modelDescription.xml, the FMI 2.0 C skeleton, gcc, zip)
3. ``numpy_backend`` (the numpy kernel and its linear layer), ``cbuild`` (gcc, the on-disk
   cache of built kernels, the ctypes call), ``fmu_fmi3`` (FMI 3.0: its functions around
   the FMI 2.0 skeleton's model hooks, its model description)
4. ``numeric`` (the evaluator: :class:`CompiledExpressions`, :func:`compile_expressions`)
5. ``expressions`` (:class:`ExpressionSet`, which compiles itself through the layer below)
6. ``filters`` (the derivative estimators, :func:`evaluate_filtered`)
7. ``_source`` (what the source generators share: header, filter, names, the writer)
8. ``c``, ``octave``, ``python`` (the source generators)
9. ``raw`` (the raw-sample path: filter, expressions, start-up term and alarms fused, in
   numpy or through the generated C), ``fmu`` (the residual generator's Co-Simulation FMU),
   ``fmu_plant`` (a bond graph's state equations as a Model-Exchange FMU)
10. ``codegen`` itself (this module: the public names, :data:`TARGETS`)

Examples
--------
>>> import numpy as np, sympy as sp
>>> i, di, U = sp.symbols("i di U")
>>> es = ExpressionSet("coil", {"r": U - 0.1 * di - 2.0 * i},
...                    signals={"i": [i, di], "U": [U]})
>>> t = np.arange(0.0, 1.0, 1e-3)
>>> r = evaluate_filtered(es, t, {"i": np.full(t.size, 1.0), "U": 2.0})["r"]
>>> float(np.max(np.abs(r)))
0.0
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from codegen._source import write_files
from codegen.c import generate_c
from codegen.errors import CodegenError, DataError, ExpressionError
from codegen.expressions import ExpressionSet
from codegen.filters import (
    DEFAULT_TAU,
    DerivativeEstimator,
    FiniteDifference,
    SavitzkyGolay,
    StateVariableFilter,
    evaluate_filtered,
    filtered_signals,
)
from codegen.fmu import FMU_TARGETS, generate_fmu, write_fmu
from codegen.fmu_package import FmuError
from codegen.fmu_plant import PlantEquations, write_plant_fmu
from codegen.numeric import (
    BACKENDS,
    CompiledExpressions,
    available_backends,
    compile_expressions,
    compile_scalar,
    default_threads,
)
from codegen.octave import generate_octave
from codegen.python import generate_python
from codegen.raw import RAW_BACKENDS, RawEvaluator, compile_raw

__all__ = [
    "BACKENDS",
    "DEFAULT_TAU",
    "FMU_TARGETS",
    "RAW_BACKENDS",
    "TARGETS",
    "CodegenError",
    "CompiledExpressions",
    "DataError",
    "DerivativeEstimator",
    "ExpressionError",
    "ExpressionSet",
    "FiniteDifference",
    "FmuError",
    "PlantEquations",
    "RawEvaluator",
    "SavitzkyGolay",
    "StateVariableFilter",
    "available_backends",
    "compile_expressions",
    "compile_raw",
    "compile_scalar",
    "default_threads",
    "evaluate_filtered",
    "filtered_signals",
    "generate_fmu",
    "generate_target",
    "write_fmu",
    "write_plant_fmu",
    "write_target",
]

Generator = Callable[[ExpressionSet, "StateVariableFilter | None"], dict[str, str]]

#: Source generators by target name: each maps (exprset, filter) to {file name: text}.
TARGETS: dict[str, Generator] = {
    "c": generate_c,
    "octave": generate_octave,
    "python": generate_python,
}


def generate_target(
    target: str, exprset: ExpressionSet, estimator: StateVariableFilter | None = None
) -> dict[str, str]:
    """The generated files of *target* for *exprset*, as ``{file name: text}``.

    Parameters
    ----------
    target : {"c", "octave", "python"}
        A key of :data:`TARGETS`.
    exprset : ExpressionSet
        What to generate.
    estimator : StateVariableFilter, optional
        The derivative filter the code carries (default: ``tau = DEFAULT_TAU``, order
        ``max(2, exprset.max_order + 1)``).

    Returns
    -------
    dict of str to str

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x")
    >>> sorted(generate_target("c", ExpressionSet("sq", {"y": x**2}, {"x": [x]})))
    ['sq.c', 'sq.h']
    """
    if target not in TARGETS:
        raise CodegenError(f"unknown target {target!r}; choose one of {sorted(TARGETS)}")
    return TARGETS[target](exprset, estimator)


def write_target(
    target: str,
    exprset: ExpressionSet,
    out_dir: str | Path,
    estimator: StateVariableFilter | None = None,
) -> list[Path]:
    """Write the files of *target* for *exprset* into *out_dir* (created if absent).

    *target* ``"fmu"`` builds ``<out_dir>/<name>.fmu`` instead (:func:`write_fmu`, with its
    default sample time; needs gcc and fmpy): the returned list is that one file.

    Parameters
    ----------
    target, exprset, estimator
        As for :func:`generate_target`.
    out_dir : str or Path
        Target directory.

    Returns
    -------
    list of Path
        The files written, in a fixed order.

    Examples
    --------
    >>> import sympy as sp, tempfile
    >>> x = sp.Symbol("x")
    >>> es = ExpressionSet("sq", {"y": x**2}, {"x": [x]})
    >>> [p.name for p in write_target("python", es, tempfile.mkdtemp())]
    ['sq.py']
    """
    if target == "fmu":
        return [write_fmu(exprset, out_dir, estimator)]
    return write_files(generate_target(target, exprset, estimator), out_dir)
