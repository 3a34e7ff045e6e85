"""Kinematics of the four-axis SCARA drilling robot (numpy only).

The chain is the paper's with its errors corrected (``docs/scara-kinematics.md``: the
link lengths on the right DH rows, theta3 in the tool rotation, the ``r2`` term of ``px``,
the sign of the Jacobian's quill entry, both elbow branches of the inverse)::

    0M4 = Rz(th1) Tz(d1) Tx(r1) . Rz(th2) Tx(r2) . Rz(th3) . Tz(-d4)

so that ``p = (r1 c1 + r2 c12, r1 s1 + r2 s12, d1 - d4)`` and the tool yaw is
``th1 + th2 + th3``.  Joint vectors are ``q = (theta1, theta2, theta3, d4)``.

Examples
--------
>>> import numpy as np
>>> robot = Scara()
>>> q = robot.ik([0.5, 0.2, 0.3], phi=0.1)
>>> np.allclose(robot.fk(q)[:3, 3], [0.5, 0.2, 0.3])
True
>>> robot.ik([0.05, 0.0, 0.3])  # doctest: +ELLIPSIS
Traceback (most recent call last):
...
robots.scara_kinematics.Unreachable: point (0.05, 0, 0.3): ... inner radius |r1 - r2| = 0.1 m
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from robots.dh import DHChain, KinematicsError, prismatic, revolute

__all__ = [
    "BOUNDARY_TOL",
    "SINGULAR_TOL",
    "Scara",
    "Singular",
    "Unreachable",
]

#: Slack on ``|D| <= 1`` and on the stroke limits, so that the exact workspace boundary
#: (computed in floating point) is reachable; values within it are clipped.
BOUNDARY_TOL = 1e-12

#: Default threshold on ``|sin theta2|`` below which :meth:`Scara.joint_rates` raises
#: :class:`Singular`.  At 1e-6 the joint rates would be amplified by about
#: ``1 / (r1 r2 1e-6)``, i.e. 8e6 s^-1 per m/s for the default arm.
SINGULAR_TOL = 1e-6


class Unreachable(KinematicsError):  # noqa: N818 (the name is the public API)
    """A Cartesian point lies outside the workspace; the message says why, with numbers."""


class Singular(KinematicsError):  # noqa: N818 (the name is the public API)
    """The arm is at (or too near) a singularity, ``sin theta2 = 0``: J cannot be inverted."""


def _wrap(angle: NDArray[np.float64]) -> NDArray[np.float64]:
    """Wrap angles to (-pi, pi]."""
    out = np.mod(angle + np.pi, 2.0 * np.pi) - np.pi
    return np.where(out <= -np.pi, out + 2.0 * np.pi, out)


def _fmt(x: float) -> str:
    return f"{x:.6g}"


@dataclass(frozen=True)
class Scara:
    """Kinematic model of the SCARA: two horizontal links, a tool roll and a quill.

    Parameters
    ----------
    r1, r2 : float
        Lengths of the first and second horizontal links (m), positive.
    d1 : float
        Height of the first link above the base (m), positive.
    d4_min, d4_max : float
        Stroke of the quill (joint 4, prismatic, positive downwards; m).

    Raises
    ------
    ValueError
        A length is not positive and finite, or ``d4_min >= d4_max``.

    Examples
    --------
    >>> [round(r, 12) for r in Scara(r1=0.4, r2=0.3, d1=0.5).reach]
    [0.1, 0.7]
    >>> Scara(r1=-1.0)
    Traceback (most recent call last):
    ...
    ValueError: Scara: r1 must be positive and finite, got -1.0
    """

    r1: float = 0.4
    r2: float = 0.3
    d1: float = 0.5
    d4_min: float = 0.0
    d4_max: float = 0.3

    def __post_init__(self) -> None:
        for name in ("r1", "r2", "d1", "d4_min", "d4_max"):
            value = getattr(self, name)
            try:
                x = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"Scara: {name} must be a real number, got {value!r}") from None
            if not math.isfinite(x) or (name in ("r1", "r2", "d1") and x <= 0.0):
                qualifier = "positive and finite" if name in ("r1", "r2", "d1") else "finite"
                raise ValueError(f"Scara: {name} must be {qualifier}, got {x!r}")
            object.__setattr__(self, name, x)
        if not self.d4_min < self.d4_max:
            raise ValueError(
                f"Scara: the stroke needs d4_min < d4_max, got [{self.d4_min}, {self.d4_max}]"
            )

    # -- geometry ------------------------------------------------------------------------

    @cached_property
    def chain(self) -> DHChain:
        """The standard-DH chain (the paper's Table 1 puts the link lengths one
        row low; here they are on rows 1 and 2).

        Rows (theta, d, a, alpha): (th1, d1, r1, 0), (th2, 0, r2, 0), (th3, 0, 0, 0),
        (0, -d4, 0, 0).

        Examples
        --------
        >>> Scara().chain.kinds
        ('revolute', 'revolute', 'revolute', 'prismatic')
        """
        return DHChain(
            [
                revolute(d=self.d1, a=self.r1, name="theta1"),
                revolute(a=self.r2, name="theta2"),
                revolute(name="theta3"),
                prismatic(sign=-1.0, name="d4"),
            ],
            name="scara",
        )

    @property
    def reach(self) -> tuple[float, float]:
        """Inner and outer horizontal radii of the workspace annulus, ``|r1-r2|, r1+r2``."""
        return abs(self.r1 - self.r2), self.r1 + self.r2

    @property
    def z_range(self) -> tuple[float, float]:
        """Lowest and highest tool height, ``d1 - d4_max`` and ``d1 - d4_min`` (m)."""
        return self.d1 - self.d4_max, self.d1 - self.d4_min

    # -- forward kinematics --------------------------------------------------------------

    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool pose 0M4 for ``q = (theta1, theta2, theta3, d4)``.

        Parameters
        ----------
        q : array_like
            Shape ``(4,)`` or ``(n, 4)``.

        Returns
        -------
        ndarray
            Shape ``(4, 4)`` or ``(n, 4, 4)``: rotation Rz(th1 + th2 + th3) (the paper
            omits theta3) and position ``(r1 c1 + r2 c12, r1 s1 + r2 s12, d1 - d4)`` (the
            paper's ``px`` lacks the ``r2`` term).

        Examples
        --------
        >>> Scara().fk([0.0, 0.0, 0.0, 0.1])[:3, 3].round(12)
        array([0.7, 0. , 0.4])
        """
        return self.chain.fk(q)

    def position(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool position ``p`` (the translation of :meth:`fk`), shape ``(3,)`` or ``(n, 3)``.

        Parameters
        ----------
        q : array_like
            Shape ``(4,)`` or ``(n, 4)``.

        Returns
        -------
        ndarray

        Examples
        --------
        >>> Scara().position([0.0, np.pi / 2, 0.0, 0.0]).round(12)
        array([0.4, 0.3, 0.5])
        """
        return self.fk(q)[..., :3, 3]

    # -- inverse kinematics --------------------------------------------------------------

    def ik(self, p: ArrayLike, phi: ArrayLike = 0.0, branch: int = +1) -> NDArray[np.float64]:
        """Analytic inverse kinematics: joints for tool position and yaw.

        The paper gives one elbow branch only and lets ``acos`` return NaN outside the
        workspace; here both branches, and an error that says why a point is unreachable.

        With ``D = (px^2 + py^2 - r1^2 - r2^2) / (2 r1 r2)``::

            theta2 = branch * acos(D)
            theta1 = atan2(py (r1 + r2 c2) - px r2 s2, px (r1 + r2 c2) + py r2 s2)
            theta3 = wrap(phi - theta1 - theta2)        in (-pi, pi]
            d4     = d1 - pz

        ``|D|`` within :data:`BOUNDARY_TOL` of 1 is clipped, so the boundary circles are
        reachable; so are stroke ends within the same tolerance.

        Parameters
        ----------
        p : array_like
            Tool position(s), shape ``(3,)`` or ``(n, 3)``.
        phi : float or array_like
            Tool yaw ``theta1 + theta2 + theta3`` (rad), scalar or shape ``(n,)``.
        branch : {+1, -1}
            Elbow branch: the sign of theta2 (``theta2`` in ``[0, pi]`` or ``[-pi, 0]``).

        Returns
        -------
        ndarray
            ``q = (theta1, theta2, theta3, d4)``, shape ``(4,)`` or ``(n, 4)``.

        Raises
        ------
        Unreachable
            A point is inside the inner radius, outside the outer radius or needs a quill
            extension outside ``[d4_min, d4_max]``; for a stack the message names the
            first bad point's index.
        ValueError
            Bad shapes, non-finite input or a branch other than +-1.

        Examples
        --------
        >>> robot = Scara()
        >>> robot.ik([0.0, 0.7, 0.3]).round(6)          # the outer boundary is reachable
        array([ 1.570796,  0.      , -1.570796,  0.2     ])
        >>> robot.ik([0.4, 0.3, 0.5], branch=-1).round(6)
        array([ 1.287002, -1.570796,  0.283794,  0.      ])
        """
        if branch not in (1, -1):
            raise ValueError(f"ik: branch must be +1 or -1, got {branch!r}")
        P = np.asarray(p, dtype=float)
        if P.ndim not in (1, 2) or P.shape[-1] != 3:
            raise ValueError(f"ik: p must have shape (3,) or (n, 3), got shape {P.shape}")
        single = P.ndim == 1
        P = np.atleast_2d(P)
        phi_arr = np.asarray(phi, dtype=float)
        if phi_arr.ndim > 1 or (phi_arr.ndim == 1 and phi_arr.shape[0] != P.shape[0]):
            raise ValueError(
                f"ik: phi must be a scalar or have shape ({P.shape[0]},), got {phi_arr.shape}"
            )
        phi_arr = np.broadcast_to(phi_arr, P.shape[:1])
        for arr, what in ((P, "p"), (phi_arr, "phi")):
            if not np.all(np.isfinite(arr)):
                idx = int(np.argwhere(~np.isfinite(arr))[0][0])
                raise ValueError(f"ik: {what} is not finite" + ("" if single else f" at {idx}"))
        px, py, pz = P[:, 0], P[:, 1], P[:, 2]
        r1, r2 = self.r1, self.r2
        D = (px * px + py * py - r1 * r1 - r2 * r2) / (2.0 * r1 * r2)
        d4 = self.d1 - pz
        self._check_reachable(P, D, d4, single)
        D = np.clip(D, -1.0, 1.0)
        d4 = np.clip(d4, self.d4_min, self.d4_max)
        th2 = branch * np.arccos(D)
        c2, s2 = np.cos(th2), np.sin(th2)
        k1, k2 = r1 + r2 * c2, r2 * s2
        th1 = np.arctan2(py * k1 - px * k2, px * k1 + py * k2)
        th3 = _wrap(phi_arr - th1 - th2)
        q = np.stack([th1, th2, th3, d4], axis=-1)
        return q[0] if single else q

    def _check_reachable(
        self,
        P: NDArray[np.float64],
        D: NDArray[np.float64],
        d4: NDArray[np.float64],
        single: bool,
    ) -> None:
        tol = BOUNDARY_TOL
        outer, inner = tol < D - 1.0, tol < -1.0 - D
        high, low = tol < self.d4_min - d4, tol < d4 - self.d4_max
        bad = outer | inner | high | low
        if not np.any(bad):
            return
        i = int(np.argmax(bad))
        where = "point (" + ", ".join(_fmt(v) for v in P[i]) + ")"
        if not single:
            where = f"point {i} {where[6:]}"
        rho = math.hypot(P[i, 0], P[i, 1])
        r_in, r_out = self.reach
        if outer[i]:
            reason = (
                f"horizontal reach rho = {_fmt(rho)} m is outside the outer radius "
                f"r1 + r2 = {_fmt(r_out)} m"
            )
        elif inner[i]:
            reason = (
                f"horizontal reach rho = {_fmt(rho)} m is inside the inner radius "
                f"|r1 - r2| = {_fmt(r_in)} m"
            )
        elif high[i]:
            reason = (
                f"quill extension d4 = d1 - pz = {_fmt(d4[i])} m is below the stroke "
                f"[{_fmt(self.d4_min)}, {_fmt(self.d4_max)}] m: the point is too high "
                f"(pz > d1 - d4_min = {_fmt(self.d1 - self.d4_min)} m)"
            )
        else:
            reason = (
                f"quill extension d4 = d1 - pz = {_fmt(d4[i])} m is beyond the stroke "
                f"[{_fmt(self.d4_min)}, {_fmt(self.d4_max)}] m: the point is too low "
                f"(pz < d1 - d4_max = {_fmt(self.d1 - self.d4_max)} m)"
            )
        raise Unreachable(f"{where}: {reason}")

    def is_reachable(self, p: ArrayLike) -> bool | NDArray[np.bool_]:
        """Whether :meth:`ik` accepts the point(s) ``p`` (shape ``(3,)`` or ``(n, 3)``).

        Parameters
        ----------
        p : array_like
            Shape ``(3,)`` or ``(n, 3)``.

        Returns
        -------
        bool or ndarray of bool

        Examples
        --------
        >>> Scara().is_reachable([[0.5, 0.0, 0.3], [0.8, 0.0, 0.3]])
        array([ True, False])
        """
        P = np.asarray(p, dtype=float)
        rho2 = P[..., 0] ** 2 + P[..., 1] ** 2
        D = (rho2 - self.r1**2 - self.r2**2) / (2.0 * self.r1 * self.r2)
        d4 = self.d1 - P[..., 2]
        tol = BOUNDARY_TOL
        ok = (np.abs(D) <= 1.0 + tol) & (d4 >= self.d4_min - tol) & (d4 <= self.d4_max + tol)
        return bool(ok) if ok.ndim == 0 else ok

    # -- differential kinematics ---------------------------------------------------------

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Positional Jacobian ``dp / d(theta1, theta2, d4)``: the paper's eq. 11, corrected.

        Entry (3, 3) is -1, not the paper's +1, since ``pz = d1 - d4``.

        ::

            [[-r1 s1 - r2 s12, -r2 s12,  0],
             [ r1 c1 + r2 c12,  r2 c12,  0],
             [ 0,               0,      -1]]        det J = -r1 r2 sin(theta2)

        It is built from the DH chain by the standard formula; theta3 does not move the
        tool origin, so its column (zero) is dropped.

        Parameters
        ----------
        q : array_like
            Shape ``(4,)`` or ``(n, 4)``.

        Returns
        -------
        ndarray
            Shape ``(3, 3)`` or ``(n, 3, 3)``.

        Examples
        --------
        >>> Scara().jacobian([0.0, np.pi / 2, 0.0, 0.0]).round(12)
        array([[-0.3, -0.3,  0. ],
               [ 0.4,  0. ,  0. ],
               [ 0. ,  0. , -1. ]])
        """
        return self.chain.jacobian(q)[..., [0, 1, 3]]

    def _split_q(self, q: ArrayLike, what: str = "q") -> tuple[NDArray[np.float64], bool]:
        Q = np.asarray(q, dtype=float)
        if Q.ndim not in (1, 2) or Q.shape[-1] != 4:
            raise ValueError(f"{what} must have shape (4,) or (n, 4), got shape {Q.shape}")
        return np.atleast_2d(Q), Q.ndim == 1

    def _check_singular(self, s2: NDArray[np.float64], tol: float, single: bool) -> None:
        bad = np.abs(s2) < tol
        if np.any(bad):
            i = int(np.argmax(bad))
            where = "" if single else f" at sample {i}"
            raise Singular(
                f"Jacobian is singular{where}: |sin theta2| = {abs(s2[i]):.3g} < {tol:g} "
                "(arm stretched out or folded back, det J = -r1 r2 sin theta2)"
            )

    def joint_rates(
        self,
        q: ArrayLike,
        pdot: ArrayLike,
        phidot: ArrayLike = 0.0,
        *,
        tol: float = SINGULAR_TOL,
    ) -> NDArray[np.float64]:
        """Joint velocities for a tool velocity: ``J^-1 pdot`` (eq. 15), plus theta3.

        Entries (theta1, theta2, d4) solve ``J(q) qdot = pdot`` in closed form; the tool
        roll rate follows from the yaw rate, ``theta3dot = phidot - theta1dot - theta2dot``.

        Parameters
        ----------
        q : array_like
            Joints, shape ``(4,)`` or ``(n, 4)``.
        pdot : array_like
            Tool velocity, shape ``(3,)`` or ``(n, 3)``.
        phidot : float or array_like
            Tool yaw rate (rad/s), scalar or shape ``(n,)``.
        tol : float
            Raise :class:`Singular` when ``|sin theta2| < tol``.

        Returns
        -------
        ndarray
            ``qdot = (theta1dot, theta2dot, theta3dot, d4dot)``, shape ``(4,)`` or ``(n, 4)``.

        Raises
        ------
        Singular
            ``|sin theta2| < tol`` (for a stack, the first such sample is named).

        Examples
        --------
        >>> Scara().joint_rates([0.0, np.pi / 2, 0.0, 0.0], [0.0, 0.4, -0.1]).round(12)
        array([ 1. , -1. ,  0. ,  0.1])
        >>> Scara().joint_rates([0.0, 0.0, 0.0, 0.0], [0.0, 0.1, 0.0])  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        robots.scara_kinematics.Singular: Jacobian is singular: |sin theta2| = 0 < 1e-06 ...
        """
        Q, single = self._split_q(q)
        return self._rates(Q, pdot, phidot, tol, single)

    def _rates(
        self,
        Q: NDArray[np.float64],
        pdot: ArrayLike,
        phidot: ArrayLike,
        tol: float,
        single: bool,
    ) -> NDArray[np.float64]:
        V = np.asarray(pdot, dtype=float)
        if V.ndim not in (1, 2) or V.shape[-1] != 3:
            raise ValueError(f"pdot must have shape (3,) or (n, 3), got shape {V.shape}")
        V = np.atleast_2d(V)
        th1, th2 = Q[:, 0], Q[:, 1]
        s2 = np.sin(th2)
        self._check_singular(s2, tol, single)
        r1, r2 = self.r1, self.r2
        s1, c1 = np.sin(th1), np.cos(th1)
        s12, c12 = np.sin(th1 + th2), np.cos(th1 + th2)
        vx, vy, vz = V[:, 0], V[:, 1], V[:, 2]
        # Inverse of the planar 2x2 block [[-r1 s1 - r2 s12, -r2 s12], [r1 c1 + r2 c12, r2 c12]]
        det = r1 * r2 * s2
        w1 = (r2 * c12 * vx + r2 * s12 * vy) / det
        w2 = (-(r1 * c1 + r2 * c12) * vx - (r1 * s1 + r2 * s12) * vy) / det
        w3 = np.asarray(phidot, dtype=float) - w1 - w2
        out = np.stack(np.broadcast_arrays(w1, w2, w3, -vz), axis=-1) + 0.0
        return out[0] if single else out

    def joint_accelerations(
        self,
        q: ArrayLike,
        qdot: ArrayLike,
        pddot: ArrayLike,
        phiddot: ArrayLike = 0.0,
        *,
        tol: float = SINGULAR_TOL,
    ) -> NDArray[np.float64]:
        """Joint accelerations for a tool acceleration: ``J^-1 (pddot - Jdot qdot)``.

        Parameters
        ----------
        q, qdot : array_like
            Joints and joint rates, shape ``(4,)`` or ``(n, 4)``.
        pddot : array_like
            Tool acceleration, shape ``(3,)`` or ``(n, 3)``.
        phiddot : float or array_like
            Tool yaw acceleration (rad/s^2).
        tol : float
            Raise :class:`Singular` when ``|sin theta2| < tol``.

        Returns
        -------
        ndarray
            ``qddot``, shape ``(4,)`` or ``(n, 4)``.

        Raises
        ------
        Singular
            ``|sin theta2| < tol``.

        Examples
        --------
        >>> robot = Scara()
        >>> q = [0.0, np.pi / 2, 0.0, 0.0]
        >>> robot.joint_accelerations(q, [1.0, 0.0, -1.0, 0.0], [0.0, 0.0, 0.0]).round(6)
        array([ 0.75    , -2.083333,  1.333333,  0.      ])
        """
        Q, single = self._split_q(q)
        W, _ = self._split_q(qdot, "qdot")
        th1, th2 = Q[:, 0], Q[:, 1]
        w1, w12 = W[:, 0], W[:, 0] + W[:, 1]
        r1, r2 = self.r1, self.r2
        # Jdot qdot: the centripetal part of the tool acceleration.
        jdq = np.stack(
            [
                -r1 * np.cos(th1) * w1**2 - r2 * np.cos(th1 + th2) * w12**2,
                -r1 * np.sin(th1) * w1**2 - r2 * np.sin(th1 + th2) * w12**2,
                np.zeros_like(w1),
            ],
            axis=-1,
        )
        A = np.asarray(pddot, dtype=float)
        if A.ndim not in (1, 2) or A.shape[-1] != 3:
            raise ValueError(f"pddot must have shape (3,) or (n, 3), got shape {A.shape}")
        return self._rates(Q, np.atleast_2d(A) - jdq, phiddot, tol, single)
