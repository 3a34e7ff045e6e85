"""The mass matrix without ``trigsimp`` of the expanded entries (issue 13, item 5).

:meth:`robots.dh.DHChain.mass_matrix` now rewrites each entry exactly as a sum of sines and
cosines of sums of angles before ``trigsimp`` (``simplify="fourier"``); the former path,
``trigsimp`` of the expanded entries (``simplify="trigsimp"``), is the reference.  Both
must give the same expressions (structurally, so that the derived ARRs keep their text),
their difference must simplify to 0, and both must agree numerically at random poses with
a third computation: M = sum m Jv^T Jv + Jw^T I Jw from the chain's numeric frames and
Jacobians, by finite differences of the centre of mass.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

from robots.dh import DHChain, DHError, Link, _fourier_form, prismatic, revolute
from robots.scara import Scara
from robots.scara_plant import _links


def _scara_links():
    robot = Scara()
    return robot.chain, _links(robot)


def _spatial():
    chain = DHChain(
        [revolute(a=0.4, offset=0.3), revolute(a=0.3, alpha=math.pi / 2), prismatic(a=0.1)]
    )
    return chain, [Link.rod(1, 1.0, 0.4), Link.rod(2, 2.0, 0.3), Link.point(3, 0.5, 0.01)]


def _planar():
    chain = DHChain([revolute(a=1.0), revolute(a=1.0)])
    return chain, [Link.point(1, sp.Symbol("m1")), Link.point(2, sp.Symbol("m2"))]


def _numeric_mass(chain: DHChain, links, q: np.ndarray, subs) -> np.ndarray:
    """M(q) from the numeric frames: centre-of-mass Jacobians by central differences."""
    n = chain.ndof
    M = np.zeros((n, n))

    def com(qq, link):
        T = chain.frames(qq)[link.frame]
        return T[:3, :3] @ np.asarray(link.com, dtype=float) + T[:3, 3]

    for link in links:
        mass = float(sp.sympify(link.mass).subs(subs))
        h = 1e-6
        Jv = np.column_stack(
            [(com(q + h * e, link) - com(q - h * e, link)) / (2 * h) for e in np.eye(n)]
        )
        F = chain.frames(q)
        Jw = np.zeros((3, n))
        for j in range(link.frame):
            if chain.joints[j].kind == "revolute":
                Jw[:, j] = chain.joints[j].sign * F[j][:3, 2]
        R = F[link.frame][:3, :3]
        Ic = np.asarray(link.inertia, dtype=float)
        M += mass * Jv.T @ Jv + Jw.T @ R @ Ic @ R.T @ Jw
    return M


@pytest.mark.parametrize("build", [_scara_links, _spatial, _planar], ids=["scara", "3dof", "2dof"])
def test_fourier_path_equals_trigsimp_path(build):
    chain, links = build()
    q = chain.coordinates()
    fast = chain.mass_matrix(links)
    ref = chain.mass_matrix(links, simplify="trigsimp")
    assert fast.shape == ref.shape
    for i in range(fast.rows):
        for j in range(fast.cols):
            assert fast[i, j] == ref[i, j], (i, j, fast[i, j], ref[i, j])
            assert sp.simplify(fast[i, j] - ref[i, j]) == 0
    masses = sorted((s for s in fast.free_symbols if s not in q), key=str)
    rng = np.random.default_rng(0)
    f_num = sp.lambdify([q, masses], fast, "numpy")
    for _ in range(5):
        qv = rng.uniform(-math.pi, math.pi, chain.ndof)
        mv = rng.uniform(0.0, 2.0, len(masses))
        subs = dict(zip(masses, mv, strict=True))
        got = np.asarray(f_num(qv, mv), dtype=float)
        want = np.asarray(ref.subs({**dict(zip(q, qv, strict=True)), **subs}), dtype=float)
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
        # a third computation, from the numeric frames (differences: 1e-7 relative)
        np.testing.assert_allclose(got, _numeric_mass(chain, links, qv, subs), atol=1e-6)


def test_fourier_form_by_hand():
    q1, q2, m = sp.symbols("q1 q2 m")
    assert _fourier_form(m * sp.cos(q1) ** 2 + m * sp.sin(q1) ** 2) == m
    c12 = sp.cos(q1) * sp.cos(q2) - sp.sin(q1) * sp.sin(q2)
    assert _fourier_form(c12) == sp.cos(q1 + q2)
    # 2 sin cos = sin(2 q); cos^2 - sin^2 = cos(2 q)
    assert _fourier_form(2 * sp.sin(q1) * sp.cos(q1)) == sp.sin(2 * q1)
    assert _fourier_form(sp.cos(q1) ** 2 - sp.sin(q1) ** 2) == sp.cos(2 * q1)
    e = sp.cos(q1) ** 3 * sp.sin(q2) + q2**2 * sp.sin(q1) ** 2
    assert sp.simplify(_fourier_form(e) - e) == 0


def test_unknown_simplify_is_refused():
    chain, links = _planar()
    with pytest.raises(DHError, match="simplify"):
        chain.mass_matrix(links, simplify="none")
