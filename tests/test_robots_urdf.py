"""Robots from descriptions: DH tables, URDF files, drive tables; the UR5 end to end.

* the same arm from a DH table and from a URDF written by hand from that table gives the
  same ARRs and the same residuals on the same data (the URDF's joint origins and link
  inertias are the DH transforms worked out by hand, not by the code under test);
* a horizontal arm: the symbolic DH path (sympy) and the URDF's numeric path (Pinocchio)
  agree, two independent derivations of one arm;
* drive tables: every bad entry is named; the TOML file is the Python table;
* the UR5: a healthy run with parameters drawn inside their bounds raises no alarm; the
  faults on joints 2 and 5 are detected after they start and isolated to their joint, the
  true fault among the candidates.
"""

from __future__ import annotations

import json
import math
import os
from importlib import metadata
from pathlib import Path

import numpy as np
import pytest

from bondgraph.evaluation import evaluate_expressions
from robots import from_dh, from_urdf
from robots.describe import EXAMPLE_TABLE, DescriptionError, read_drive_table
from robots.dh import Link
from robots.rigid_body import RigidBody

# the UR5's URDF is a data file of the example-robot-data wheel (no Python module in 6.x)
if os.environ.get("CI") == "true":
    # CI installs the [robots] extra through the test extra: run, never skip
    import pinocchio  # noqa: F401

    metadata.distribution("example-robot-data")
else:
    pytest.importorskip("pinocchio")
    try:
        metadata.distribution("example-robot-data")
    except metadata.PackageNotFoundError:
        pytest.skip("needs the example-robot-data wheel: pip install -e '.[robots]'",
                    allow_module_level=True)

ROOT = Path(__file__).resolve().parent.parent

# a three-joint spatial arm: base yaw, then two pitch joints (DH: alpha1 = pi/2)
SPATIAL = [(0.0, 0.3, 0.0, math.pi / 2), (0.0, 0.0, 0.4, 0.0), (0.0, 0.0, 0.3, 0.0)]
# the same arm's links on the DH frames: a lumped hub on frame 1, rods on frames 2 and 3
SPATIAL_LINKS = [
    Link(1, 3.0, (0, 0, 0), ((0, 0, 0), (0, 0, 0), (0, 0, 0.01))),
    Link.rod(2, 2.0, 0.4),
    Link.rod(3, 1.5, 0.3),
]


def _inertial(mass, xyz, ixx=0.0, iyy=0.0, izz=0.0):
    return (f'<inertial><origin xyz="{xyz}"/><mass value="{mass}"/><inertia ixx="{ixx}" '
            f'ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>')


def _joint(name, parent, child, xyz, rpy="0 0 0"):
    return (f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child '
            f'link="{child}"/><origin xyz="{xyz}" rpy="{rpy}"/><axis xyz="0 0 1"/><limit '
            'lower="-3" upper="3" effort="100" velocity="5"/></joint>')


def spatial_urdf() -> str:
    """The SPATIAL arm by hand.  URDF link i is the frame of joint i, DH frame i - 1 turned
    by q_i; DH frame i is that frame times the row's fixed part Tz(d) Tx(a) Rx(alpha).  So
    joint 2 sits at Tz(0.3) Rx(pi/2) of link 1 and joint 3 at Tx(0.4) of link 2; the hub
    (at DH frame 1's origin, izz about DH z1 = link 1's -y) is at (0, 0, 0.3) with iyy, and
    each rod's centre, -L/2 along DH x_i, is +L/2 along the joint frame's x."""
    rod = [(2.0, 0.4), (1.5, 0.3)]
    links = [
        _inertial(3.0, "0 0 0.3", iyy=0.01),
        _inertial(rod[0][0], "0.2 0 0", iyy=2.0 * 0.16 / 12, izz=2.0 * 0.16 / 12),
        _inertial(rod[1][0], "0.15 0 0", iyy=1.5 * 0.09 / 12, izz=1.5 * 0.09 / 12),
    ]
    body = '<link name="base"/>'
    body += "".join(f'<link name="l{k + 1}">{x}</link>' for k, x in enumerate(links))
    body += _joint("joint1", "base", "l1", "0 0 0")
    body += _joint("joint2", "l1", "l2", "0 0 0.3", f"{math.pi / 2} 0 0")
    body += _joint("joint3", "l2", "l3", "0.4 0 0")
    return f'<robot name="spatial">{body}</robot>'


