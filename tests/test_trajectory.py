"""Quintic paths, SCARA joint references and the drilling task presets."""

from __future__ import annotations

import math

import numpy as np
import pytest

from robots.scara import Scara, Singular, Unreachable
from robots.trajectory import (
    PRESETS,
    CartesianPath,
    DrillTiming,
    ScaraTrajectory,
    Segment,
    TrajectoryError,
    Waypoint,
    drilling_task,
    plot_cartesian_path,
    plot_joints,
    plot_positions,
    quintic,
)

ROBOT = Scara()
TASKS = {name: drilling_task(ROBOT, preset=name) for name in ("paper", "catalog")}


def fk_position(q: np.ndarray) -> np.ndarray:
    th1, th2, d4 = q[..., 0], q[..., 1], q[..., 3]
    return np.stack(
        [
            0.4 * np.cos(th1) + 0.3 * np.cos(th1 + th2),
            0.4 * np.sin(th1) + 0.3 * np.sin(th1 + th2),
            0.5 - d4,
        ],
        axis=-1,
    )


def test_quintic_boundary_conditions_and_derivatives():
    s, ds, dds = quintic([0.0, 1.0])
    assert s.tolist() == [0.0, 1.0] and ds.tolist() == [0.0, 0.0] and dds.tolist() == [0.0, 0.0]
    tau = np.linspace(0.01, 0.99, 99)
    h = 1e-6
    s_p, ds_p, _ = quintic(tau + h)
    s_m, ds_m, _ = quintic(tau - h)
    _, ds, dds = quintic(tau)
    assert np.allclose((s_p - s_m) / (2 * h), ds, atol=1e-8)
    assert np.allclose((ds_p - ds_m) / (2 * h), dds, atol=1e-6)
    assert quintic(-1.0)[0] == 0.0 and quintic(2.0)[1] == 0.0


@pytest.mark.parametrize("name", ["paper", "catalog"])
def test_task_structure_and_duration(name):
    task = TASKS[name]
    assert task.duration == pytest.approx(12.0)
    names = [row[0] for row in task.table()]
    assert names == [
        "approach 1",
        "descend 1",
        "drill 1",
        "retract 1",
        "transfer 1-2",
        "descend 2",
        "drill 2",
        "retract 2",
        "transfer 2-3",
        "descend 3",
        "drill 3",
        "retract 3",
    ]
    for (_, _, e0), (_, s1, _) in zip(task.table(), task.table()[1:], strict=False):
        assert e0 == pytest.approx(s1)
    drills = [s for s in task.segments if s.name.startswith("drill")]
    assert all(s.is_dwell for s in drills)
    assert [s.p0 for s in drills] == [tuple(h) for h in PRESETS[name].holes]


@pytest.mark.parametrize("name", ["paper", "catalog"])
def test_continuity_at_segment_joins(name):
    task = TASKS[name]
    eps = 1e-7
    for seg in task.segments[:-1]:
        t = seg.end
        for f, tol in ((task.position, 1e-12), (task.velocity, 1e-6), (task.acceleration, 1e-4)):
            assert np.allclose(f(t - eps), f(t + eps), atol=tol), (seg.name, f.__name__)
        assert np.allclose(task.velocity(t), 0.0, atol=1e-15)
        assert np.allclose(task.acceleration(t), 0.0, atol=1e-15)


@pytest.mark.parametrize("name", ["paper", "catalog"])
def test_zero_velocity_while_drilling(name):
    task = TASKS[name]
    for seg in task.segments:
        if seg.name.startswith("drill"):
            t = np.linspace(seg.start, seg.end, 50)
            assert np.all(task.velocity(t) == 0.0)
            assert np.all(task.acceleration(t) == 0.0)
            assert np.all(task.joints(t).qdot == 0.0)


@pytest.mark.parametrize("name", ["paper", "catalog"])
def test_cartesian_derivatives_against_finite_differences(name):
    task = TASKS[name]
    t = np.linspace(0.0, 12.0, 2401) + 1.234e-4  # off the joins, where the jerk jumps
    h = 1e-5
    v_fd = (task.position(t + h) - task.position(t - h)) / (2 * h)
    a_fd = (task.velocity(t + h) - task.velocity(t - h)) / (2 * h)
    scale_v = np.abs(task.velocity(t)).max()
    scale_a = np.abs(task.acceleration(t)).max()
    assert np.abs(v_fd - task.velocity(t)).max() < 1e-6 * scale_v
    assert np.abs(a_fd - task.acceleration(t)).max() < 1e-5 * scale_a


