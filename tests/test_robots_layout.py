"""The layout of :mod:`robots`: no import cycle, one DH chain for kinematics and dynamics.

The cycle check reads the sources (every ``import`` statement, also those inside functions)
and looks for strongly connected groups of modules; the DH checks compare the chain's
symbolic side with its numeric side and with entries of the SCARA's mass matrix derived by
hand.
"""

from __future__ import annotations

import ast
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from robots.dh import DHChain, DHError, Link, prismatic, revolute
from robots.path import CartesianPath, Waypoint
from robots.scara import ARM, PAYLOAD, Scara, scara_bond_graph
from robots.scara_trajectory import ScaraTrajectory

ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def _imports(package: Path) -> dict[str, set[str]]:
    """Module -> the package's modules it imports anywhere in its source."""
    mods = {f"robots.{f.stem}": f for f in package.glob("*.py") if f.stem != "__init__"}
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for name, path in mods.items():
        for node in ast.walk(ast.parse(path.read_text())):
            found: list[str] = []
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                found = [a.name for a in node.names]
            graph[name] |= {m for m in found if m in mods and m != name}
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected groups of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            group = []
            while True:
                w = stack.pop()
                group.append(w)
                if w == v:
                    break
            if len(group) > 1:
                out.append(sorted(group))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle_hidden_in_a_function(tmp_path):
    pkg = tmp_path / "robots"
    pkg.mkdir()
    (pkg / "a.py").write_text("import robots.b\n")
    (pkg / "b.py").write_text("def f():\n    from robots.a import x\n")
    (pkg / "c.py").write_text("from robots import a\n")
    assert _cycles(_imports(pkg)) == [["robots.a", "robots.b"]]


def test_no_import_cycle_between_robots_modules():
    graph = _imports(ROBOTS)
    assert {"robots.scara", "robots.trajectory", "robots.system", "robots.scenarios"} <= set(graph)
    assert _cycles(graph) == []


def test_the_kinematics_need_no_plant_and_the_path_no_robot():
    graph = _imports(ROBOTS)
    assert graph["robots.scara_kinematics"] == {"robots.dh"}
    assert graph["robots.path"] == set()
    assert graph["robots.dh"] == set()


# -- one DH chain ------------------------------------------------------------------------


def test_symbolic_frames_agree_with_the_numeric_kinematics():
    robot = Scara(r1=0.45, r2=0.25, d1=0.6)
    q = sp.symbols("q1:5")
    tool = sp.lambdify(q, robot.chain.symbolic_frames(q)[-1], "numpy")
    for qv in np.random.default_rng(3).uniform(-3.0, 3.0, (20, 4)):
        np.testing.assert_allclose(np.array(tool(*qv), dtype=float), robot.fk(qv), atol=1e-14)


def test_scara_mass_matrix_entries_by_hand():
    # joint 4 moves the quill and the payload only, vertically: M44 = m_quill + m_payload;
    # joint 3 turns the tool and the quill about the vertical axis through the tool origin
    # (the payload is a point on it): M33 = I_tool + I_quill
    M = scara_bond_graph(preset="paper")["arm"].mass_matrix
    m = sp.Symbol(PAYLOAD)
    assert sp.simplify(M[3, 3] - (sp.nsimplify(ARM["m_quill"]) + m)) == 0
    assert sp.simplify(M[2, 2] - sp.nsimplify(ARM["I_tool"] + ARM["I_quill"])) == 0
    assert M[2, 3] == 0 and M[0, 3] == 0  # vertical motion is decoupled from the turns


def test_chain_mass_matrix_of_a_two_link_arm_by_hand():
    # point masses m1, m2 at the ends of links l1, l2 (standard result):
    # M11 = (m1 + m2) l1^2 + m2 l2^2 + 2 m2 l1 l2 c2, M12 = m2 l2^2 + m2 l1 l2 c2, M22 = m2 l2^2
    l1, l2, m1, m2 = 0.5, 0.25, 2.0, 1.0
    chain = DHChain([revolute(a=l1), revolute(a=l2)])
    q1, q2 = sp.symbols("q1 q2")
    M = chain.mass_matrix([Link.point(1, m1), Link.point(2, m2)], [q1, q2])
    c2 = sp.cos(q2)
    R = sp.Rational
    expected = sp.Matrix(
        [
            [R(3, 4) * 1 + R(1, 16) + 2 * R(1, 8) * c2, R(1, 16) + R(1, 8) * c2],
            [R(1, 16) + R(1, 8) * c2, R(1, 16)],
        ]
    )
    assert sp.simplify(M - expected) == sp.zeros(2, 2)


def test_from_rows_reads_the_sympy_rows_into_one_chain():
    q1, q4 = sp.symbols("q1 q4")
    chain = DHChain.from_rows(
        [(q1 + sp.Rational(1, 2), 0.5, 0.4, 0), (0, -q4, 0, 0)], ["revolute", "prismatic"],
        [q1, q4],
    )
    assert chain.kinds == ("revolute", "prismatic")
    assert chain.joints[0].theta == 0.5 and chain.joints[1].sign == -1.0
    np.testing.assert_allclose(
        chain.fk([0.0, 0.1])[:3, 3], [0.4 * np.cos(0.5), 0.4 * np.sin(0.5), 0.4]
    )
    with pytest.raises(DHError, match="row 0"):
        DHChain.from_rows([(2 * q1, 0, 1, 0)], ["revolute"], [q1])
    with pytest.raises(DHError, match="frame 3"):
        DHChain([prismatic()]).mass_matrix([Link.point(3, 1.0)])


# -- the SCARA trajectory is a path ------------------------------------------------------


def test_scara_trajectory_is_its_path_without_delegating_methods():
    path = CartesianPath.from_waypoints([0.5, 0.0, 0.3], [Waypoint([0.5, 0.1, 0.3], 2.0, "m")])
    traj = ScaraTrajectory(path, Scara())
    assert isinstance(traj, CartesianPath) and traj.path is path
    for name in ("position", "velocity", "acceleration", "table", "segment_at", "segments"):
        assert name not in vars(ScaraTrajectory), name
    # halfway through a quintic move: half the distance, 15/8 of the mean speed
    np.testing.assert_allclose(traj.position(1.0), [0.5, 0.05, 0.3], atol=1e-15)
    np.testing.assert_allclose(traj.velocity(1.0), [0.0, 1.875 * 0.1 / 2.0, 0.0], atol=1e-15)
    assert traj.table() == [("m", 0.0, 2.0)] and traj.duration == 2.0
