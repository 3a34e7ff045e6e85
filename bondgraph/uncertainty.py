"""Uncertain parameters in BG-LFT form: a nominal value and a bounded deviation.

``Uncertain(nominal, bound)`` is a symmetric absolute bound, ``Uncertain(nominal, rel=0.1)``
a symmetric relative one, and ``Uncertain(nominal, lower=..., upper=...)`` an asymmetric
interval of values ``lower <= theta <= upper``.  Internally every form is the multiplicative
deviation of BG-LFT (``docs/bg-lft.md``): ``theta = nominal * (1 + delta)`` with
``delta_low <= delta <= delta_high``.

Examples
--------
>>> Ra = Uncertain(8.13, 0.5)
>>> round(Ra.delta_high, 6), Ra.symmetric
(0.061501, True)
>>> Uncertain(0.4, lower=0.38, upper=0.5).interval
(0.38, 0.5)
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from dataclasses import dataclass

import sympy as sp

from bondgraph.errors import ModelError

__all__ = [
    "IntervalWarning",
    "ParamLike",
    "Uncertain",
    "check_interval",
    "interval_problem",
    "nominal_value",
    "param_value",
]


@dataclass(frozen=True, init=False)
class Uncertain:
    """A parameter value with a bounded deviation.

    Parameters
    ----------
    nominal : float
        The nominal value (must be non-zero: the deviation is multiplicative).
    bound : float, optional
        Symmetric absolute bound: the value lies in ``nominal +- bound``.
    rel : float, optional
        Symmetric relative bound: the value lies in ``nominal * (1 +- rel)``.
    lower, upper : float, optional
        An asymmetric interval of values, ``lower <= value <= upper``.

    Examples
    --------
    >>> Uncertain(0.085, 0.005)
    Uncertain(0.085, 0.005)
    >>> Uncertain(2.0, rel=0.1).bound
    0.2
    """

    nominal: float
    #: the deviations from nominal at the ends of the interval (minus <= 0 <= plus)
    minus: float
    plus: float

    def __init__(
        self,
        nominal: float,
        bound: float | None = None,
        *,
        rel: float | None = None,
        lower: float | None = None,
        upper: float | None = None,
    ) -> None:
        nominal = float(nominal)
        given = [x is not None for x in (bound, rel)] + [lower is not None or upper is not None]
        if sum(given) != 1:
            raise ModelError(
                "Uncertain takes exactly one of: bound, rel=, or lower=/upper= "
                f"(got nominal={nominal}, bound={bound}, rel={rel}, lower={lower}, upper={upper})"
            )
        if nominal == 0.0 or not math.isfinite(nominal):
            raise ModelError(f"Uncertain needs a finite non-zero nominal value, got {nominal}")
        if bound is not None:
            b = float(bound)
            if b < 0 or not math.isfinite(b):
                raise ModelError(f"Uncertain bound must be finite and >= 0, got {bound}")
            lo, hi = -b, b
        elif rel is not None:
            r = float(rel)
            if r < 0 or not math.isfinite(r):
                raise ModelError(f"Uncertain rel must be finite and >= 0, got {rel}")
            lo, hi = -r * abs(nominal), r * abs(nominal)
        else:
            low = nominal if lower is None else float(lower)
            high = nominal if upper is None else float(upper)
            if not low <= nominal <= high:
                raise ModelError(
                    f"Uncertain interval [{low}, {high}] must contain the nominal value {nominal}"
                )
            lo, hi = low - nominal, high - nominal
        object.__setattr__(self, "nominal", nominal)
        object.__setattr__(self, "minus", lo)
        object.__setattr__(self, "plus", hi)

    @property
    def lower(self) -> float:
        """The smallest admissible value."""
        return self.nominal + self.minus

    @property
    def upper(self) -> float:
        """The largest admissible value."""
        return self.nominal + self.plus

    @property
    def interval(self) -> tuple[float, float]:
        """The interval of admissible values ``(lower, upper)``."""
        return (self.lower, self.upper)

    @property
    def symmetric(self) -> bool:
        """True when the interval is symmetric about the nominal value (to rounding)."""
        return math.isclose(self.plus, -self.minus, rel_tol=1e-12, abs_tol=1e-300)

    @property
    def bound(self) -> float:
        """The largest absolute deviation from the nominal value."""
        return max(self.plus, -self.minus)

    @property
    def delta_low(self) -> float:
        """Lower end of the relative deviation ``delta`` (``theta = nominal (1 + delta)``)."""
        return min(self.minus / self.nominal, self.plus / self.nominal)

    @property
    def delta_high(self) -> float:
        """Upper end of the relative deviation ``delta``."""
        return max(self.minus / self.nominal, self.plus / self.nominal)

    def __repr__(self) -> str:
        if self.symmetric:
            return f"Uncertain({self.nominal:g}, {self.bound:g})"
        return f"Uncertain({self.nominal:g}, lower={self.lower:g}, upper={self.upper:g})"


ParamLike = float | int | sp.Expr | Uncertain


class IntervalWarning(UserWarning):
    """An element's uncertain value reaches values the element cannot physically take."""