@pytest.mark.parametrize("name", ["paper", "catalog"])
def test_joint_references_against_finite_differences_and_fk(name):
    task = TASKS[name]
    t = np.linspace(0.0, 12.0, 1201) + 1.234e-4
    h = 1e-5
    ref = task.joints(t)
    assert np.allclose(fk_position(ref.q), task.position(t), atol=1e-12)
    qp, qm = task.joints(t + h), task.joints(t - h)
    assert np.abs((qp.q - qm.q) / (2 * h) - ref.qdot).max() < 1e-6 * np.abs(ref.qdot).max()
    assert np.abs((qp.qdot - qm.qdot) / (2 * h) - ref.qddot).max() < 1e-5 * np.abs(ref.qddot).max()
    assert np.allclose(ref.q[:, 0] + ref.q[:, 1] + ref.q[:, 2], task.phi, atol=1e-12)


@pytest.mark.parametrize("name", ["paper", "catalog"])
def test_joint_2_moves_at_the_fault_time(name):
    task = TASKS[name]
    seg = task.segment_at(6.0)
    assert not seg.is_dwell and seg.start < 6.0 < seg.end
    q6 = task.joints(6.0)
    floor = 1e-3 if name == "paper" else 0.05
    assert abs(q6.qdot[1]) > floor
    # independently: theta2 changes across a short window around t = 6 s
    q = task.joints(np.array([5.9, 6.1])).q
    assert abs(q[1, 1] - q[0, 1]) > 0.1 * floor


@pytest.mark.parametrize("name", ["paper", "catalog"])
def test_no_singularity_along_the_path(name):
    task = TASKS[name]
    q = task.joints(np.linspace(0.0, 12.0, 6001)).q
    sampled = np.abs(np.sin(q[:, 1])).min()
    assert sampled > 0.5
    assert task.min_abs_sin_theta2 <= sampled + 1e-12
    assert task.min_abs_sin_theta2 == pytest.approx(sampled, abs=1e-3)


def test_paper_preset_is_slow_enough_for_the_papers_motors():
    task = TASKS["paper"]
    t = np.linspace(0.0, 12.0, 12001)
    q = task.joints(t).q
    rates = np.abs(np.diff(q, axis=0) / np.diff(t)[:, None]).max(axis=0)
    assert np.all(rates[:3] < 0.01), rates  # rad/s, revolute joints
    assert rates[3] < 0.01  # m/s, quill
    assert np.allclose(task.peak_joint_speeds(), rates, rtol=0.01)
    holes = np.array(PRESETS["paper"].holes)
    gaps = np.linalg.norm(np.diff(holes, axis=0), axis=1)
    assert np.all((gaps > 0.002) & (gaps < 0.01))  # millimetres apart
    assert 0.001 <= PRESETS["paper"].descent <= 0.005


def test_catalog_preset_is_full_size():
    task = TASKS["catalog"]
    t = np.linspace(0.0, 12.0, 12001)
    speed = np.linalg.norm(task.velocity(t), axis=1).max()
    assert 0.4 < speed < 0.6
    holes = np.array(PRESETS["catalog"].holes)
    gaps = np.linalg.norm(np.diff(holes, axis=0), axis=1)
    assert np.all((gaps > 0.25) & (gaps < 0.4))
    assert PRESETS["catalog"].descent == pytest.approx(0.05)


def test_shapes_and_times_outside_the_path():
    task = TASKS["catalog"]
    assert task.position(1.0).shape == (3,)
    assert task.position(np.zeros(7)).shape == (7, 3)
    assert task.position(np.zeros((2, 5))).shape == (2, 5, 3)
    ref = task.joints(3.0)
    assert ref.q.shape == ref.qdot.shape == ref.qddot.shape == (4,)
    assert np.allclose(task.position(-1.0), task.position(0.0))
    assert np.allclose(task.position(20.0), task.position(12.0))
    assert np.all(task.velocity([-1.0, 20.0]) == 0.0)
    with pytest.raises(ValueError, match="1-D"):
        task.joints(np.zeros((2, 2)))


