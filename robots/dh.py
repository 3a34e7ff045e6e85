"""Serial kinematic chains described by standard Denavit-Hartenberg parameters.

Each row of a chain is one :class:`DHJoint` with the standard DH parameters
``(theta, d, a, alpha)``; the transform from frame ``i-1`` to frame ``i`` is

    A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).

A revolute joint adds its variable to ``theta`` and a prismatic joint adds it to ``d``;
the constant ``theta`` (revolute) or ``d`` (prismatic) is the joint's offset, and ``sign``
(+1 or -1) lets a joint variable enter with the opposite sense (``d = -d4`` for a quill
that moves down as ``d4`` grows).

The same chain gives the numeric kinematics (:meth:`DHChain.fk`, :meth:`DHChain.jacobian`)
and, exactly in sympy, the frames (:meth:`DHChain.symbolic_frames`) and the mass matrix of
the links carried by the frames (:meth:`DHChain.mass_matrix`, with :class:`Link`), so that
one table describes the robot for both.  A new robot is a few lines:

Examples
--------
>>> import numpy as np
>>> arm = DHChain([revolute(a=1.0), revolute(a=1.0)])   # planar two-link arm
>>> arm.fk([0.0, np.pi / 2])[:3, 3].round(12)
array([1., 1., 0.])
>>> arm.jacobian([0.0, np.pi / 2]).round(12)
array([[-1., -1.],
       [ 1.,  0.],
       [ 0.,  0.]])
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from fractions import Fraction
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # sympy is imported on first symbolic use: the numeric side needs numpy only
    import sympy as sp

__all__ = [
    "DHChain",
    "DHError",
    "DHJoint",
    "KinematicsError",
    "Link",
    "prismatic",
    "revolute",
]

JointKind = Literal["revolute", "prismatic"]


class KinematicsError(ValueError):
    """Root of the errors raised by the kinematics in :mod:`robots`.

    A :class:`ValueError`, so that callers that only know the standard library can catch it.
    """


class DHError(KinematicsError):
    """A DH row or a joint vector is invalid; the message names the row or the argument."""


def _finite_float(value: object, what: str) -> float:
    try:
        x = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise DHError(f"{what} must be a real number, got {value!r}") from None
    if not math.isfinite(x):
        raise DHError(f"{what} must be finite, got {x!r}")
    return x


def _dh_entries(ct: Any, st: Any, ca: Any, sa: Any, a: Any, d: Any) -> list[list[Any]]:
    """The entries of ``Rz(theta) Tz(d) Tx(a) Rx(alpha)``, for numpy arrays or sympy alike."""
    return [
        [ct, -st * ca, st * sa, a * ct],
        [st, ct * ca, -ct * sa, a * st],
        [0, sa, ca, d],
        [0, 0, 0, 1],
    ]


def _exact(x: float) -> sp.Expr:
    """A float as an exact sympy number: a rational multiple of pi when it is one, else the
    float's rational value (floats would leave 1e-18 debris that trigsimp cannot cancel)."""
    import sympy as sp

    turns = Fraction(x / math.pi).limit_denominator(720)
    if x != 0.0 and turns.denominator < 720 and float(turns) * math.pi == x:
        return sp.Rational(turns.numerator, turns.denominator) * sp.pi
    return sp.nsimplify(x, rational=True)


