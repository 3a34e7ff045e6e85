"""``bondgraph monitor``: robot logs (CSV, Parquet, ROS 2 bags) through the online monitor.

Each test writes a simulated run in one format (the bags with rosbags' own writer, both
storages), runs the command line on it and compares its ``--out`` table with batch
evaluation of the run's samples (a second implementation, on the arrays in memory).
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import sympy as sp

from bondgraph import SensorBias, simulate, t
from bondgraph.cli import main
from bondgraph.examples.dc_motor import dc_motor_joint

MODEL = "examples/dc_motor.py:dc_motor_joint"
TOL = 1e-12


@pytest.fixture(scope="module")
def run():
    bg = dc_motor_joint()
    u = {"U": 24.0 * (1 + sp.sin(3 * t) / 4)}
    r = simulate(bg, 2.5, u, 1000.0, faults=[SensorBias("i", 0.5, at=1.2)], seed=1)
    data = {"t": r.t, **r.signals()}
    return data, bg.arrs().evaluate(data, method="filter")


def write_csv(path, data, names=None):
    names = names or {}
    cols = list(data)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow([names.get(c, c) for c in cols])
        for row in zip(*(data[c] for c in cols), strict=True):
            w.writerow([repr(float(v)) for v in row])


def read_out(path):
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    return {h: np.array([float(r[j]) for r in rows[1:]]) for j, h in enumerate(rows[0])}


def check_against_batch(out, ev):
    np.testing.assert_allclose(out["t"], ev.t, rtol=0, atol=1e-12)
    for a in ev.names:
        scale = TOL * (1 + float(np.max(np.abs(ev.thresholds[a]))))
        assert np.max(np.abs(out[f"{a}_r"] - ev.residuals[a])) <= scale
        assert np.max(np.abs(out[f"{a}_lo"] - ev.lower[a])) <= scale
        assert np.max(np.abs(out[f"{a}_hi"] - ev.upper[a])) <= scale
        np.testing.assert_array_equal(out[f"{a}_alarm"].astype(bool), ev.alarms[a])


def events_of(captured):
    lines = [json.loads(x) for x in captured.out.splitlines() if x.strip()]
    return lines


def first_alarm(ev):
    return min(x for x in (ev.first_alarm(a) for a in ev.names) if x is not None)


def test_csv_through_the_cli_equals_batch(run, tmp_path, capsys):
    data, ev = run
    src, out = tmp_path / "run.csv", tmp_path / "res.csv"
    write_csv(src, data)
    assert main(["monitor", MODEL, "--input", str(src), "--out", str(out), "--json"]) == 0
    check_against_batch(read_out(out), ev)
    lines = events_of(capsys.readouterr())
    assert lines[0] == {"event": "detected", "t": first_alarm(ev), "arrs": ["ARR1"]}
    kinds = [x["event"] for x in lines]
    assert "estimate" in kinds and kinds[-1] == "end"
    assert lines[-1]["samples"] == len(data["t"])
    assert lines[-1]["alarms"] == {a: int(ev.alarms[a].sum()) for a in ev.names}


def test_csv_with_mapped_columns_and_no_time_column(run, tmp_path):
    data, ev = run
    src, out = tmp_path / "run.csv", tmp_path / "res.csv"
    cols = {k: v for k, v in data.items() if k != "t"}
    write_csv(src, cols, {"i": "current_A", "omega": "speed"})
    argv = ["monitor", MODEL, "--input", str(src), "--rate", "1000", "--out", str(out),
            "--map", "i=current_A", "--map", "omega=speed", "--no-diagnosis", "--block", "77"]
    assert main(argv) == 0
    res = read_out(out)
    np.testing.assert_allclose(res["t"], np.arange(len(data["t"])) / 1000.0, atol=1e-15)
    check_against_batch(res, ev)


def test_parquet_through_the_cli_equals_batch(run, tmp_path):
    pa = pytest.importorskip("pyarrow")
    pq = pytest.importorskip("pyarrow.parquet")
    data, ev = run
    src, out = tmp_path / "run.parquet", tmp_path / "res.csv"
    pq.write_table(pa.table({k: np.asarray(v) for k, v in data.items()}), src, row_group_size=300)
    assert main(["monitor", MODEL, "--input", str(src), "--out", str(out)]) == 0
    check_against_batch(read_out(out), ev)


def write_bag(path, data, storage):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.LATEST)
    f64 = ts.types["std_msgs/msg/Float64"]
    js = ts.types["sensor_msgs/msg/JointState"]
    header = ts.types["std_msgs/msg/Header"]
    stamp = ts.types["builtin_interfaces/msg/Time"]
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        cmd = w.add_connection("/cmd", f64.__msgtype__, typestore=ts)
        joint = w.add_connection("/motor/joint_states", js.__msgtype__, typestore=ts)
        for k in range(len(data["t"])):
            ns = 10**9 + k * 10**6  # the log starts at 1 s: t counts from the first message
            msg = js(
                header=header(stamp=stamp(sec=ns // 10**9, nanosec=ns % 10**9), frame_id=""),
                name=["joint"], position=np.array([0.0]),
                velocity=np.array([data["omega"][k]]), effort=np.array([data["i"][k]]),
            )
            w.write(cmd, ns, ts.serialize_cdr(f64(data=float(data["U"][k])), f64.__msgtype__))
            w.write(joint, ns, ts.serialize_cdr(msg, js.__msgtype__))


BAG_MAP = ["--map", "U=/cmd.data", "--map", "i=/motor/joint_states.effort[0]",
           "--map", "omega=/motor/joint_states.velocity[0]"]


@pytest.mark.parametrize("storage", ["sqlite3", "mcap"])
def test_ros2_bag_through_the_cli_equals_batch(run, tmp_path, storage, capsys):
    pytest.importorskip("rosbags")
    data, ev = run
    bag, out = tmp_path / "bag", tmp_path / "res.csv"
    write_bag(bag, data, storage)
    assert main(["monitor", MODEL, "--input", str(bag), "--out", str(out), *BAG_MAP]) == 0
    check_against_batch(read_out(out), ev)
    assert events_of(capsys.readouterr())[0]["t"] == first_alarm(ev)


def test_a_bag_needs_every_topic(run, tmp_path, capsys):
    pytest.importorskip("rosbags")
    data, _ = run
    bag = tmp_path / "bag"
    write_bag(bag, {k: v[:20] for k, v in data.items()}, "sqlite3")
    argv = ["monitor", MODEL, "--input", str(bag), *BAG_MAP[:4], "--map", "omega=/speed.data"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "signal 'omega': no topic '/speed'" in err


def test_data_errors_name_the_signal_and_the_sample(run, tmp_path, capsys):
    data, _ = run
    src = tmp_path / "run.csv"
    write_csv(src, {k: v for k, v in data.items() if k != "omega"})
    assert main(["monitor", MODEL, "--input", str(src)]) == 2
    assert "signal 'omega' has no column 'omega'" in capsys.readouterr().err
    bad = {k: np.array(v[:3000]) for k, v in data.items()}
    bad["i"][1234] = np.nan
    write_csv(src, bad)
    assert main(["monitor", MODEL, "--input", str(src)]) == 2
    assert "signal 'i': not finite (nan) at sample 1234" in capsys.readouterr().err
    bad = {k: np.array(v[:3000]) for k, v in data.items()}
    bad["t"][1500:] += 0.01  # 10 samples lost
    write_csv(src, bad)
    assert main(["monitor", MODEL, "--input", str(src)]) == 2
    assert "time stamps 't': time stamps not uniform" in capsys.readouterr().err
    bad["t"][2000:] -= 1.0
    write_csv(src, bad)
    assert main(["monitor", MODEL, "--input", str(src), "--gaps", "error"]) == 2
    assert "at sample 1500" in capsys.readouterr().err


def test_gaps_skip_reports_and_restarts(run, tmp_path, capsys):
    """A NaN and a jump, skipped: each part equals batch evaluation of that part alone
    (the filters restart with their start-up bound)."""
    data, _ = run
    bg = dc_motor_joint()
    n = len(data["t"])
    bad = {k: np.array(v) for k, v in data.items()}
    bad["omega"][700] = np.nan
    bad["t"][1600:] += 0.05  # a jump of 50 samples
    src, out = tmp_path / "run.csv", tmp_path / "res.csv"
    write_csv(src, bad)
    argv = ["monitor", MODEL, "--input", str(src), "--out", str(out), "--gaps", "skip",
            "--no-diagnosis", "--json"]
    assert main(argv) == 0
    lines = events_of(capsys.readouterr())
    gaps = [x for x in lines if x["event"] == "gap"]
    assert [(g["sample"], g["signal"]) for g in gaps] == [(700, "omega"), (1600, "t")]
    assert lines[-1]["samples"] == n - 1 and lines[-1]["gaps"] == 2
    res = read_out(out)
    parts = [slice(0, 700), slice(701, 1600), slice(1600, n)]
    start = 0
    for part in parts:
        seg = {k: v[part] for k, v in bad.items()}
        ev = bg.arrs().evaluate(seg, method="filter")
        m = len(seg["t"])
        sub = {k: v[start : start + m] for k, v in res.items()}
        check_against_batch(sub, ev)
        start += m