def synthetic(arrs, seed: int, n: int = 400):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    data = {"t": t}
    for name in sorted({s for a in arrs for s in a.signals if not s.startswith("tau_")}):
        f, ph = rng.uniform(0.5, 3.0, 2), rng.uniform(0, 6, 2)
        scale = 20.0 if name.startswith("omega") else 1.0
        data[name] = scale * np.sin(2 * np.pi * f[:, None] * t + ph[:, None]).sum(0)
    return data


def _same_residuals(a, b, seed=0, **options):
    data = synthetic(a, seed)
    _, x, _ = evaluate_expressions(a, data, method="filter", **options)
    _, y, _ = evaluate_expressions(b, data, method="filter", **options)
    worst = 0.0
    for n in a.names:
        scale = max(1.0, np.abs(x[f"r_{n}"]).max())
        worst = max(worst, np.abs(x[f"r_{n}"] - y[f"r_{n}"]).max() / scale)
    return worst, x


def test_dh_and_urdf_of_the_same_arm_give_the_same_arrs_and_residuals():
    dh = from_dh(SPATIAL, links=SPATIAL_LINKS, motors=EXAMPLE_TABLE, dynamics="numeric",
                 gravity=9.81)
    urdf = from_urdf(spatial_urdf(), motors=EXAMPLE_TABLE)
    a, b = dh.arrs(), urdf.arrs()
    assert [str(x.residual) for x in a] == [str(x.residual) for x in b]
    worst, x = _same_residuals(a, b)
    assert worst < 1e-9
    assert np.abs(x["r_ARR8"]).max() > 1.0  # the rigid body (and gravity) is in there


def test_symbolic_dh_and_numeric_urdf_agree_on_a_horizontal_arm():
    """All joint axes vertical: gravity does no work, the symbolic path applies."""
    rows = [(0.0, 0.0, 0.4, 0.0), (0.0, 0.0, 0.3, 0.0)]
    links = [Link.rod(1, 2.0, 0.4), Link.rod(2, 1.5, 0.3)]
    sym = from_dh(rows, links=links, motors=EXAMPLE_TABLE)
    izz1, izz2 = 2.0 * 0.16 / 12, 1.5 * 0.09 / 12
    body = '<link name="base"/>'
    body += f'<link name="l1">{_inertial(2.0, "0.2 0 0", iyy=izz1, izz=izz1)}</link>'
    body += f'<link name="l2">{_inertial(1.5, "0.15 0 0", iyy=izz2, izz=izz2)}</link>'
    body += _joint("joint1", "base", "l1", "0 0 0") + _joint("joint2", "l1", "l2", "0.4 0 0")
    num = from_urdf(f'<robot name="flat">{body}</robot>', motors=EXAMPLE_TABLE)
    assert sym.dynamics == "symbolic" and num.dynamics == "numeric"
    # the form both paths have: the laws on the filtered signals (the numeric default, the
    # momentum form, does not commute the symbolic M(q) q'' terms: tests/test_momentum_form.py)
    worst, x = _same_residuals(sym.arrs(), num.arrs(), seed=1, commute=False)
    assert worst < 1e-9
    assert np.abs(x["r_ARR5"]).max() > 0.1


def test_a_link_tolerance_bounds_the_torques_by_the_scaled_bodys_change():
    """[links] joint2 = 10 %: the bound is the change of the torques when that body's
    inertial parameters are scaled by 1.1, computed with a second, scaled model."""
    import pinocchio as pin

    table = {**EXAMPLE_TABLE, "links": {"joint2": {"tolerance": 0.1}}}
    rb = from_urdf(spatial_urdf(), motors=table).rigid_body
    rng = np.random.default_rng(3)
    vals = rng.uniform(-1, 1, (4, 9))
    _, dev = rb.evaluate(vals, np.zeros_like(vals), mixed=False)
    scaled = pin.buildModelFromXML(spatial_urdf())
    scaled.inertias[2] = pin.Inertia.FromDynamicParameters(
        1.1 * scaled.inertias[2].toDynamicParameters()
    )
    big = RigidBody(scaled, gravity=True).torques(vals[:, :3], vals[:, 3:6], vals[:, 6:])
    nominal = rb.torques(vals[:, :3], vals[:, 3:6], vals[:, 6:])
    np.testing.assert_allclose(dev, np.abs(big - nominal), rtol=1e-10, atol=1e-12)
    assert dev.max() > 0.1