@dataclass(frozen=True)
class DHJoint:
    """One row of a standard DH table, with its joint variable.

    Parameters
    ----------
    theta : float
        Rotation about z_{i-1} (rad).  For a revolute joint, the offset added to the
        joint variable.
    d : float
        Translation along z_{i-1} (m).  For a prismatic joint, the offset added to the
        joint variable.
    a : float
        Translation along x_i (the link length, m).
    alpha : float
        Rotation about x_i (the link twist, rad).
    kind : {"revolute", "prismatic"}
        Which parameter the joint variable drives.
    sign : {1.0, -1.0}
        The variable enters as ``theta + sign * q`` or ``d + sign * q``.
    name : str
        A label used in error messages and reprs.

    Raises
    ------
    DHError
        A parameter is not a finite number, ``kind`` is unknown or ``sign`` is not +-1.

    Examples
    --------
    >>> DHJoint(d=0.5, a=0.4)
    DHJoint(theta=0.0, d=0.5, a=0.4, alpha=0.0, kind='revolute', sign=1.0, name='')
    >>> DHJoint(kind="screw")
    Traceback (most recent call last):
    ...
    robots.dh.DHError: DH row: kind must be 'revolute' or 'prismatic', got 'screw'
    """

    theta: float = 0.0
    d: float = 0.0
    a: float = 0.0
    alpha: float = 0.0
    kind: JointKind = "revolute"
    sign: float = 1.0
    name: str = ""

    def __post_init__(self) -> None:
        label = f"DH row {self.name!r}" if self.name else "DH row"
        for name in ("theta", "d", "a", "alpha", "sign"):
            object.__setattr__(self, name, _finite_float(getattr(self, name), f"{label}: {name}"))
        if self.kind not in ("revolute", "prismatic"):
            raise DHError(f"{label}: kind must be 'revolute' or 'prismatic', got {self.kind!r}")
        if self.sign not in (1.0, -1.0):
            raise DHError(f"{label}: sign must be +1 or -1, got {self.sign!r}")
        if not isinstance(self.name, str):
            raise DHError(f"DH row: name must be a string, got {self.name!r}")

    @property
    def offset(self) -> float:
        """The constant part of the driven parameter (``theta`` or ``d``)."""
        return self.theta if self.kind == "revolute" else self.d

    def transform(self, q: ArrayLike) -> NDArray[np.float64]:
        """The 4x4 transform from frame i-1 to frame i for joint value(s) ``q``.

        Parameters
        ----------
        q : array_like
            Joint value, scalar or any shape ``S``.

        Returns
        -------
        ndarray
            Shape ``S + (4, 4)``.

        Examples
        --------
        >>> DHJoint(a=2.0).transform(0.0)[:3, 3]
        array([2., 0., 0.])
        """
        q = np.asarray(q, dtype=float)
        if self.kind == "revolute":
            theta = self.theta + self.sign * q
            d = np.full_like(q, self.d)
        else:
            theta = np.full_like(q, self.theta)
            d = self.d + self.sign * q
        entries = _dh_entries(
            np.cos(theta), np.sin(theta), math.cos(self.alpha), math.sin(self.alpha), self.a, d
        )
        out = np.zeros((*q.shape, 4, 4))
        for i, row in enumerate(entries):
            for j, value in enumerate(row):
                out[..., i, j] = value
        return out

    def symbolic_transform(self, q: sp.Expr) -> sp.Matrix:
        """The same transform in exact sympy arithmetic, for the joint coordinate ``q``.

        Parameters
        ----------
        q : sympy.Expr
            The joint coordinate (usually a symbol).

        Returns
        -------
        sympy.Matrix
            4x4; the row's numbers as exact rationals (or rational multiples of pi).

        Examples
        --------
        >>> import sympy as sp
        >>> prismatic(sign=-1).symbolic_transform(sp.Symbol("d4"))[2, 3]
        -d4
        """
        import sympy as sp

        theta, d = _exact(self.theta), _exact(self.d)
        if self.kind == "revolute":
            theta = theta + _exact(self.sign) * q
        else:
            d = d + _exact(self.sign) * q
        alpha = _exact(self.alpha)
        ct, st, ca, sa = sp.cos(theta), sp.sin(theta), sp.cos(alpha), sp.sin(alpha)
        return sp.Matrix(_dh_entries(ct, st, ca, sa, _exact(self.a), d))


def revolute(
    d: float = 0.0,
    a: float = 0.0,
    alpha: float = 0.0,
    *,
    offset: float = 0.0,
    sign: float = 1.0,
    name: str = "",
) -> DHJoint:
    """A revolute DH row: ``theta = offset + sign * q``.

    Parameters
    ----------
    d, a, alpha : float
        The constant DH parameters of the row.
    offset : float
        The constant part of ``theta`` (rad).
    sign : {1.0, -1.0}
        Sense of the joint variable.
    name : str
        Label for messages.

    Returns
    -------
    DHJoint

    Examples
    --------
    >>> revolute(a=0.3).kind
    'revolute'
    """
    return DHJoint(theta=offset, d=d, a=a, alpha=alpha, kind="revolute", sign=sign, name=name)


