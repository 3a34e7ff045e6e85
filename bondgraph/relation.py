"""One Analytical Redundancy Relation: its residual, its threshold and how it was bounded.

:class:`ARR` is the data of one relation, ``r = 0`` when the system behaves as its model,
with ``|r| <= a`` over the whole parameter box and sensor error bounds; a
:class:`ParameterGroup` records how one group of uncertain parameters was bounded, and
:func:`measure_conservativeness` measures how far such a bound lies above the worst case
found on a grid.  The relations are derived by :func:`bondgraph.arr.derive_arrs` and
bounded by :mod:`bondgraph.bounds`.

Examples
--------
>>> from bondgraph.examples.dc_motor import dc_motor_joint
>>> arr = dc_motor_joint().arrs()[0]
>>> isinstance(arr, ARR), arr.bound_method
(True, 'exact')
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np
import sympy as sp

from bondgraph.elements import t
from bondgraph.symbols import signal_atoms

__all__ = ["ARR", "ParameterGroup", "measure_conservativeness"]


@dataclass(frozen=True)
class ARR:
    """One analytical redundancy relation: the nominal residual and its robust bounds.

    Attributes
    ----------
    name : str
        ``ARR1``, ``ARR2``, ... in derivation order.
    junction : str
        The element whose equation is redundant (a junction balance, usually).
    residual : sympy.Expr
        The nominal residual r_n; measured signals and inputs are functions of time.
    threshold : sympy.Expr
        The symmetric bound a >= 0: ``|r_n| <= a`` when healthy.
    threshold_low, threshold_high : sympy.Expr
        The interval form ``threshold_low <= r_n <= threshold_high`` (asymmetric bounds).
    parameter_terms : dict of sympy.Symbol to sympy.Expr
        ``h_theta = dr/dtheta`` for every uncertain parameter theta (``dr/d(1/theta)`` for a
        parameter that enters as ``1/theta``, a conductance, whose bound is then exact).
    measurement_terms : dict of (str, int) to sympy.Expr
        ``dr/dy^(k)`` for every bounded sensor signal y and derivative order k.
    values : dict of sympy.Symbol to float
        Numbers for the symbols of the bounds (``Delta_*``, ``zeta_*``) and the parameters.
    support : tuple of str
        The elements whose equations the ARR was built from (its structural support).
    first_order : bool
        True when the bound of some parameter group is first order, so that it may be
        exceeded inside the box: with ``bounds="first-order"``, a parameter entering r
        nonlinearly (other than as 1/theta) or two multiplying each other; by default, only
        a group with no known enclosure (a warning says which).
    bounds : dict of sympy.Symbol to ParameterBound or SensorBound
        What each bound symbol of the thresholds stands for (names are only for display).
    groups : tuple of ParameterGroup
        The parameter groups of the threshold and how each is bounded.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arr = dc_motor_joint().arrs()["ARR2"]
    >>> arr.signals, [str(p) for p in arr.parameters]
    (('i', 'omega'), ['Jm', 'Jz', 'K', 'N', 'fm'])
    """

    name: str
    junction: str
    residual: sp.Expr
    threshold: sp.Expr
    threshold_low: sp.Expr
    threshold_high: sp.Expr
    parameter_terms: dict
    measurement_terms: dict
    values: dict
    support: tuple[str, ...]
    sensitive_to: tuple[str, ...] = ()
    first_order: bool = False
    uncertain_part: sp.Expr = sp.S.Zero
    bounds: dict = field(default_factory=dict)
    groups: tuple = ()
    #: What evaluation derives from this relation (expanded forms), by its options; owned
    #: by :mod:`bondgraph.evaluation`, empty in a copy.
    cache: dict[str, Any] = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def bound_method(self) -> str:
        """``"exact"``, ``"enclosure"`` or ``"first-order"``: the weakest of the groups'.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> dc_motor_joint().arrs()[1].bound_method
        'exact'
        """
        methods = {g.method for g in self.groups}
        for m in ("first-order", "enclosure"):
            if m in methods:
                return m
        return "exact"

    @cached_property
    def conservativeness(self) -> float:
        """Ratio of the threshold's parameter part to the worst case found on a grid.

        Measured at 64 random signal points (uniform in [-2, 2], fixed seed) on a grid of
        the box (up to 4096 points, vertices included); the largest ratio over the points
        and the groups.  1.0 for exact groups by construction; for an enclosure, how much
        it gives away; below 1 only for a first-order bound that is exceeded.  See
        :func:`measure_conservativeness` for other points.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> dc_motor_joint().arrs()[0].conservativeness
        1.0
        """
        return max(
            (measure_conservativeness(self, g) for g in self.groups if g.method != "exact"),
            default=1.0,
        )

    @property
    def signals(self) -> tuple[str, ...]:
        """The names of the measured signals and inputs the residual reads."""
        return tuple(sorted({n for n, _ in signal_atoms(self.residual)}))

    @property
    def derivative_orders(self) -> dict[str, int]:
        """The highest derivative order of each signal in the residual."""
        out: dict[str, int] = {}
        for n, k in signal_atoms(self.residual):
            out[n] = max(out.get(n, 0), k)
        return out

    @property
    def parameters(self) -> tuple[sp.Symbol, ...]:
        """The parameter symbols of the residual, sorted by name."""
        return tuple(sorted(self.residual.free_symbols - {t}, key=str))

    def numeric(self, expr: sp.Expr | None = None) -> sp.Expr:
        """``expr`` (the threshold by default) with the numbers of :attr:`values` put in.

        Derivative noise bounds (``zeta_*_d1``...) depend on how derivatives are estimated
        and stay symbolic.

        Examples
        --------
        >>> from bondgraph.examples.dc_motor import dc_motor_joint
        >>> dc_motor_joint().arrs()[0].numeric()
        0.5*Abs(i(t)) + 0.004*Abs(omega(t)) + 0.005*Abs(Derivative(i(t), t))
        """
        expr = self.threshold if expr is None else expr
        return expr.xreplace({k: sp.Float(v) for k, v in self.values.items()})

    def _latex_rows(self) -> str:
        r = sp.latex(self.residual)
        a = sp.latex(self.threshold)
        return (
            rf"r_{{\mathrm{{{self.name}}}}} &= {r} \\ "
            rf"a_{{\mathrm{{{self.name}}}}} &= {a}"
        )

    def to_latex(self) -> str:
        """``r = ...`` and ``a = ...`` as a LaTeX ``aligned`` block."""
        return rf"\begin{{aligned}} {self._latex_rows()} \end{{aligned}}"

    def _repr_latex_(self) -> str:
        return f"$\\displaystyle {self.to_latex()}$"

    def __str__(self) -> str:
        return f"{self.name} (on {self.junction}): r = {self.residual}\n    a = {self.threshold}"


@dataclass(frozen=True)
class ParameterGroup:
    """Uncertain parameters bounded together, and how.

    Attributes
    ----------
    parameters : tuple of str
        Parameters that share terms of the residual (a connected group).
    method : str
        ``"exact"`` (the bound is the worst case over the box), ``"enclosure"`` (a verified
        bound, never below the worst case, possibly above it) or ``"first-order"``.
    part : sympy.Expr
        ``S(theta, y)``, the terms of the residual that hold these parameters.
    threshold : sympy.Expr
        The group's share of ``a`` (its bound on ``|S(theta_n, y) - S(theta, y)|``).
    box : tuple of (str, float, float, float)
        ``(name, nominal, lower, upper)`` per parameter.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> [(g.parameters, g.method) for g in dc_motor_joint().arrs()[0].groups]
    [(('K',), 'exact'), (('La',), 'exact'), (('Ra',), 'exact')]
    """

    parameters: tuple[str, ...]
    method: str
    part: sp.Expr
    threshold: sp.Expr
    box: tuple[tuple[str, float, float, float], ...] = ()


def measure_conservativeness(
    arr: ARR,
    group: ParameterGroup,
    points: Mapping[sp.Expr, np.ndarray] | None = None,
    *,
    grid: int = 4096,
    seed: int = 0,
) -> float:
    """How far one group's bound lies above the worst case found on a grid of its box.

    Returns ``max over the signal points of a_group / max over the grid of
    |S(theta_n, y) - S(theta, y)|``: at least 1 for a valid bound (the grid's worst case is
    at most the true one), 1 when the bound is exact.

    Parameters
    ----------
    arr : ARR
    group : ParameterGroup
        One of ``arr.groups``.
    points : mapping of signal atom to array, optional
        Values of the group's signals (``i(t)``, ``Derivative(i(t), t)``...); by default 64
        random points, uniform in [-2, 2].
    grid : int
        About how many points of the box to try (vertices and the nominal point included).
    seed : int
        Seed of the random signal points.

    Returns
    -------
    float

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> arr = dc_motor_joint().arrs()[0]
    >>> round(measure_conservativeness(arr, arr.groups[0]), 9)
    1.0
    """
    atoms = {**signal_atoms(group.part), **signal_atoms(group.threshold)}
    # derivatives first, so that i(t) inside Derivative(i(t), t) is not replaced alone
    order = sorted(atoms.values(), key=lambda a: not isinstance(a, sp.Derivative))
    dummies = {a: sp.Dummy(f"y{k}") for k, a in enumerate(order)}
    syms = [sp.Symbol(n) for n in group.parameters]
    own = set(syms)
    nums = {k: sp.Float(v) for k, v in arr.values.items()}
    part = group.part
    for a in order:
        part = part.xreplace({a: dummies[a]})
    thr = group.threshold
    for a in order:
        thr = thr.xreplace({a: dummies[a]})
    part = part.xreplace({k: v for k, v in nums.items() if k not in own})
    thr = thr.xreplace(nums)
    ys = list(dummies.values())
    f_part = sp.lambdify([*syms, *ys], part, "numpy")
    f_thr = sp.lambdify(ys, thr, "numpy")
    rng = np.random.default_rng(seed)
    if points is None:
        vals = [rng.uniform(-2.0, 2.0, 64) for _ in ys]
    else:
        vals = [np.asarray(points[a], dtype=float) for a in order]
    n = len(vals[0]) if vals else 1
    ys_vals = [v.reshape(1, -1) for v in vals]
    k = max(2, round(grid ** (1 / max(1, len(syms)))))
    axes = [np.union1d(np.linspace(lo, hi, k), [nom]) for _, nom, lo, hi in group.box]
    mesh = [m.reshape(-1, 1) for m in np.meshgrid(*axes, indexing="ij")]
    nominal = [np.full((1, 1), nom) for _, nom, _, _ in group.box]
    with np.errstate(all="ignore"):
        s_n = np.broadcast_to(f_part(*nominal, *ys_vals), (1, n))
        s_g = np.broadcast_to(f_part(*mesh, *ys_vals), (mesh[0].shape[0], n))
        worst = np.nanmax(np.abs(s_g - s_n), axis=0)
        a = np.broadcast_to(np.asarray(f_thr(*ys_vals), dtype=float).reshape(-1), (n,))
        ok = np.isfinite(worst) & np.isfinite(a) & (worst > 1e-12 * np.nanmax(worst))
        ratio = a[ok] / worst[ok]
    return float(ratio.max()) if ratio.size else 1.0