def interval_problem(
    value: Uncertain, quantity: str, *, nonnegative: bool = False, nonzero: bool = False
) -> str | None:
    """Why the interval of an element's uncertain value reaches unphysical values, or None.

    Parameters
    ----------
    value : Uncertain
    quantity : str
        What the value is, for the message (``"resistance"``, ``"ratio"``).
    nonnegative : bool
        The quantity must be ``>= 0`` (a resistance, a compliance, an inertia): an interval
        reaching below 0 is a problem; one reaching 0 is not (a BG-LFT bound may, as
        ``Uncertain(0.03, 0.03)`` does).
    nonzero : bool
        The quantity may have either sign but not change it (a gear or gyrator ratio): an
        interval that includes 0 is a problem.

    Returns
    -------
    str or None

    Examples
    --------
    >>> print(interval_problem(Uncertain(1.0, 2.0), "resistance", nonnegative=True))
    ... # doctest: +NORMALIZE_WHITESPACE
    its resistance interval [-1, 3] of Uncertain(1, 2) reaches negative values
    (a negative resistance would generate energy)
    >>> interval_problem(Uncertain(-30.0, 1.0), "ratio", nonzero=True) is None  # reversing
    True
    """
    lo, hi = value.interval
    where = f"its {quantity} interval [{lo:g}, {hi:g}] of {value!r}"
    if nonnegative and lo < 0:
        return f"{where} reaches negative values (a negative {quantity} would generate energy)"
    if nonzero and lo <= 0.0 <= hi:
        return f"{where} includes 0, where the {quantity} changes sign"
    return None


def check_interval(
    value: ParamLike,
    owner: str,
    quantity: str,
    *,
    nonnegative: bool = False,
    nonzero: bool = False,
) -> None:
    """Warn (:class:`IntervalWarning`, naming ``owner``) of an :func:`interval_problem`.

    A warning, not an error: the nominal model stays valid, and a diagnosis on the
    interval rejects it where it matters (an unbounded BG-LFT threshold); a campaign drawing
    values in it should be given narrower ``limits``.

    Examples
    --------
    >>> import warnings
    >>> with warnings.catch_warnings(record=True) as caught:
    ...     warnings.simplefilter("always")
    ...     check_interval(Uncertain(30.0, 40.0), "TF 'N'", "ratio", nonzero=True)
    >>> print(caught[0].message)  # doctest: +NORMALIZE_WHITESPACE
    TF 'N': its ratio interval [-10, 70] of Uncertain(30, 40) includes 0,
    where the ratio changes sign
    """
    if not isinstance(value, Uncertain):
        return
    problem = interval_problem(value, quantity, nonnegative=nonnegative, nonzero=nonzero)
    if problem:
        warnings.warn(f"{owner}: {problem}", IntervalWarning, stacklevel=_outside_level())


def _outside_level() -> int:
    """The ``stacklevel`` of the first caller outside bondgraph (and its dataclass inits)."""
    package = os.path.dirname(os.path.abspath(__file__)) + os.sep
    frame, level = sys._getframe(1), 1
    while frame is not None and (
        frame.f_code.co_filename.startswith(package) or frame.f_code.co_filename == "<string>"
    ):
        frame, level = frame.f_back, level + 1
    return level


def _check_value(value: object, owner: str) -> ParamLike:
    if isinstance(value, Uncertain | sp.Expr):
        return value
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise ModelError(
            f"parameter of {owner!r} must be a number, a sympy expression or Uncertain, "
            f"got {value!r}"
        )
    if not math.isfinite(float(value)):
        raise ModelError(f"parameter of {owner!r} must be finite, got {value!r}")
    return float(value)


def nominal_value(value: ParamLike) -> float | sp.Expr:
    """The nominal value of a parameter (a number, or the expression itself).

    Examples
    --------
    >>> nominal_value(Uncertain(3.0, 0.1)), nominal_value(2)
    (3.0, 2.0)
    """
    if isinstance(value, Uncertain):
        return value.nominal
    if isinstance(value, sp.Expr):
        return float(value) if value.is_number else value
    return float(value)


param_value = _check_value