def prismatic(
    theta: float = 0.0,
    a: float = 0.0,
    alpha: float = 0.0,
    *,
    offset: float = 0.0,
    sign: float = 1.0,
    name: str = "",
) -> DHJoint:
    """A prismatic DH row: ``d = offset + sign * q``.

    Parameters
    ----------
    theta, a, alpha : float
        The constant DH parameters of the row.
    offset : float
        The constant part of ``d`` (m).
    sign : {1.0, -1.0}
        Sense of the joint variable (-1 for a joint that moves against z_{i-1}).
    name : str
        Label for messages.

    Returns
    -------
    DHJoint

    Examples
    --------
    >>> prismatic(sign=-1).transform(0.1)[2, 3]
    np.float64(-0.1)
    """
    return DHJoint(theta=theta, d=offset, a=a, alpha=alpha, kind="prismatic", sign=sign, name=name)


@dataclass(frozen=True, init=False)
class DHChain:
    """An immutable serial chain of DH rows, base frame 0 to tool frame n.

    Parameters
    ----------
    joints : iterable of DHJoint or of (theta, d, a, alpha, kind) tuples
        The rows in order from the base.  A tuple row has 4 to 7 entries, in the order
        of the :class:`DHJoint` fields.
    name : str
        Label for reprs.

    Raises
    ------
    DHError
        The chain is empty or a row is invalid; the message names the row (index and name).

    Examples
    --------
    >>> chain = DHChain([(0.0, 0.5, 0.4, 0.0, "revolute"), (0.0, 0.0, 0.3, 0.0)])
    >>> chain.ndof, chain.kinds
    (2, ('revolute', 'revolute'))
    >>> DHChain([(0.0, 0.5, float("nan"), 0.0)])
    Traceback (most recent call last):
    ...
    robots.dh.DHError: row 0: DH row: a must be finite, got nan
    """

    joints: tuple[DHJoint, ...]
    name: str

    def __init__(self, joints: Iterable[DHJoint | Sequence[object]], name: str = "") -> None:
        rows: list[DHJoint] = []
        for i, row in enumerate(joints):
            if isinstance(row, DHJoint):
                rows.append(row)
                continue
            if isinstance(row, str) or not isinstance(row, Sequence) or not 4 <= len(row) <= 7:
                raise DHError(
                    f"row {i}: expected a DHJoint or a (theta, d, a, alpha[, kind, sign, name]) "
                    f"tuple, got {row!r}"
                )
            try:
                rows.append(DHJoint(*row))  # type: ignore[arg-type]
            except DHError as exc:
                raise DHError(f"row {i}: {exc}") from None
        if not rows:
            raise DHError("a DH chain needs at least one row")
        object.__setattr__(self, "joints", tuple(rows))
        object.__setattr__(self, "name", str(name))

    @property
    def ndof(self) -> int:
        """Number of joint variables (one per row)."""
        return len(self.joints)

    @property
    def kinds(self) -> tuple[str, ...]:
        """``"revolute"`` or ``"prismatic"`` for each row."""
        return tuple(j.kind for j in self.joints)

    def __len__(self) -> int:
        return self.ndof

    def _check_q(self, q: ArrayLike) -> NDArray[np.float64]:
        q = np.asarray(q, dtype=float)
        if q.ndim == 0 or q.shape[-1] != self.ndof:
            raise DHError(
                f"q must have shape ({self.ndof},) or (n, {self.ndof}), got shape {q.shape}"
            )
        if not np.all(np.isfinite(q)):
            bad = np.argwhere(~np.isfinite(q))[0]
            raise DHError(f"q has a non-finite value at index {tuple(int(b) for b in bad)}")
        return q

    def frames(self, q: ArrayLike) -> NDArray[np.float64]:
        """Poses of all frames 0..n in the base frame.

        Parameters
        ----------
        q : array_like
            Joint vector of shape ``(ndof,)``, or a stack of shape ``S + (ndof,)``.

        Returns
        -------
        ndarray
            Shape ``S + (ndof + 1, 4, 4)``; index 0 is the identity (the base frame).

        Examples
        --------
        >>> DHChain([revolute(a=1.0)]).frames([0.0]).shape
        (2, 4, 4)
        """
        q = self._check_q(q)
        lead = q.shape[:-1]
        out = np.empty((*lead, self.ndof + 1, 4, 4))
        T = np.broadcast_to(np.eye(4), (*lead, 4, 4))
        out[..., 0, :, :] = T
        for i, joint in enumerate(self.joints):
            T = T @ joint.transform(q[..., i])
            out[..., i + 1, :, :] = T
        return out

    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """Forward kinematics: the tool pose (frame n in frame 0).

        Parameters
        ----------
        q : array_like
            Shape ``(ndof,)`` or ``(m, ndof)`` (any leading shape works).

        Returns
        -------
        ndarray
            Shape ``(4, 4)`` or ``(m, 4, 4)``.

        Examples
        --------
        >>> DHChain([revolute(a=1.0)]).fk([[0.0], [np.pi]]).shape
        (2, 4, 4)
        """
        return self.frames(q)[..., -1, :, :]

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Positional (linear-velocity) Jacobian of the tool origin, ``dp/dq``.

        Column i is ``sign_i * z_{i-1} x (p - p_{i-1})`` for a revolute joint and
        ``sign_i * z_{i-1}`` for a prismatic one, with ``z_{i-1}`` and ``p_{i-1}`` the
        z axis and origin of frame i-1 and ``p`` the tool origin.

        Parameters
        ----------
        q : array_like
            Shape ``(ndof,)`` or ``(m, ndof)``.

        Returns
        -------
        ndarray
            Shape ``(3, ndof)`` or ``(m, 3, ndof)``.

        Examples
        --------
        >>> DHChain([prismatic(sign=-1)]).jacobian([0.2])
        array([[ 0.],
               [ 0.],
               [-1.]])
        """
        F = self.frames(q)
        z = F[..., :-1, :3, 2]  # S + (ndof, 3): z_{i-1}
        o = F[..., :-1, :3, 3]  # S + (ndof, 3): p_{i-1}
        p = F[..., -1:, :3, 3]  # S + (1, 3): tool origin
        cols = np.where(
            np.array([k == "revolute" for k in self.kinds])[:, None],
            np.cross(z, p - o),
            z,
        )
        cols = cols * np.array([j.sign for j in self.joints])[:, None] + 0.0  # no -0.0
        return np.swapaxes(cols, -1, -2)

    # -- the exact (sympy) side: frames and the mass matrix --------------------------------

    def coordinates(self, names: Sequence[str] | None = None) -> list[sp.Symbol]:
        """The joint coordinates as sympy symbols: ``names``, or ``q1 .. qn`` by default.

        Parameters
        ----------
        names : sequence of str, optional
            One name per row.

        Returns
        -------
        list of sympy.Symbol

        Raises
        ------
        DHError
            ``names`` does not have one entry per row.

        Examples
        --------
        >>> DHChain([revolute(a=1.0), revolute(a=1.0)]).coordinates()
        [q1, q2]
        """
        import sympy as sp

        names = [f"q{i + 1}" for i in range(self.ndof)] if names is None else list(names)
        if len(names) != self.ndof:
            raise DHError(
                f"chain {self.name!r}: {len(names)} coordinate names for {self.ndof} rows"
            )
        return [sp.Symbol(str(n)) for n in names]

    def symbolic_frames(self, q: Sequence[sp.Expr] | None = None) -> list[sp.Matrix]:
        """Poses of all frames 0..n in the base frame, exactly, as functions of ``q``.

        Parameters
        ----------
        q : sequence of sympy.Expr, optional
            One coordinate per row (default :meth:`coordinates`).

        Returns
        -------
        list of sympy.Matrix
            ``ndof + 1`` 4x4 matrices; index 0 is the identity.

        Examples
        --------
        >>> import sympy as sp
        >>> DHChain([revolute(a=1.0)]).symbolic_frames()[1][:2, 3].T
        Matrix([[cos(q1), sin(q1)]])
        """
        import sympy as sp

        q = self.coordinates() if q is None else list(q)
        if len(q) != self.ndof:
            raise DHError(f"chain {self.name!r}: {len(q)} coordinates for {self.ndof} rows")
        frames = [sp.eye(4)]
        for joint, qi in zip(self.joints, q, strict=True):
            frames.append(frames[-1] * joint.symbolic_transform(qi))
        return frames

    def mass_matrix(
        self,
        links: Sequence[Link],
        q: Sequence[sp.Expr] | None = None,
        *,
        simplify: Literal["fourier", "trigsimp"] = "fourier",
    ) -> sp.Matrix:
        """The mass matrix M(q) of the links carried by the frames: sum m Jv^T Jv + Jw^T I Jw.

        ``Jv`` is the Jacobian of a link's centre of mass, ``Jw`` its angular-velocity
        Jacobian (the z axes of the revolute joints before its frame), ``I`` its inertia
        about the centre of mass turned into the base frame.  The result is exact and
        simplified: each entry is a polynomial in the sines and cosines of the joint
        angles, which :func:`_fourier_form` rewrites exactly as a sum of sines and cosines
        of sums of angles (``cos(q1)**2 + sin(q1)**2`` becomes 1), and ``trigsimp`` then
        tidies that short sum (``simplify="fourier"``, the default).
        ``simplify="trigsimp"`` is the former path, ``trigsimp`` of the expanded entries
        (5-15 times slower, the same result on the robots of this package; kept as the
        reference the tests compare against).

        Parameters
        ----------
        links : sequence of Link
            Each on a frame 1..n of the chain; a mass may be a sympy expression.
        q : sequence of sympy.Expr, optional
            The joint coordinates (default :meth:`coordinates`).
        simplify : {"fourier", "trigsimp"}
            How the entries are simplified (above).

        Returns
        -------
        sympy.Matrix
            ``ndof x ndof``.

        Raises
        ------
        DHError
            A link is on a frame the chain does not have (the link is named by index), or
            ``simplify`` is neither method.

        Examples
        --------
        >>> DHChain([revolute(a=1.0)]).mass_matrix([Link.point(1, 2.0)])
        Matrix([[2]])
        >>> arm = DHChain([revolute(a=1.0), revolute(a=1.0)])
        >>> arm.mass_matrix([Link.point(1, 1.0), Link.point(2, 1.0)])[0, 0]
        2*cos(q2) + 3
        """
        import sympy as sp

        if simplify not in ("fourier", "trigsimp"):
            raise DHError(
                f"chain {self.name!r}: simplify must be 'fourier' or 'trigsimp', got {simplify!r}"
            )
        q = self.coordinates() if q is None else list(q)
        frames = self.symbolic_frames(q)
        n = self.ndof
        M = sp.zeros(n, n)
        for k, link in enumerate(links):
            if not 1 <= link.frame <= n:
                raise DHError(
                    f"link {k}: frame {link.frame} is not a frame of the chain {self.name!r} "
                    f"(1..{n})"
                )
            T = frames[link.frame]
            pc = (T * sp.Matrix([*map(_exact_any, link.com), 1]))[:3, 0]
            Jv = pc.jacobian(list(q))
            Jw = sp.zeros(3, n)
            for j in range(link.frame):
                if self.joints[j].kind == "revolute":
                    Jw[:, j] = _exact_any(self.joints[j].sign) * frames[j][:3, 2]
            Rm = T[:3, :3]
            Ic = sp.Matrix(link.inertia).applyfunc(_exact_any)
            M += _exact_any(link.mass) * Jv.T * Jv + Jw.T * Rm * Ic * Rm.T * Jw
        if simplify == "trigsimp":
            return M.applyfunc(lambda e: sp.trigsimp(sp.expand(e)))
        return M.applyfunc(lambda e: sp.trigsimp(_fourier_form(e)))

    @classmethod
    def from_rows(
        cls,
        rows: Sequence[Sequence[object]],
        kinds: Sequence[str],
        q: Sequence[object],
        name: str = "",
    ) -> DHChain:
        """A chain from sympy DH rows ``(theta, d, a, alpha)`` written with the coordinates.

        A revolute row's ``theta`` (a prismatic row's ``d``) must be ``offset + q_i`` or
        ``offset - q_i``; every other entry a number.

        Parameters
        ----------
        rows : sequence of (theta, d, a, alpha)
            Entries are numbers or sympy expressions of the coordinates.
        kinds : sequence of {"revolute", "prismatic"}
        q : sequence of sympy.Symbol or str
            The coordinate of each row.
        name : str
            Label for reprs and messages.

        Returns
        -------
        DHChain

        Raises
        ------
        DHError
            A row is not of that form (the row is named).

        Examples
        --------
        >>> import sympy as sp
        >>> q1, d2 = sp.symbols("q1 d2")
        >>> DHChain.from_rows([(q1, 0.5, 0.4, 0), (0, -d2, 0, 0)], ["revolute", "prismatic"],
        ...                   [q1, d2]).joints[1].sign
        -1.0
        """
        import sympy as sp

        if not len(rows) == len(kinds) == len(q):
            raise DHError(f"{len(rows)} rows, {len(kinds)} kinds and {len(q)} coordinates")
        joints = []
        for i, (row, kind, qi) in enumerate(zip(rows, kinds, q, strict=True)):
            var = sp.Symbol(qi) if isinstance(qi, str) else qi
            if len(row) != 4:
                raise DHError(f"row {i}: expected (theta, d, a, alpha), got {row!r}")
            theta, d, a, alpha = (sp.sympify(x) for x in row)
            driven = theta if kind == "revolute" else d
            sign = sp.diff(driven, var)
            offset = sp.expand(driven - sign * var)
            others = [theta, d, a, alpha]
            others[0 if kind == "revolute" else 1] = offset
            if sign not in (1, -1) or any(x.free_symbols for x in others):
                raise DHError(
                    f"row {i}: a {kind} row needs {'theta' if kind == 'revolute' else 'd'} = "
                    f"offset +- {var} and numbers elsewhere, got {tuple(row)!r}"
                )
            t, dd, aa, al = (float(x) for x in others)
            joints.append(DHJoint(t, dd, aa, al, kind, float(sign), str(var)))  # type: ignore[arg-type]
        return cls(joints, name=name)


def _power_terms(a: int, b: int) -> dict[int, sp.Expr]:
    """``cos(u)**a sin(u)**b`` as ``{k: c_k}`` with ``sum c_k exp(i k u)`` (exact)."""
    key = (a, b)
    if key not in _POWERS:
        import sympy as sp

        z = sp.Dummy("z")
        e = sp.expand(((z + 1 / z) / 2) ** a * ((z - 1 / z) / (2 * sp.I)) ** b)
        out: dict[int, sp.Expr] = {}
        for term in sp.Add.make_args(e):
            c, k = term.as_coeff_exponent(z)
            out[int(k)] = out.get(int(k), sp.S.Zero) + c
        _POWERS[key] = out
    return _POWERS[key]


_POWERS: dict[tuple[int, int], dict[int, sp.Expr]] = {}


def _fourier_form(expr: sp.Expr) -> sp.Expr:
    """``expr``, a polynomial in sines and cosines, as a sum of sines and cosines of sums.

    Each product of powers of ``cos(u)`` and ``sin(u)`` (for the arguments u of the
    expanded ``expr``) is written with ``exp(i k u)`` (:func:`_power_terms`), the terms of
    each frequency vector are collected, and each pair of opposite frequencies is put back
    as ``A cos(k . u) + B sin(k . u)``: an exact identity, what ``trigsimp`` of the
    expanded entries finds by search, and much faster.  Factors that are not such powers
    (masses, a prismatic joint's coordinate) stay in the coefficients.

    Examples
    --------
    >>> import sympy as sp
    >>> q1, q2 = sp.symbols("q1 q2")
    >>> _fourier_form(3 * sp.cos(q1)**2 + 3 * sp.sin(q1)**2)
    3
    >>> _fourier_form(sp.cos(q1)*sp.cos(q2) - sp.sin(q1)*sp.sin(q2))
    cos(q1 + q2)
    """
    import sympy as sp

    acc: dict[tuple, sp.Expr] = {}
    for term in sp.Add.make_args(sp.expand(expr)):
        rest = []
        powers: dict[sp.Expr, list[int]] = {}
        for f in sp.Mul.make_args(term):
            base, ex = f.as_base_exp()
            if isinstance(base, (sp.cos, sp.sin)) and ex.is_Integer and ex > 0:
                powers.setdefault(base.args[0], [0, 0])[isinstance(base, sp.sin)] += int(ex)
            else:
                rest.append(f)
        combos: dict[tuple, sp.Expr] = {(): sp.S.One}
        for u in sorted(powers, key=sp.default_sort_key):
            a, b = powers[u]
            combos = _times_powers(combos, u, _power_terms(a, b))
        coeff = sp.Mul(*rest)
        for k, v in combos.items():
            acc[k] = acc.get(k, sp.S.Zero) + coeff * v
    out = []
    seen: set[tuple] = set()
    for k, v in acc.items():
        if k in seen:
            continue
        opposite = tuple((u, -n) for u, n in k)
        seen.update((k, opposite))
        if not k:
            out.append(v)
            continue
        w = acc.get(opposite, sp.S.Zero)
        arg = sp.Add(*[n * u for u, n in k])
        # v exp(i arg) + w exp(-i arg) = (v + w) cos(arg) + i (v - w) sin(arg)
        out.append(sp.expand(v + w) * sp.cos(arg) + sp.expand(sp.I * (v - w)) * sp.sin(arg))
    return sp.expand(sp.Add(*out))


def _times_powers(combos: dict[tuple, sp.Expr], u: sp.Expr, terms: dict[int, sp.Expr]):
    """The frequency vectors of ``combos`` times ``sum c_k exp(i k u)``."""
    out: dict[tuple, sp.Expr] = {}
    for key, v in combos.items():
        for k, c in terms.items():
            nk = (*key, (u, k)) if k else key
            out[nk] = out.get(nk, 0) + v * c
    return out


def _exact_any(x: object) -> sp.Expr:
    """An exact sympy value of ``x``: floats inside (or as) an expression become exact."""
    import sympy as sp

    e = sp.sympify(x)
    return e.xreplace({f: _exact(float(f)) for f in e.atoms(sp.Float)})


@dataclass(frozen=True)
class Link:
    """A rigid link attached to DH frame ``frame`` (1-based: frame i moves with joint i).

    ``com`` is the centre of mass in that frame's coordinates, ``inertia`` the 3x3 inertia
    tensor about the centre of mass in the same axes.  The mass (or an inertia entry) may be
    a sympy expression: a payload, an uncertain mass.

    Examples
    --------
    >>> Link(frame=1, mass=4.0, com=(-0.2, 0, 0), inertia=((0, 0, 0), (0, 0, 0), (0, 0, 0.05)))
    Link(frame=1, mass=4.0, com=(-0.2, 0, 0), inertia=((0, 0, 0), (0, 0, 0), (0, 0, 0.05)))
    """

    frame: int
    mass: float | sp.Expr
    com: tuple[float, float, float] = (0, 0, 0)
    inertia: tuple[tuple[float, float, float], ...] = field(
        default=((0, 0, 0), (0, 0, 0), (0, 0, 0))
    )

    @classmethod
    def rod(cls, frame: int, mass: float, length: float) -> Link:
        """A slender rod along the frame's -x axis, ending at the frame origin (a DH link).

        Its centre of mass is at ``-length/2`` and its inertia about the y and z axes
        through the centre of mass is ``m L^2 / 12``.

        Examples
        --------
        >>> Link.rod(1, 3.0, 0.4).com
        (-0.2, 0, 0)
        """
        izz = mass * length**2 / 12
        return cls(frame, mass, (-length / 2, 0, 0), ((0, 0, 0), (0, izz, 0), (0, 0, izz)))

    @classmethod
    def point(cls, frame: int, mass: float | sp.Expr, izz: float = 0.0) -> Link:
        """A lumped mass at the frame origin with inertia ``izz`` about the frame's z axis.

        Examples
        --------
        >>> Link.point(2, 0.8).inertia[2]
        (0, 0, 0.0)
        """
        return cls(frame, mass, (0, 0, 0), ((0, 0, 0), (0, 0, 0), (0, 0, izz)))