# -- drive tables ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda t: t["motors"]["m24"].pop("Ra"), "motors.m24: missing Ra"),
        (lambda t: t["motors"]["m24"].update(K=-1.0), "motors.m24.K: must be finite and > 0"),
        (lambda t: t["joints"].update(elbow={"motor": "m24", "gear": 5}), "joints.elbow: not a"),
        (lambda t: t["joints"]["default"].update(motor="big"), "joints.a.motor: 'big' is not"),
        (lambda t: t["joints"]["default"].pop("gear"), "joints.a: missing gear"),
        (lambda t: t["sensors"].update(fitted=["current", "torq"]), "sensors.fitted"),
        (lambda t: t["motors"]["m24"].update(fm={"nominal": 1.0, "lower": 2.0}),
         "motors.m24.fm: needs lower <= nominal"),
        (lambda t: t.update(links={"elbow": {"tolerance": 0.1}}), "links.elbow: not a joint"),
    ],
)
def test_a_bad_drive_table_names_the_entry(change, message):
    table = json.loads(json.dumps(EXAMPLE_TABLE))
    change(table)
    with pytest.raises(DescriptionError, match=message.replace(".", r"\.")):
        read_drive_table(table, ["a", "b"])


def test_the_ur5_toml_is_the_python_table():
    from robots.six_axis import UR5_DRIVES

    joints = [f"j{k}" for k in range(1, 7)]
    assert read_drive_table(ROOT / "examples" / "ur5_drives.toml", joints) == read_drive_table(
        UR5_DRIVES, joints
    )


# -- the UR5 end to end ----------------------------------------------------------------


@pytest.fixture(scope="module")
def ur5():
    from robots.six_axis import SixAxisArm

    return SixAxisArm()


def test_the_ur5_has_18_arrs_with_the_rigid_body_numeric(ur5):
    assert ur5.robot.dynamics == "numeric"
    assert len(ur5.arrs) == 18
    mech = [a for a in ur5.arrs if any(s.startswith("tau_arm") for s in a.signals)]
    assert len(mech) == 6


def test_an_encoder_fault_reaches_every_mechanical_arr_through_the_rigid_body(ur5):
    """The arm couples the joints: every joint's torque reads q2 (M(q), g(q) depend on the
    shoulder's angle), so the signature of an encoder fault on q2 holds its kinematic ARR
    and all six mechanical ones, though no residual names q2 itself."""
    sig = ur5.arrs.signature
    hit = {n for n, x in zip(sig.arrs, sig.column("q2"), strict=True) if x}
    mech = {a.name for a in ur5.arrs if any(s.startswith("tau_arm") for s in a.signals)}
    assert hit == mech | {"ARR8"}, sorted(hit)


def test_a_healthy_run_inside_the_bounds_raises_no_alarm(ur5):
    run = ur5.run(seed=4, params=ur5.draw_params(7))
    d = ur5.diagnose(run)
    assert d.alarms == [], d.to_dict()["max_ratio"]
    ratio = max(d.evaluation.max_ratio(n) for n in d.evaluation.names)
    print(f"healthy UR5: max |r|/a = {ratio:.3f}")
    assert ratio > 0.05  # the thresholds are not vacuous


@pytest.mark.parametrize("joint", ["joint 2", "joint 5"])
def test_faults_on_joints_2_and_5_are_detected_and_isolated(ur5, joint):
    from robots.six_axis import FAULT_TIME, UR5_FAULTS

    fault = UR5_FAULTS[joint]
    params = ur5.draw_params(8)
    d = ur5.diagnose(ur5.run([fault], seed=5, params=params), estimate=True)
    assert d.alarms, f"{fault} not detected"
    assert d.first_alarm >= FAULT_TIME  # over the whole run: nothing before the fault
    assert d.joints == [int(joint[-1])], d.candidates
    assert fault.parameter in d.candidates
    # the best-fitting candidate is the fault, its size within its guaranteed interval of
    # the truth: the faulty plant's value minus the nominal one the ARRs use
    assert d.isolated == fault.parameter, {k: e.fit for k, e in d.estimates.items()}
    e = d.estimates[fault.parameter]
    truth = fault.applied_to(params[fault.parameter]) - ur5.nominal_params()[fault.parameter]
    print(f"{joint}: {e}; true change {truth:.4g}")
    assert abs(e.value - truth) <= e.bound, (e.value, truth)


