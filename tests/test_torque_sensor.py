"""Joint torque sensors and sensor subsets of the servo joint.

* a one-joint arm with a torque sensor: its four ARRs are the relations written by hand,
  the motor-side one N (K i - Jm omega' - fm omega) = tau (no arm in it) and the arm-side
  one tau = m a^2 q'' (a point mass m at a), checked at random points of the signals on
  the symbolic path and, on the numeric path (Pinocchio), on data built to satisfy them;
* a subset of sensors gives one ARR per fitted sensor (the joint without sensors is just
  determined, each measured variable adds one redundancy); a subset the ARRs cannot watch
  is a DescriptionError naming the joint;
* the UR5 with torque sensors on joints 2 and 5: a 20-fold friction on joint 2, which the
  arm without them misses (docs/robots.md), is detected, isolated and its size is inside
  the guaranteed interval; the sensors come from the drive table in ``robot-fdi``.
"""

from __future__ import annotations

import json
import os
import zlib
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from robots import from_dh, from_urdf
from robots.describe import EXAMPLE_TABLE, DescriptionError, point_link, read_drive_table

if os.environ.get("CI") != "true":
    pytest.importorskip("pinocchio")

MASS, ARM = 2.0, 0.4  # a point mass at the end of a horizontal link
MOTOR = EXAMPLE_TABLE["motors"]["m24"]
GEAR = EXAMPLE_TABLE["joints"]["default"]["gear"]


def _table(**sensors):
    table = json.loads(json.dumps(EXAMPLE_TABLE))
    table["sensors"].update(sensors)
    return table


def _joint_table(k, sensors):
    table = json.loads(json.dumps(EXAMPLE_TABLE))
    table["joints"][str(k)] = {"motor": "m24", "gear": GEAR, "sensors": sensors}
    return table


def _at_random_points(expr, signals, params):
    """``expr`` with every derivative and signal replaced by a number drawn from the seed
    ``signals`` and its printed name, every parameter from the seed ``params`` (the same
    name gets the same number in any expression)."""
    def value(atom, seed):
        return np.random.default_rng([seed, zlib.crc32(str(atom).encode())]).uniform(0.5, 2)

    for kind, seed in ((sp.Derivative, signals), (sp.Function, signals), (sp.Symbol, params)):
        atoms = [x for x in expr.atoms(kind) if str(x) != "t"]
        expr = expr.xreplace({x: value(x, seed) for x in atoms})
    return float(expr)


def _proportional(expr, hand) -> bool:
    """The same relation up to a factor of the parameters (the derivation divides the
    motor side by N): at given parameters, expr / hand is one number at random signals."""
    points = [int(s) for s in np.random.default_rng(1).integers(1 << 30, size=4)]
    for params in (7, 8):
        ratios = [_at_random_points(expr, p, params) / _at_random_points(hand, p, params)
                  for p in points]
        if abs(ratios[0]) < 1e-12 or any(abs(r - ratios[0]) > 1e-9 * abs(ratios[0])
                                         for r in ratios):
            return False
    return True


def test_a_torque_sensor_splits_the_joint_into_a_motor_side_and_an_arm_side_arr():
    robot = from_dh([(0.0, 0.0, ARM, 0.0)], links=[point_link(1, MASS)],
                    motors=_table(torque=0.1))
    arrs = robot.arrs()
    assert len(arrs) == 4
    t = sp.Symbol("t")
    i, w, q, tau, u = (sp.Function(n)(t) for n in ("i1", "omega1", "q1", "tau1", "U1"))
    K, Ra, La, Jm, fm, N = sp.symbols("K1 Ra1 La1 Jm1 fm1 N1")
    by_hand = {
        "electrical": u - Ra * i - La * i.diff(t) - K * w,
        "kinematic": w / N - q.diff(t),
        "motor side": N * (K * i - Jm * w.diff(t) - fm * w) - tau,
        "arm side": tau - MASS * ARM**2 * q.diff(t, 2),
    }
    names = set()
    for label, hand in by_hand.items():
        match = [a.name for a in arrs if _proportional(a.residual, hand)]
        assert len(match) == 1, (label, [str(a.residual) for a in arrs])
        names.add(match[0])
    assert len(names) == 4
    motor_side = next(a for a in arrs if "tau1" in a.signals and "i1" in a.signals)
    # no arm in the motor-side relation: neither the link's mass nor the encoder
    assert "q1" not in motor_side.signals
    # and its exact text: the hand relation divided by N1
    assert str(motor_side.residual) == (
        "-Jm1*Derivative(omega1(t), t) + K1*i1(t) - fm1*omega1(t) - tau1(t)/N1")


URDF = f'''<robot name="one"><link name="base"/><link name="l1"><inertial>
<origin xyz="{ARM} 0 0"/><mass value="{MASS}"/><inertia ixx="0" ixy="0" ixz="0" iyy="0"
iyz="0" izz="0"/></inertial></link><joint name="j1" type="revolute"><parent
link="base"/><child link="l1"/><axis xyz="0 0 1"/><limit lower="-3" upper="3"
effort="10" velocity="5"/></joint></robot>'''