def test_builder_and_validation():
    path = CartesianPath.from_waypoints(
        [0.5, 0.0, 0.3],
        [Waypoint([0.5, 0.2, 0.3], 2.0, "a"), Waypoint([0.5, 0.2, 0.3], 1.0, "b")],
        t0=1.0,
    )
    assert path.table() == [("a", 1.0, 3.0), ("b", 3.0, 4.0)]
    assert path.segments[0].peak_speed == pytest.approx(1.875 * 0.2 / 2.0)
    assert np.allclose(path.position(2.0), [0.5, 0.1, 0.3])
    with pytest.raises(TrajectoryError, match="duration"):
        Waypoint([0, 0, 0], 0.0, "x")
    with pytest.raises(TrajectoryError, match="position"):
        Waypoint([0, 0], 1.0, "x")
    with pytest.raises(TrajectoryError, match="start < end"):
        Segment("s", 1.0, 1.0, [0, 0, 0], [0, 0, 0])
    with pytest.raises(TrajectoryError, match=r"'b' starts at 1\.5"):
        CartesianPath(
            [Segment("a", 0, 1, [0, 0, 0], [0, 0, 0]), Segment("b", 1.5, 2, [0, 0, 0], [0, 0, 0])]
        )
    with pytest.raises(TrajectoryError, match="'b' starts at"):
        CartesianPath(
            [Segment("a", 0, 1, [0, 0, 0], [0, 0, 0]), Segment("b", 1, 2, [1, 0, 0], [1, 0, 0])]
        )
    with pytest.raises(TrajectoryError, match="at least one"):
        CartesianPath([])


def test_infeasible_paths_are_rejected_naming_the_segment():
    # Both ends reachable, but the straight line passes through the inner hole.
    through = CartesianPath.from_waypoints(
        [0.3, 0.05, 0.3], [Waypoint([-0.3, 0.05, 0.3], 1.0, "across")]
    )
    with pytest.raises(Unreachable, match=r"'across'.*inner radius"):
        ScaraTrajectory(through, ROBOT)
    near_outer = CartesianPath.from_waypoints(
        [0.5, 0.0, 0.3], [Waypoint([0.6999, 0.0, 0.3], 1.0, "stretch")]
    )
    with pytest.raises(Singular, match="'stretch'"):
        ScaraTrajectory(near_outer, ROBOT)
    crossing = CartesianPath.from_waypoints(
        [-0.45, -0.2, 0.3], [Waypoint([-0.3, -0.4, 0.3], 1.0, "behind")]
    )
    with pytest.raises(TrajectoryError, match=r"'behind'.*cut"):
        ScaraTrajectory(crossing, ROBOT)
    with pytest.raises(ValueError, match="unknown preset"):
        drilling_task(preset="lab")
    with pytest.raises(ValueError, match="transfer"):
        drilling_task(timing=DrillTiming(transfers=(3.0,)))


def test_custom_holes_timing_and_branch():
    holes = [(0.45, -0.1, 0.25), (0.5, 0.05, 0.25)]
    timing = DrillTiming(approach=1.0, transfers=(2.0,), home_return=1.5)
    task = drilling_task(ROBOT, holes=holes, preset="catalog", timing=timing, branch=-1)
    assert task.duration == pytest.approx(timing.total(2)) == pytest.approx(8.5)
    assert task.table()[-1][0] == "return home"
    assert np.allclose(task.position(0.0), task.position(8.5))
    assert np.allclose(task.position(0.0), [0.45, -0.1, 0.35])  # 2 x descent above hole 1
    q = task.joints(np.linspace(0, 8.5, 200)).q
    assert np.all(q[:, 1] < 0)
    assert np.allclose(fk_position(q), task.position(np.linspace(0, 8.5, 200)), atol=1e-12)


def test_plots_write_pngs(tmp_path):
    pytest.importorskip("matplotlib")
    task = TASKS["catalog"]
    for fn, name in (
        (plot_cartesian_path, "fig4.png"),
        (plot_positions, "fig5.png"),
        (plot_joints, "fig6.png"),
    ):
        out = fn(task, tmp_path / name, samples=300)
        assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert math.isfinite(task.min_abs_sin_theta2)