def test_the_cli_runs_the_main_job(capsys, monkeypatch, ur5):
    import robots.six_axis
    from robots.robot_cli import main

    # the module's arm (its ARRs derived once) stands for the one the CLI would build
    monkeypatch.setattr(robots.six_axis, "SixAxisArm", lambda *a, **k: ur5)
    status = main(["ur5", "--motors", str(ROOT / "examples" / "ur5_drives.toml"),
                   "--fault", "fm5*20@0.9", "--json"])
    out = json.loads(capsys.readouterr().out)
    assert status == 1 and out["joints"] == [5] and out["arrs"] == 18
    assert main(["ur5", "--fault", "nonsense"]) == 2


def test_the_notebook_runs_and_shows_the_diagnosis(tmp_path):
    """notebooks/six_axis_arm.ipynb, executed in a kernel of this interpreter."""
    import sys

    nbformat = pytest.importorskip("nbformat")
    nbclient = pytest.importorskip("nbclient")
    pytest.importorskip("ipykernel")
    path = ROOT / "notebooks" / "six_axis_arm.ipynb"
    nb = nbformat.read(path, as_version=4)
    assert all(c.outputs == [] for c in nb.cells if c.cell_type == "code")  # saved clean
    spec = tmp_path / "kernels" / "python3"
    spec.mkdir(parents=True)
    (spec / "kernel.json").write_text(json.dumps({
        "argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
        "display_name": "Python 3 (test)", "language": "python",
    }))
    mp = pytest.MonkeyPatch()
    mp.setenv("JUPYTER_PATH", str(tmp_path))
    try:
        nbclient.NotebookClient(nb, timeout=300, kernel_name="python3",
                                resources={"metadata": {"path": str(path.parent)}}).execute()
    finally:
        mp.undo()
    outputs = [o for c in nb.cells for o in c.get("outputs", [])]
    assert not [o for o in outputs if o.output_type == "error"]
    text = "".join(o.text for o in outputs if o.output_type == "stream")
    assert "healthy: alarms none" in text
    # the consistency test rules out i2 and Jm5, which the fired ARRs' signature allowed
    assert "joint 2: alarms ['ARR2', 'ARR14']; candidates ['K2']; joints [2]" in text
    assert "joint 5: alarms ['ARR17']; candidates ['fm5']; joints [5]" in text
    assert any("image/png" in o.get("data", {}) for o in outputs)


@pytest.mark.parametrize(
    ("spec", "name", "magnitude"),
    [
        # the drive delivers 3 V less than commanded: before the Diagnoser took the verdict,
        # the best fit among the signature's parameter candidates named Ra2 (wrong)
        ("actuator:U2:-3@0.9", "U2", -3.0),
        # a 2 mrad encoder bias shows in joint 5's kinematic ARR only: an exact signature
        # match (q5 reaches all six mechanical ARRs) found no candidate
        ("bias:q5:0.002@0.9", "q5", 0.002),
    ],
)
def test_sensor_and_drive_faults_are_isolated_with_a_guaranteed_interval(ur5, spec, name,
                                                                           magnitude):
    from robots.six_axis import parse_fault

    fault = parse_fault(spec)
    d = ur5.diagnose(ur5.run([fault], seed=5, params=ur5.draw_params(8)))
    assert d.status == "isolated" and d.isolated == name, d.candidates
    assert d.first_alarm >= fault.at
    best = d.diagnosis.best
    lo, hi = best.interval
    assert lo <= magnitude <= hi
    assert d.joints == [int(name[-1])]
    # an encoder's bias reaches the rigid body's term, whose dependence on it the
    # diagnosis takes numerically: its interval is reported, never as guaranteed
    if name.startswith("q"):
        assert best.bound is None
    else:
        assert best.bound == best.interval