def test_the_numeric_path_gives_the_hand_relations_on_data_that_satisfy_them():
    """q = A sin(w t), omega = N q', i from the motor side with tau = m a^2 q'' + 0.3: the
    residuals of the motor side and the electrical ARR vanish (U from the hand relation),
    the arm side reads the 0.3 N m the data put there (the filter commutes with it)."""
    robot = from_urdf(URDF, motors=_table(torque=0.1))
    arrs = robot.arrs()
    assert len(arrs) == 4
    K, Ra, La, Jm, fm = (MOTOR[k] for k in ("K", "Ra", "La", "Jm", "fm"))
    t = np.arange(3000) / 1000.0
    A, om = 0.5, 2 * np.pi * 0.7
    q = A * np.sin(om * t)
    qd, qdd, qddd = A * om * np.cos(om * t), -A * om**2 * np.sin(om * t), -A * om**3 * np.cos(
        om * t)
    tau = MASS * ARM**2 * qdd + 0.3
    w, wd, wdd = GEAR * qd, GEAR * qdd, GEAR * qddd
    i = (tau / GEAR + Jm * wd + fm * w) / K
    di = (MASS * ARM**2 * qddd / GEAR + Jm * wdd + fm * wd) / K
    data = {"t": t, "q1": q, "omega1": w, "i1": i, "tau1": tau, "U1": Ra * i + La * di + K * w}
    ev = arrs.evaluate(data, method="filter")
    late = t > 0.5
    arm_side = next(n for n, a in zip(ev.names, arrs, strict=True)
                    if set(a.signals) >= {"tau1", "tau_arm_q1"})
    motor_side = next(n for n, a in zip(ev.names, arrs, strict=True)
                      if "tau1" in a.signals and "i1" in a.signals)
    np.testing.assert_allclose(ev.residuals[arm_side][late], 0.3, atol=2e-3)
    assert np.abs(ev.residuals[motor_side][late]).max() < 1e-6 * np.abs(i).max()
    # the arm's uncertainty is not in the motor side's band (exact motor here: 5 % on the
    # parameters, none on the link): its band is that of the motor's tolerances alone
    assert "tau_arm_q1" not in arrs[[a.name for a in arrs].index(motor_side)].signals


@pytest.mark.parametrize(
    ("fitted", "count"),
    [
        (["current", "encoder"], 2),
        (["speed", "encoder", "torque"], 3),
        (["encoder", "torque"], 2),
        (["current", "speed", "encoder", "torque"], 4),
    ],
)
def test_a_subset_of_sensors_gives_one_arr_per_sensor(fitted, count):
    """Joint 1 with a subset, joint 2 with the default three: 3 + one per sensor."""
    rows = [(0.0, 0.0, 0.4, 0.0), (0.0, 0.0, 0.3, 0.0)]
    links = [point_link(1, 2.0), point_link(2, 1.0)]
    robot = from_dh(rows, links=links, motors=_joint_table(1, {"fitted": fitted, "torque": 0.1}),
                    dynamics="numeric")
    arrs = robot.arrs()
    assert len(arrs) == 3 + count
    names = {"current": "i1", "speed": "omega1", "encoder": "q1", "torque": "tau1"}
    seen = {s for a in arrs for s in a.signals}
    assert {names[k] for k in fitted} <= seen
    assert not {v for k, v in names.items() if k not in fitted} & seen


@pytest.mark.parametrize(
    ("sensors", "dynamics", "message"),
    [
        ({"fitted": ["current", "speed"]}, "numeric", "joints.joint1: no encoder"),
        ({"fitted": ["current", "speed", "torque"]}, "symbolic", "joints.joint1: no encoder"),
        ({"fitted": ["speed", "encoder"]}, "numeric",
         "joints.joint1: neither a current nor a torque sensor"),
        ({"fitted": ["current", "strain"]}, "numeric", "sensors.fitted (joint1)"),
        ({"fitted": "current"}, "numeric", "sensors.fitted (joint1)"),
        ({"torque": -1.0}, "numeric", "sensors.torque (joint1)"),
    ],
)
def test_a_bad_subset_is_refused_naming_the_joint(sensors, dynamics, message):
    rows = [(0.0, 0.0, 0.4, 0.0), (0.0, 0.0, 0.3, 0.0)]
    links = [point_link(1, 2.0), point_link(2, 1.0)]
    with pytest.raises(DescriptionError, match=message.replace(".", r"\.").replace("(", r"\(")
                       .replace(")", r"\)")):
        from_dh(rows, links=links, motors=_joint_table(1, sensors), dynamics=dynamics)


