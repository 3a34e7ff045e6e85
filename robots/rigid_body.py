"""Rigid-body dynamics evaluated numerically (Pinocchio) inside the ARRs.

A serial arm of more than three coupled revolute joints has a symbolic mass matrix too
large to derive or compile.  :class:`NumericIField` is an I-field whose port relation is
not written in sympy: in the ARRs each port's generalised force is a placeholder signal
``tau_<field>_<coordinate>`` that the evaluation computes numerically through the
derived-signal hook of :mod:`bondgraph.evaluation` (:class:`bondgraph.evaluation.DerivedSignal`).
The motor side of every ARR stays symbolic.

The port relation is Lagrange's equation as the symbolic I-field writes it, with the
velocities ``v`` of the ports (the flows the ARR computes, say ``omega_k / N_k``) and the
coordinates ``q`` (the encoders)::

    tau = d/dt p - c + g,   p = M(q) v,   c = dT/dq = 1/2 v^T dM/dq v = C(q, v)^T v

(Pinocchio's Coriolis matrix C, ``dM/dt = C + C^T``).  **The momentum form** (the
default of the filter, :class:`bondgraph.evaluation.RawTerms`): p, c and g hold no
derivative, so :meth:`RigidBody.momentum_terms` computes them on the raw samples and the
evaluation filters them as signals, p through ``sF``: the filtered port force is
``F[tau]`` exactly and the filter commutes with the mechanical ARRs.  Their bounds:

* parameters: the terms are linear in the inertial parameters pi; an uncertain physical
  parameter (a link's mass, a payload) moves pi along ``u`` by at most ``delta``; the
  regressor signals ``Y_p u``, ``Y_c u``, ``Y_g u`` (differences to a model with ``pi + s
  u``) are filtered the same way, and the part ``|sF[Y_p u] - F[Y_c u] + F[Y_g u]| delta``
  is exact;
* sensors: the raw error of each term over the sensor box, first order (``dp/dq`` from
  the RNEA derivatives, ``dp/dv = M``, ``dc/dv = (dp/dq)^T``, ``dc/dq`` by forward
  differences with their error, ``dg/dq``) plus a proven bound of the rest
  (:meth:`RigidBody.remainder_bounds`: Bernstein's inequality on M(q) and g(q),
  trigonometric polynomials of degree 2 and 1 in each revolute angle), plus rounding;
  the evaluation carries them through F (filtered) and ``sF`` (noise gain times running
  maximum).

**The filtered-law form** (``commute=False``, and method ``"exact"``)::

    tau = RNEA(q, v, vd) + (dM/dt along qd - v) v = RNEA(q, v, vd) + K(q, v) (qd - v)

on the filtered signals (the last term as ``(C(q, qd - v) + C(q, qd - v)^T) v``), its
bounds ``|Y u| delta`` with Pinocchio's torque regressor (``K``'s by a central
difference) and first-order sensor terms: the form of the symbolic path, which the
filter does not commute with.

Examples
--------
>>> import numpy as np
>>> rb = RigidBody.from_dh([(0.0, 0.0, 1.0, 0.0, "revolute")], [point_link(1, 2.0)])
>>> tau = rb.torques(np.zeros((1, 1)), np.zeros((1, 1)), np.ones((1, 1)))
>>> float(tau[0, 0])   # m l^2 qdd = 2 x 1 x 1
2.0
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import sympy as sp

from bondgraph.elements import IField
from bondgraph.elements import t as t_sym
from bondgraph.errors import ModelError
from bondgraph.evaluation import DerivedSignal, RawTerms
from bondgraph.uncertainty import Uncertain
from robots.dh import DHChain, Link

__all__ = [
    "NumericIField",
    "RigidBody",
    "payload_half_width",
    "point_link",
]


def point_link(frame: int, mass: float, com=(0.0, 0.0, 0.0), izz: float = 0.0) -> Link:
    """A lumped mass ``mass`` at ``com`` of DH frame ``frame`` (inertia ``izz`` about z).

    Examples
    --------
    >>> point_link(2, 0.5).mass
    0.5
    """
    return Link(frame, mass, tuple(com), ((0, 0, 0), (0, 0, 0), (0, 0, izz)))


def _pin():
    try:
        import pinocchio
    except ImportError as exc:  # pragma: no cover - pin is a dependency of the [robots] extra
        raise ModelError(
            "numeric rigid-body dynamics need Pinocchio: pip install 'bondgraph-fdi[robots]'"
        ) from exc
    return pinocchio


@dataclass
class RigidBody:
    """A Pinocchio model of a serial arm, with the bounds of its inertial parameters.

    Parameters
    ----------
    model : pinocchio.Model
        One 1-dof joint per coordinate (revolute or prismatic), in coordinate order.
    gravity : bool
        Whether the arm's weight is part of the port relation (a URDF arm: yes; an arm
        whose weight the graph carries as effort sources: no).
    directions : ndarray, optional
        (p, 10 njoints): how each uncertain parameter moves the inertial parameters
        (Pinocchio's order ``m, m c, I`` per joint body, about the joint frame), per unit.
        Independent uncertain entries of pi are rows of the identity.
    halfwidths : ndarray, optional
        (p,): each uncertain parameter's half-width; in the thresholds as
        ``sum_j |Y u_j| delta_j``.

    Examples
    --------
    >>> rb = RigidBody.from_dh([(0.0, 0.0, 0.5, 0.0)], [point_link(1, 1.0)])
    >>> rb.nv, rb.gravity
    (1, False)
    """

    model: Any
    gravity: bool = False
    directions: np.ndarray | None = None
    halfwidths: np.ndarray | None = None
    names: tuple[str, ...] = ()
    _data: Any = field(default=None, repr=False)
    _flat: Any = field(default=None, repr=False)  # the same model without gravity

    def __post_init__(self) -> None:
        pin = _pin()
        m = self.model
        if not self.gravity:
            m.gravity.linear = np.zeros(3)
        if m.nq != m.nv:
            raise ModelError(f"rigid body {m.name!r}: every joint must have one coordinate")
        U = np.zeros((0, 10 * self.nv)) if self.directions is None else self.directions
        self.directions = np.atleast_2d(np.asarray(U, dtype=float)).reshape(-1, 10 * self.nv)
        h = np.zeros(0) if self.halfwidths is None else self.halfwidths
        self.halfwidths = np.abs(np.asarray(h, dtype=float)).ravel()
        if self.halfwidths.shape != (self.directions.shape[0],):
            raise ModelError(
                f"rigid body {m.name!r}: {self.directions.shape[0]} uncertain directions "
                f"but {self.halfwidths.size} half-widths"
            )
        if not self.names:
            self.names = tuple(m.names[1:])
        self._data = m.createData()
        flat = pin.Model(m)
        flat.gravity.linear = np.zeros(3)
        self._flat = (flat, flat.createData())

    @property
    def nv(self) -> int:
        return int(self.model.nv)

    @property
    def uncertain(self) -> bool:
        """True when some inertial parameter has a nonzero half-width."""
        return bool(np.any(self.halfwidths > 0))

    @classmethod
    def from_dh(
        cls,
        rows: Sequence[Sequence[object]] | DHChain,
        links: Sequence[Link],
        *,
        gravity: float | None = None,
        uncertain: Mapping[int, float] | None = None,
    ) -> RigidBody:
        """The Pinocchio model of a DH chain carrying ``links``.

        Joint i turns (or slides) about z of DH frame i-1; the fixed part of its row
        ``Tz(d) Tx(a) Rx(alpha)`` places the next joint and the links on frame i.
        ``gravity`` (m/s^2, along -z of the base) puts the weight into the port relation;
        ``uncertain`` maps a link's index in ``links`` to the half-width of its mass (kg),
        the link's centre of mass and inertia per kg kept (a payload of uncertain mass).

        Examples
        --------
        >>> rb = RigidBody.from_dh([(0.0, 0.0, 1.0, 0.0)], [point_link(1, 2.0)],
        ...                        uncertain={0: 0.5})
        >>> rb.directions[0, :4].tolist(), rb.halfwidths.tolist()  # m, m c: x = 1 in the joint
        ([1.0, 1.0, 0.0, 0.0], [0.5])
        """
        pin = _pin()
        chain = rows if isinstance(rows, DHChain) else DHChain(rows)
        model = pin.Model()
        model.name = chain.name or "dh_arm"
        post = pin.SE3.Identity()  # the fixed part of the previous row
        parent = 0
        posts = []
        for k, j in enumerate(chain.joints):
            axis = np.array([0.0, 0.0, j.sign])
            place = post * pin.SE3(_rz(j.theta), np.zeros(3))
            if j.kind == "revolute":
                jm = pin.JointModelRZ() if j.sign > 0 else pin.JointModelRevoluteUnaligned(axis)
                fixed = pin.SE3(np.eye(3), np.array([0.0, 0.0, j.d]))
            else:
                place = place * pin.SE3(np.eye(3), np.array([0.0, 0.0, j.d]))
                jm = pin.JointModelPZ() if j.sign > 0 else pin.JointModelPrismaticUnaligned(axis)
                fixed = pin.SE3.Identity()
            parent = model.addJoint(parent, jm, place, j.name or f"q{k + 1}")
            post = fixed * pin.SE3(np.eye(3), np.array([j.a, 0.0, 0.0])) * pin.SE3(
                _rx(j.alpha), np.zeros(3)
            )
            posts.append(post)
        dirs, halves = [], []
        for idx, link in enumerate(links):
            if not 1 <= link.frame <= chain.ndof:
                raise ModelError(f"link {idx}: frame {link.frame} is not a frame of the chain")
            try:
                mass = float(link.mass)
                inertia = np.array(link.inertia, dtype=float)
            except TypeError:
                raise ModelError(
                    f"link {idx}: the numeric path needs numbers (mass {link.mass!r}); give "
                    "an uncertain mass as its nominal value and its half-width in `uncertain`"
                ) from None
            com = np.array(link.com, dtype=float)
            body = pin.Inertia(mass, com, inertia)
            model.appendBodyToJoint(link.frame, body, posts[link.frame - 1])
            if uncertain and idx in uncertain:
                per_kg = pin.Inertia(1.0, com, inertia / mass if mass else np.zeros((3, 3)))
                u = np.zeros(10 * chain.ndof)
                lo = 10 * (link.frame - 1)
                u[lo : lo + 10] = posts[link.frame - 1].act(per_kg).toDynamicParameters()
                dirs.append(u)
                halves.append(abs(float(uncertain[idx])))
        if gravity is not None:
            model.gravity.linear = np.array([0.0, 0.0, -float(gravity)])
        return cls(model, gravity=gravity is not None, directions=np.array(dirs),
                   halfwidths=np.array(halves))

    # -- numerics ------------------------------------------------------------------------
    def torques(self, q: np.ndarray, v: np.ndarray, vd: np.ndarray, qd: np.ndarray | None = None):
        """The port forces at every sample: RNEA(q, v, vd) (+ K(q, v)(qd - v)), (n, nv).

        Examples
        --------
        >>> rb = RigidBody.from_dh([(0.0, 0.0, 1.0, 0.0)], [point_link(1, 3.0)])
        >>> rb.torques(np.zeros((2, 1)), np.zeros((2, 1)), np.array([[1.0], [2.0]])).ravel()
        array([3., 6.])
        """
        pin = _pin()
        m, d = self.model, self._data
        out = np.empty((q.shape[0], self.nv))
        rnea = pin.rnea
        if qd is None:
            for s, (qs, vs, ws) in enumerate(zip(q, v, vd, strict=True)):
                out[s] = rnea(m, d, qs, vs, ws)
            return out
        # K(q, v) delta = dM/dt along delta, times v = (C(q, delta) + C(q, delta)^T) v
        # with Pinocchio's Coriolis matrix (dM/dt = C + C^T): one call, no derivatives
        fm, fd = self._flat
        coriolis = pin.computeCoriolisMatrix
        for s, (qs, vs, ws, ds) in enumerate(zip(q, v, vd, qd - v, strict=True)):
            C = coriolis(fm, fd, qs, ds)
            out[s] = rnea(m, d, qs, vs, ws) + (C + C.T) @ vs
        return out

    def evaluate(self, values: np.ndarray, zetas: np.ndarray, mixed: bool):
        """Port forces and their deviation bounds from the inputs ``(q, v, vd[, qd])``.

        ``values`` and ``zetas`` are (n, 3 nv) or (n, 4 nv) (``mixed``: the coordinates'
        rates ``qd`` differ from the ports' velocities ``v`` as expressions).  Returns
        ``(tau, dev)``, each (n, nv): ``dev = sum_j |Y u_j| delta_j + sum_x |dtau/dx|
        zeta_x`` (the inertial parameters exactly, the sensors to first order).
        """
        pin = _pin()
        n, nv = values.shape[0], self.nv
        q, v, vd = values[:, :nv], values[:, nv : 2 * nv], values[:, 2 * nv : 3 * nv]
        qd = values[:, 3 * nv :] if mixed else None
        tau = self.torques(q, v, vd, qd)
        dev = np.zeros((n, nv))
        sensors = bool(np.any(zetas > 0))
        if not (self.uncertain or sensors):
            return tau, dev
        m, d = self.model, self._data
        fm, fd = self._flat
        zero = np.zeros(nv)
        UT, half = self.directions.T, self.halfwidths
        for s in range(n):
            if self.uncertain:
                Y = pin.computeJointTorqueRegressor(m, d, q[s], v[s], vd[s]) @ UT
                if mixed:
                    Y += self._mixed_regressor(q[s], v[s], qd[s] - v[s]) @ UT
                dev[s] = np.abs(Y) @ half
            if not sensors:
                continue
            dq, dv, M = pin.computeRNEADerivatives(m, d, q[s], v[s], vd[s])
            M = np.triu(M) + np.triu(M, 1).T
            z = zetas[s]
            if mixed:
                K = pin.computeRNEADerivatives(fm, fd, q[s], zero, v[s])[0]
                dv = dv - K  # tau = rnea + K (qd - v): d/dv gets -K (K's own v-term: 2nd order)
                dev[s] += np.abs(K) @ z[3 * nv :]
            dev[s] += np.abs(dq) @ z[:nv] + np.abs(dv) @ z[nv : 2 * nv]
            dev[s] += np.abs(M) @ z[2 * nv : 3 * nv]
        return tau, dev


    def _mixed_regressor(self, q: np.ndarray, v: np.ndarray, delta: np.ndarray) -> np.ndarray:
        """The regressor of ``K(q, v) delta = d/de M(q + e delta) v`` (central difference)."""
        pin = _pin()
        size = float(np.max(np.abs(delta)))
        if size == 0.0:
            return np.zeros((self.nv, 10 * self.nv))
        fm, fd = self._flat
        h = 1e-5 / size
        zero = np.zeros(self.nv)
        up = pin.computeJointTorqueRegressor(fm, fd, q + h * delta, zero, v).copy()
        down = pin.computeJointTorqueRegressor(fm, fd, q - h * delta, zero, v)
        return (up - down) / (2 * h)

    # -- the momentum form -----------------------------------------------------------------
    def _direction_models(self) -> list:
        """Per uncertain direction u: models whose inertial parameters are ``pi0 + s u``,
        without and with gravity, and s.  p, ``C(q, v)^T v`` and g are linear in pi, so
        their regressors along u are the differences of the two models' values over s,
        exact to rounding (no derivative, no difference quotient)."""
        cache = self.__dict__.get("_dir_models")
        if cache is not None:
            return cache
        pin = _pin()
        fm = self._flat[0]
        out = []
        for j, u in enumerate(self.directions):
            pert = pin.Model(fm)
            s = 1.0
            for b in range(self.nv):
                du = u[10 * b : 10 * b + 10]
                mass = fm.inertias[b + 1].mass
                if du[0] < 0 and mass + s * du[0] <= 0:
                    s = min(s, 0.5 * mass / -du[0])
            for b in range(self.nv):
                du = u[10 * b : 10 * b + 10]
                if not np.any(du):
                    continue
                pi = fm.inertias[b + 1].toDynamicParameters() + s * du
                if not pi[0] > 0:
                    raise ModelError(
                        f"rigid body {self.model.name!r}: uncertain direction {j} changes "
                        f"the inertia of massless body {self.names[b]!r}; give it a mass"
                    )
                pert.inertias[b + 1] = pin.Inertia.FromDynamicParameters(pi)
            heavy = pin.Model(pert)
            heavy.gravity.linear = np.array(self.model.gravity.linear)
            out.append((pert, pert.createData(), heavy, heavy.createData(), s))
        self.__dict__["_dir_models"] = out
        return out

    def momentum_terms(
        self,
        q: np.ndarray,
        v: np.ndarray,
        zeta_q: np.ndarray | None = None,
        zeta_v: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The momentum form's raw terms, their sensor bounds and their regressors.

        The port force is ``tau = d/dt p - c + g`` with ``p = M(q) v`` the generalised
        momentum, ``c = dT/dq = C(q, v)^T v`` and ``g = g(q)`` (none without gravity), all
        free of derivatives.  At every sample of ``q`` and ``v`` (n, nv) this computes, in
        one loop over the samples (Pinocchio's CRBA, Coriolis matrix and gravity):

        ``value`` (3, n, nv)
            p, c and g;
        ``dev`` (3, n, nv)
            bounds of ``|f(q_m, v_m) - f(q, v)|`` for f = p, c, g over the sensor box
            ``|q - q_m| <= zeta_q``, ``|v - v_m| <= zeta_v`` (per sample, (n, nv)): the
            first-order term ``|J| zeta`` plus a proven bound of the rest (module
            docstring, :meth:`remainder_bounds`); zeros without sensor bounds;
        ``reg`` (3, n, nv, p)
            ``Y_p u_j``, ``Y_c u_j`` and ``Y_g u_j`` for each uncertain direction ``u_j``.

        Examples
        --------
        >>> rb = RigidBody.from_dh([(0.0, 0.0, 1.0, 0.0)], [point_link(1, 2.0)])
        >>> val, dev, reg = rb.momentum_terms(np.zeros((1, 1)), np.full((1, 1), 3.0))
        >>> float(val[0, 0, 0])   # p = m l^2 v = 2 x 1 x 3
        6.0
        """
        pin = _pin()
        q = np.asarray(q, dtype=float)
        v = np.asarray(v, dtype=float)
        n, nv = q.shape[0], self.nv
        fm, fd = self._flat
        ndir = self.directions.shape[0]
        value = np.zeros((3, n, nv))
        dev = np.zeros((3, n, nv))
        reg = np.zeros((3, n, nv, ndir))
        zq = np.zeros((n, nv)) if zeta_q is None else np.broadcast_to(zeta_q, (n, nv))
        zv = np.zeros((n, nv)) if zeta_v is None else np.broadcast_to(zeta_v, (n, nv))
        sensors = bool(np.any(zq > 0) or np.any(zv > 0))
        if sensors:
            self._check_enclosure(zq)
        crba, coriolis = pin.crba, pin.computeCoriolisMatrix
        grav = self.gravity
        dmodels = self._direction_models() if ndir else []
        p_, c_, g_ = value
        rp, rc, rg = reg
        # p = M(q) v and g(q) (and the directions' models' ones): RNEA over every sample in
        # one call each (Pinocchio's batch, one thread), in Fortran order
        Q = np.asfortranarray(q.T)
        V = np.asfortranarray(v.T)
        Z = np.zeros_like(Q, order="F")
        T = np.empty_like(Q, order="F")
        pools = self._pools()
        batch = pin.rneaInParallel
        batch(1, pools[0][0], Q, Z, V, T)
        p_[:] = T.T
        if grav:
            batch(1, pools[0][1], Q, Z, Z, T)
            g_[:] = T.T
        for j, (flat_pool, heavy_pool) in enumerate(pools[1:]):
            batch(1, flat_pool, Q, Z, V, T)
            rp[:, :, j] = T.T
            if grav:
                batch(1, heavy_pool, Q, Z, Z, T)
                rg[:, :, j] = T.T
        # c = C(q, v)^T v per sample (no batch of the Coriolis matrix), the sensor terms
        for s in range(n):
            qs, vs = q[s], v[s]
            cs = vs @ coriolis(fm, fd, qs, vs)
            c_[s] = cs
            for j, (pm, pd, _hm, _hd, _scale) in enumerate(dmodels):
                rc[s, :, j] = vs @ coriolis(pm, pd, qs, vs)
            if sensors:
                M = crba(fm, fd, qs)
                M = np.triu(M) + np.triu(M, 1).T
                dev[:, s] = self._first_order(M, qs, vs, zq[s], zv[s], cs)
        if ndir:
            scale = np.array([dm[-1] for dm in dmodels])
            reg -= value[..., None]
            reg /= scale
            if not grav:
                reg[2] = 0.0
        if sensors:
            dev += self.remainder_bounds(v, zq, zv)
        dev += self.rounding_bounds(v)
        return value, dev, reg

    #: relative rounding of the recursions behind p, c and g, on the sup bounds of their
    #: intermediate quantities (the ``sum |M_ab| |v_b|``...): ~100 operations of
    #: u = 1.1e-16, times 100 for margin (as :data:`bondgraph.evaluation.ROUNDING_RTOL`)
    RAW_RTOL: ClassVar[float] = 1e-12

    def rounding_bounds(self, v: np.ndarray) -> np.ndarray:
        """Bounds of the rounding of p, c and g (3, n, nv): :data:`RAW_RTOL` times ``Mb |v|``,
        ``|v|^T Mb |v|`` and ``Gb``.  Without them exact data at rest alarms on rounding
        (a pose where g vanishes and Pinocchio's g is 1e-15).

        Examples
        --------
        >>> rb = RigidBody.from_dh([(0.0, 0.0, 1.0, 0.0)], [point_link(1, 2.0)])
        >>> rb.rounding_bounds(np.ones((1, 1)))[:, 0, 0].tolist()
        [2e-12, 2e-12, 0.0]
        """
        Mb, Gb = self._sup_mass, self._sup_gravity
        va = np.abs(np.asarray(v, dtype=float))
        out = np.empty((3, *va.shape))
        out[0] = va @ Mb.T
        out[1] = np.einsum("na,ab,nb->n", va, Mb, va)[:, None]
        out[2] = Gb[None, :]
        return self.RAW_RTOL * out

    def _pools(self) -> list:
        """Pinocchio model pools (one thread) for the batched RNEA: (without gravity, with
        gravity) for the model, then for each direction's models."""
        cache = self.__dict__.get("_pool_list")
        if cache is None:
            pin = _pin()
            cache = [(pin.ModelPool(self._flat[0], 1), pin.ModelPool(self.model, 1))]
            for pm, _pd, hm, _hd, _s in self._direction_models():
                cache.append((pin.ModelPool(pm, 1), pin.ModelPool(hm, 1)))
            self.__dict__["_pool_list"] = cache
        return cache

    #: forward-difference step (rad) of dc/dq in the first-order sensor term: its error
    #: 2 h |v|^T Mb |v| and the rounding's 2e-12 |v|^T Mb |v| / h balance near 1e-6
    FD_STEP: ClassVar[float] = 1e-6

    def _first_order(self, M, q, v, zq, zv, c) -> np.ndarray:
        """``|J| zeta`` of p, c, g at one sample (3, nv), with dc/dq's difference error."""
        pin = _pin()
        m, d = self.model, self._data
        fm, fd = self._flat
        nv = self.nv
        dpdq = pin.computeRNEADerivatives(fm, fd, q, np.zeros(nv), v)[0]
        out = np.empty((3, nv))
        out[0] = np.abs(dpdq) @ zq + np.abs(M) @ zv
        # dc/dv = (dp/dq)^T exactly; dc/dq by forward differences of C(q, v)^T v
        h = self.FD_STEP
        coriolis = pin.computeCoriolisMatrix
        steps = self.__dict__.get("_fd_steps")
        if steps is None:
            steps = self.__dict__["_fd_steps"] = list(h * np.eye(nv))
        ends = np.empty((nv, nv))
        for k, e in enumerate(steps):
            ends[k] = v @ coriolis(fm, fd, q + e, v)
        dcdq = (ends - c).T / h
        # the difference's error: h/2 sup|d^2 c/dq_k^2| <= 2 h |v|^T Mb |v| (Bernstein,
        # remainder_bounds), plus the two values' rounding (rounding_bounds) over h
        va = np.abs(v)
        vmv = float(va @ self._sup_mass @ va)
        fd_err = 2.0 * h * vmv + 2.0 * self.RAW_RTOL * vmv / h
        out[1] = np.abs(dcdq) @ zq + fd_err * zq.sum() + np.abs(dpdq.T) @ zv
        if self.gravity:
            out[2] = np.abs(pin.computeGeneralizedGravityDerivatives(m, d, q)) @ zq
        else:
            out[2] = 0.0
        return out

    def _check_enclosure(self, zq: np.ndarray) -> None:
        kinds = [self.model.joints[i].shortname() for i in range(1, self.model.njoints)]
        for name, kind in zip(self.names, kinds, strict=True):
            if "Prismatic" in kind or kind.startswith("JointModelP"):
                raise ModelError(
                    f"rigid body {self.model.name!r}: joint {name!r} is prismatic; the "
                    "momentum form's sensor bound is proven for revolute joints only (give "
                    "its sensors no bound, use the symbolic rigid body, or evaluate with "
                    "commute=False: the law on the filtered signals, first-order sensor terms)"
                )

    @property
    def _sup_mass(self) -> np.ndarray:
        """``Mb[a, b] >= sup_q |M_ab(q)|`` over every pose (revolute joints, docstring)."""
        cache = self.__dict__.get("_mb")
        if cache is None:
            cache = self._sup_bounds()
            self.__dict__["_mb"] = cache
        return cache[0]

    @property
    def _sup_gravity(self) -> np.ndarray:
        """``Gb[i] >= sup_q |g_i(q)|`` over every pose."""
        self._sup_mass  # noqa: B018 - fills the cache
        return self.__dict__["_mb"][1]

    def _sup_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """``(Mb, Gb)``: ``M_aa <= sum_j m_j r_aj^2 + lambda_max(Ic_j)`` over the bodies j
        the joint a carries, ``r_aj`` the chain's lengths from joint a to body j's centre
        of mass (triangle inequality), ``|M_ab| <= sqrt(M_aa M_bb)`` (M is positive
        semi-definite) and ``|g_a| <= |g0| sum_j m_j r_aj``."""
        m = self.model
        nv = self.nv
        parents = list(m.parents)
        step = [float(np.linalg.norm(m.jointPlacements[i].translation)) for i in range(m.njoints)]
        diag = np.zeros(nv)
        gb = np.zeros(nv)
        g0 = float(np.linalg.norm(m.gravity.linear)) if self.gravity else 0.0
        for a in range(1, m.njoints):
            for j in range(1, m.njoints):
                path, k = 0.0, j
                while k not in (a, 0):
                    path += step[k]
                    k = parents[k]
                if k != a:
                    continue  # body j is not carried by joint a
                body = m.inertias[j]
                r = path + float(np.linalg.norm(body.lever))
                lam = float(np.max(np.linalg.eigvalsh(np.asarray(body.inertia))))
                diag[a - 1] += body.mass * r * r + max(lam, 0.0)
                gb[a - 1] += g0 * body.mass * r
            diag[a - 1] += float(m.armature[a - 1])
        return np.sqrt(np.outer(diag, diag)), gb

    def remainder_bounds(self, v: np.ndarray, zeta_q: np.ndarray, zeta_v: np.ndarray):
        """Bounds of the second-order rests of p, c and g over the sensor box (3, n, nv).

        Every entry of M(q) is a trigonometric polynomial of degree at most 2 in each
        revolute coordinate, and g(q) of degree 1 (docs/robots.md, section 2); Bernstein's
        inequality bounds their derivatives by the degree times the sup, which
        :meth:`_sup_bounds` bounds.  With ``Z = sum_k zeta_q,k`` and ``V = |v| + zeta_v``:
        ``R_p <= 2 Z^2 Mb V + 2 Z Mb zeta_v``, ``R_c <= zeta_v^T Mb zeta_v + 4 Z zeta_v^T
        Mb V + 2 Z^2 V^T Mb V`` and ``R_g <= Z^2 Gb / 2``.

        Examples
        --------
        >>> rb = RigidBody.from_dh([(0.0, 0.0, 1.0, 0.0)], [point_link(1, 2.0)])
        >>> rb.remainder_bounds(np.ones((1, 1)), np.zeros((1, 1)), np.full((1, 1), 0.1))[:, 0, 0]
        array([0.  , 0.02, 0.  ])
        """
        Mb, Gb = self._sup_mass, self._sup_gravity
        v = np.asarray(v, dtype=float)
        zq = np.broadcast_to(zeta_q, v.shape)
        zv = np.broadcast_to(zeta_v, v.shape)
        Z = zq.sum(axis=1, keepdims=True)
        V = np.abs(v) + zv
        out = np.empty((3, *v.shape))
        out[0] = 2 * Z**2 * (V @ Mb.T) + 2 * Z * (zv @ Mb.T)
        quad = lambda x, y: np.einsum("na,ab,nb->n", x, Mb, y)[:, None]  # noqa: E731
        out[1] = quad(zv, zv) + 4 * Z * quad(zv, V) + 2 * Z**2 * quad(V, V)
        out[2] = 0.5 * Z**2 * Gb[None, :]
        return out


def _rz(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@dataclass(frozen=True)
class NumericIField(IField):
    """An I-field whose port relation Pinocchio evaluates on the samples (see module).

    In the ARRs port k's force is the placeholder signal ``tau_<name>_<coordinate>``
    (a suffix ``_v2``... when an ARR reads the ports' velocities through other sensors);
    :meth:`derived_signals` tells :func:`bondgraph.evaluation.evaluate` how to compute
    it: in the momentum form on the raw samples (its ``raw`` terms p, c, g) and on the
    filtered signals otherwise.  The bond-graph :class:`~bondgraph.Simulator` cannot run
    this element (its mass matrix is a placeholder identity): simulate with the rigid body
    itself (:mod:`robots.six_axis` uses ``pinocchio.aba``).

    Parameters
    ----------
    name : str
    coordinates : sequence of str
    dynamics : RigidBody

    Examples
    --------
    >>> rb = RigidBody.from_dh([(0.0, 0.0, 1.0, 0.0)], [point_link(1, 2.0)])
    >>> arm = NumericIField("arm", ("q1",), dynamics=rb)
    >>> arm.lagrange_forces([sp.Function("w")(t_sym)], [sp.Function("q1")(t_sym)])
    [tau_arm_q1(t)]
    """

    mass_matrix: sp.ImmutableMatrix = field(default=None)  # type: ignore[assignment]
    dynamics: RigidBody | None = field(default=None, kw_only=True, compare=False)
    _variants: dict = field(default_factory=dict, kw_only=True, compare=False, repr=False)
    kind: ClassVar[str] = "IField"

    def __post_init__(self) -> None:
        n = len(tuple(self.coordinates))
        object.__setattr__(self, "mass_matrix", sp.ImmutableMatrix(sp.eye(n)))
        super().__post_init__()
        if not isinstance(self.dynamics, RigidBody):
            raise ModelError(f"NumericIField {self.name!r} needs dynamics=RigidBody(...)")
        if self.dynamics.nv != n:
            raise ModelError(
                f"NumericIField {self.name!r}: {n} coordinates but the rigid body has "
                f"{self.dynamics.nv} joints"
            )

    def _names(self, idx: int) -> tuple[str, ...]:
        tail = "" if idx == 0 else f"_v{idx + 1}"
        return tuple(f"tau_{self.name}_{c}{tail}" for c in self.coordinates)

    def lagrange_forces(self, v, q, time: sp.Symbol = t_sym) -> list[sp.Expr]:
        """The placeholder signals of the port forces for these velocities and coordinates."""
        key = (tuple(sp.sympify(x) for x in q), tuple(sp.sympify(x) for x in v))
        idx = self._variants.setdefault(key, len(self._variants))
        return [sp.Function(name)(time) for name in self._names(idx)]

    def mass(self, q, nominal: bool = True) -> sp.Matrix:
        """M(q) by Pinocchio's CRBA at numeric ``q`` (a float matrix)."""
        pin = _pin()
        rb = self.dynamics
        M = pin.crba(rb.model, rb._data, np.asarray(q, dtype=float))
        return sp.Matrix(np.triu(M) + np.triu(M, 1).T)

    def derived_signals(self) -> list[DerivedSignal]:
        """One :class:`~bondgraph.evaluation.DerivedSignal` per velocity variant met."""
        out = []
        for (q, v), idx in sorted(self._variants.items(), key=lambda kv: kv[1]):
            qd = tuple(sp.diff(x, t_sym) for x in q)
            vd = tuple(sp.diff(x, t_sym) for x in v)
            mixed = any(sp.simplify(a - b) != 0 for a, b in zip(qd, v, strict=True))
            inputs = (*q, *v, *vd, *(qd if mixed else ()))

            def fn(values, zetas, mixed=mixed):
                return self.dynamics.evaluate(values, zetas, mixed)

            # the momentum form needs q and v free of derivatives (encoders, motor speeds);
            # a variant whose velocities are an encoder's rate (a joint read through its
            # torque sensor) keeps the law on the filtered signals
            raw = None if any(x.has(sp.Derivative) for x in (*q, *v)) else self._raw_terms(q, v)
            out.append(DerivedSignal(self._names(idx), inputs, fn, owner=self.name, raw=raw))
        return out

    def _raw_terms(self, q, v) -> RawTerms:
        """The momentum form ``tau = d/dt p - c + g`` on the raw samples of ``q``, ``v``."""
        rb = self.dynamics
        nv = rb.nv
        k = 3 if rb.gravity else 2

        def fn(values, zetas):
            val, dev, reg = rb.momentum_terms(values[:, :nv], values[:, nv:], zetas[:, :nv],
                                              zetas[:, nv:])
            return val[:k], dev[:k], reg[:k]

        return RawTerms(("p", "c", "g")[:k], (1, 0, 0)[:k], (1.0, -1.0, 1.0)[:k], (*q, *v), fn,
                        tuple(float(h) for h in rb.halfwidths))

    def renamed(self, names: Mapping[str, str]) -> NumericIField:
        return NumericIField(
            names.get(self.name, self.name),
            tuple(names.get(c, c) for c in self.coordinates),
            params=tuple(sorted((names.get(k, k), val) for k, val in self.params)),
            dynamics=self.dynamics,
        )

    def __repr__(self) -> str:
        return f"NumericIField({self.name!r}, coordinates={self.coordinates})"


def payload_half_width(payload: Uncertain | float) -> float:
    """The half-width of an uncertain payload (kg), the larger side.

    Examples
    --------
    >>> payload_half_width(Uncertain(0.75, 0.75))
    0.75
    """
    if isinstance(payload, Uncertain):
        return float(max(payload.nominal - payload.lower, payload.upper - payload.nominal))
    return 0.0
