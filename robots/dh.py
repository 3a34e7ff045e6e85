"""Serial kinematic chains described by standard Denavit-Hartenberg parameters.

Each row of a chain is one :class:`DHJoint` with the standard DH parameters
``(theta, d, a, alpha)``; the transform from frame ``i-1`` to frame ``i`` is

    A_i = Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i).

A revolute joint adds its variable to ``theta`` and a prismatic joint adds it to ``d``;
the constant ``theta`` (revolute) or ``d`` (prismatic) is the joint's offset, and ``sign``
(+1 or -1) lets a joint variable enter with the opposite sense (``d = -d4`` for a quill
that moves down as ``d4`` grows).  A new robot is a few lines:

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
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DHChain",
    "DHError",
    "DHJoint",
    "KinematicsError",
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
        for field in ("theta", "d", "a", "alpha", "sign"):
            object.__setattr__(
                self, field, _finite_float(getattr(self, field), f"{label}: {field}")
            )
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
        ct, st = np.cos(theta), np.sin(theta)
        ca, sa = math.cos(self.alpha), math.sin(self.alpha)
        out = np.zeros((*q.shape, 4, 4))
        out[..., 0, 0] = ct
        out[..., 0, 1] = -st * ca
        out[..., 0, 2] = st * sa
        out[..., 0, 3] = self.a * ct
        out[..., 1, 0] = st
        out[..., 1, 1] = ct * ca
        out[..., 1, 2] = -ct * sa
        out[..., 1, 3] = self.a * st
        out[..., 2, 1] = sa
        out[..., 2, 2] = ca
        out[..., 2, 3] = d
        out[..., 3, 3] = 1.0
        return out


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