def test_the_symbolic_path_takes_a_joint_without_current_sensor():
    """Without a current (nor torque) sensor the motor's torque is the arm's, and its
    derivative enters the electrical ARR: the symbolic I-field has it.  One joint: the
    kinematic ARR and U = Ra i + La i' + K omega with K i = Jm omega' + fm omega + m a^2
    q'' / N, the motor speed's second derivative in it."""
    robot = from_dh([(0.0, 0.0, ARM, 0.0)], links=[point_link(1, MASS)],
                    motors=_joint_table(1, {"fitted": ["speed", "encoder"]}),
                    dynamics="symbolic")
    arrs = robot.arrs()
    assert len(arrs) == 2
    electrical = next(a for a in arrs if "U1" in a.signals)
    t = sp.Symbol("t")
    u, w = sp.Function("U1")(t), sp.Function("omega1")(t)
    K, Ra, La, Jm, fm, N = sp.symbols("K1 Ra1 La1 Jm1 fm1 N1")
    i = (Jm * w.diff(t) + fm * w + MASS * ARM**2 * w.diff(t) / N**2) / K  # q'' = omega' / N
    assert _proportional(electrical.residual, u - Ra * i - La * i.diff(t) - K * w)


# -- the UR5 with torque sensors on joints 2 and 5 -------------------------------------


@pytest.fixture(scope="module")
def ur5t():
    try:
        metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        if os.environ.get("CI") == "true":
            raise
        pytest.skip("needs the example-robot-data wheel: pip install -e '.[robots]'")
    from robots.six_axis import UR5_DRIVES, SixAxisArm, with_torque_sensors

    return SixAxisArm(drives=with_torque_sensors(UR5_DRIVES))


def test_the_ur5_with_torque_sensors_isolates_a_friction_fault_on_joint_2(ur5t):
    from robots.six_axis import parse_fault

    assert len(ur5t.arrs) == 20  # 18 + one more ARR per torque sensor
    fault = parse_fault("factor:fm2:20@0.9")
    params = ur5t.draw_params(8)  # the plant of docs/robots.md, where fm2*20 is missed
    d = ur5t.diagnose(ur5t.run([fault], seed=5, params=params))
    assert d.alarms and d.first_alarm >= fault.at
    assert d.status == "isolated" and d.isolated == "fm2", d.candidates
    truth = fault.applied_to(params["fm2"]) - ur5t.nominal_params()["fm2"]
    lo, hi = d.diagnosis.best.bound
    assert lo <= truth <= hi, (lo, truth, hi)
    # the alarm is the motor-side relation of joint 2, which holds no arm term
    (fired,) = d.alarms
    arr = ur5t.arrs[[a.name for a in ur5t.arrs].index(fired)]
    assert {"tau2", "i2", "omega2"} <= set(arr.signals)
    assert not any(s.startswith("tau_arm") for s in arr.signals)


def test_robot_fdi_takes_the_sensors_from_the_drive_table(ur5t, monkeypatch, capsys):
    """The CLI's drive table reaches the arm; the JSON lists the torque sensors."""
    import robots.six_axis
    from robots.robot_cli import main
    from robots.six_axis import UR5_DRIVES, with_torque_sensors

    seen = {}

    def arm(*args, **kwargs):
        seen.update(kwargs)
        return ur5t

    monkeypatch.setattr(robots.six_axis, "SixAxisArm", arm)
    table = with_torque_sensors(UR5_DRIVES)
    monkeypatch.setattr(robots.six_axis, "UR5_DRIVES", table)
    status = main(["ur5", "--fault", "bias:tau5:0.5@0.9", "--json"])
    out = json.loads(capsys.readouterr().out)
    joints = [f"j{k}" for k in range(1, 7)]
    drives = read_drive_table(seen["drives"], joints)
    assert [j for j in joints if "torque" in drives.sensors[j].fitted] == ["j2", "j5"]
    assert {"tau2", "tau5"} <= set(out["sensors"]) and out["arrs"] == 20
    assert status == 1 and "tau5" in out["candidates"], out["candidates"]


def test_the_tomls_torque_lines_give_the_table_with_torque_sensors(tmp_path):
    """examples/ur5_drives.toml's commented lines, put in, are with_torque_sensors()."""
    from robots.six_axis import UR5_DRIVES, with_torque_sensors

    text = (Path(__file__).resolve().parents[1] / "examples" / "ur5_drives.toml").read_text()
    text = text.replace('2 = { motor = "large", gear = 100.0 }\n', "", 1)
    text = text.replace("#   2 = {", "2 = {").replace("#   5 = {", "5 = {")
    (tmp_path / "t.toml").write_text(text)
    joints = [f"j{k}" for k in range(1, 7)]
    ours = read_drive_table(tmp_path / "t.toml", joints)
    assert ours == read_drive_table(with_torque_sensors(UR5_DRIVES), joints)
    assert ours.sensors["j2"].torque == 0.2 and ours.sensors["j5"].fitted[-1] == "torque"
