"""The live OPC UA source: a real asyncua server on 127.0.0.1 fed from the simulator.

The test plays the controller: it serves the DC-motor joint's signals (a healthy run and a
current-sensor bias) as OPC UA variables, writing each sample with its source time stamp,
while :class:`~bondgraph.monitor.opcua.OpcuaMonitor` subscribes to them.  What the monitor
gives (and publishes back) is compared with batch ``arrs.evaluate`` of the same samples, a
second implementation on the arrays in memory; the server is stopped mid-run and started
again to check the reconnection.
"""

from __future__ import annotations

import asyncio
import json
import os
import socket
import threading
from datetime import UTC, datetime, timedelta

import numpy as np
import pytest

if os.environ.get("CI") == "true":
    import asyncua  # CI installs the [test] extra, which holds [opcua]: a hard import there
else:
    asyncua = pytest.importorskip("asyncua")
from asyncua import Server, ua

from bondgraph import SensorBias, simulate
from bondgraph.cli import main
from bondgraph.examples.dc_motor import dc_motor_joint
from bondgraph.monitor import Monitor
from bondgraph.monitor.opcua import (
    NodeMap,
    OpcuaError,
    OpcuaMonitor,
    SampleAssembler,
    _Outputs,
    load_map,
    parse_map,
)

TOL = 1e-12
EPOCH = datetime(2026, 1, 1, tzinfo=UTC)
PLANT = "urn:test:plant"
SIGNALS = ("U", "i", "omega")
MODEL = "examples/dc_motor.py:dc_motor_joint"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def runs():
    bg = dc_motor_joint()
    healthy = simulate(bg, 0.6, {"U": 24.0}, 1000.0)
    fault = simulate(bg, 1.2, {"U": 24.0}, 1000.0, faults=[SensorBias("i", 0.5, at=0.9)])
    return bg.arrs(), {"healthy": healthy, "fault": fault}


MOTORS = {"Motor": "healthy", "Faulty": "fault", "Restart": "fault", "Cli": "healthy"}


@pytest.fixture(scope="module")
def plant(runs):
    """One controller server for the module (an asyncua server takes seconds to start),
    serving a motor per test, in an event loop of its own thread; ``plant.run(coro)`` runs
    a test's coroutine there."""
    loop = asyncio.new_event_loop()
    th = threading.Thread(target=loop.run_forever, daemon=True)
    th.start()
    p = Plant(f"opc.tcp://127.0.0.1:{free_port()}",
              {m: data_of(runs[1][c]) for m, c in MOTORS.items()})

    def run(coro, timeout: float = 60.0):
        return asyncio.run_coroutine_threadsafe(coro, loop).result(timeout)

    p.run, p.loop = run, loop
    run(p.start(0))
    yield p
    run(p.stop())

    async def cancel_rest():
        rest = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        for t in rest:
            t.cancel()
        await asyncio.gather(*rest, return_exceptions=True)

    run(cancel_rest())
    loop.call_soon_threadsafe(loop.stop)
    th.join(10)
    loop.close()


def data_of(run) -> dict[str, np.ndarray]:
    return {"t": run.t, **{s: run.signals()[s] for s in SIGNALS}}


def stamp(k: int) -> datetime:
    return EPOCH + timedelta(milliseconds=k)


class Plant:
    """The controller's server: per motor, the signals and t as ``ns=2;s=<motor>.<name>``."""

    def __init__(self, url: str, motors: dict[str, dict[str, np.ndarray]]) -> None:
        self.url, self.motors = url, motors
        self.server: Server | None = None
        self.running = False
        self.ids: dict[tuple[str, str], ua.NodeId] = {}

    def value(self, motor: str, name: str, k: int) -> ua.DataValue:
        v = ua.Variant(float(self.motors[motor][name][k]), ua.VariantType.Double)
        return ua.DataValue(v, SourceTimestamp=stamp(k), ServerTimestamp=stamp(k))

    async def start(self, k: int) -> None:
        """Serve, every variable holding sample ``k`` (a controller already running)."""
        self.server = Server()
        await self.server.init()
        self.server.set_endpoint(self.url)
        idx = await self.server.register_namespace(PLANT)
        for motor in self.motors:
            obj = await self.server.nodes.objects.add_object(ua.NodeId(motor, idx), motor)
            for name in ("t", *SIGNALS):
                nid = ua.NodeId(f"{motor}.{name}", idx)
                await obj.add_variable(nid, name, 0.0, ua.VariantType.Double)
                await self.server.write_attribute_value(nid, self.value(motor, name, k))
                self.ids[motor, name] = nid
        await self.server.start()
        self.running = True

    async def restart(self, k: int, motors) -> None:
        """Start the stopped server again, the motors' variables holding sample ``k``."""
        for (motor, name), nid in self.ids.items():
            if motor in motors:
                await self.server.write_attribute_value(nid, self.value(motor, name, k))
        await self.server.start()
        self.running = True

    async def provision(self, arrs, folder: str, names=None) -> None:
        """The plant's engineer declares the monitor's output variables, writable (a
        client may neither add nodes nor write the NamespaceArray of this server)."""
        out = _Outputs(node_map("Motor", folder=folder, names=names), arrs.names)
        await out.create(self.server)
        for nid in out._ids:
            await self.server.get_node(nid).set_writable()

    async def write(self, ks, motors=None) -> None:
        for j, k in enumerate(ks):
            for (motor, name), nid in self.ids.items():
                if (motors is None or motor in motors) and k < len(self.motors[motor]["t"]):
                    await self.server.write_attribute_value(nid, self.value(motor, name, k))
            if j % 25 == 24:
                await asyncio.sleep(0.002)  # let the subscription publish

    async def stop(self) -> None:
        if not self.running:
            return
        self.running = False
        # the server's clock task sleeps 1 s before stop() returns: end it now
        iserver = self.server.iserver
        task, iserver.time_task = iserver.time_task, None
        if task is not None:
            task.cancel()
        await self.server.stop()


def node_map(motor: str, *, with_t: bool = True, server: str = "source",
             folder: str = "Monitor", names=None) -> NodeMap:
    nodes = {s: f"ns=2;s={motor}.{s}" for s in SIGNALS}
    return NodeMap(nodes, f"ns=2;s={motor}.t" if with_t else None, server=server,
                   folder=folder, publishing_interval=10.0, names=names or {})


async def wait_for(cond, timeout: float = 30.0, task=None) -> None:
    for _ in range(int(timeout / 0.005)):
        if cond():
            return
        if task is not None and task.done():
            task.result()  # its exception
        await asyncio.sleep(0.005)
    raise AssertionError("timed out waiting")


def columns(blocks, names):
    out = {"t": np.concatenate([b.t for b in blocks])}
    for q in ("residuals", "lower", "upper", "alarms"):
        out[q] = {a: np.concatenate([getattr(b, q)[a] for b in blocks]) for a in names}
    return out


def check_against_batch(got, ev) -> None:
    np.testing.assert_allclose(got["t"], ev.t, rtol=0, atol=TOL)
    for a in ev.names:
        scale = TOL * (1 + float(np.max(np.abs(ev.thresholds[a]))))
        for q in ("residuals", "lower", "upper"):
            assert np.max(np.abs(got[q][a] - getattr(ev, q)[a])) <= scale, (a, q)
        np.testing.assert_array_equal(got["alarms"][a], ev.alarms[a])


class Recorder:
    """Every value written to the published variables, from a server-side subscription."""

    def __init__(self) -> None:
        self.values: dict[str, list[tuple[datetime, object]]] = {}
        self.names: dict[int, str] = {}

    def datachange_notification(self, node, val, data) -> None:
        name = self.names[data.monitored_item.ClientHandle]
        self.values.setdefault(name, []).append((data.monitored_item.Value.SourceTimestamp, val))

    async def watch(self, server: Server, ns: int, folder: str, names, rename) -> None:
        sub = await server.create_subscription(5, self)
        flt = ua.DataChangeFilter(Trigger=ua.DataChangeTrigger.StatusValueTimestamp)
        reqs = []
        for h, name in enumerate(names):
            self.names[h + 1] = name
            p = ua.MonitoringParameters(ClientHandle=h + 1, SamplingInterval=0.0,
                                        QueueSize=100000, DiscardOldest=True, Filter=flt)
            rv = ua.ReadValueId(NodeId=ua.NodeId(f"{folder}.{rename.get(name, name)}", ns),
                                AttributeId=ua.AttributeIds.Value)
            reqs.append(ua.MonitoredItemCreateRequest(
                ItemToMonitor=rv, MonitoringMode=ua.MonitoringMode.Reporting,
                RequestedParameters=p))
        await sub.create_monitored_items(reqs)


# the faulty motor's monitor publishes two outputs under names of the plant's choosing
RENAME = {"healthy": {}, "fault": {"ARR1.r": "ARR1_residual", "verdict": "diagnosis"}}


# ------------------------------------------------------------------- a whole run, published
def test_live_monitor_equals_batch_and_publishes_it(runs, plant):
    arrs, rs = runs
    cases = {"healthy": "Motor", "fault": "Faulty"}
    datas = {c: data_of(rs[c]) for c in cases}
    url = plant.url
    blocks = {c: [] for c in cases}
    recs = {c: Recorder() for c in cases}

    async def scenario():
        if True:
            # a node the server does not hold: an error naming the signal and the node
            bad = node_map("Motor")
            bad = NodeMap({**bad.nodes, "omega": "ns=2;s=Motor.speed"}, bad.time)
            live = OpcuaMonitor(Monitor(arrs, dt=1e-3, diagnose=False), url, bad, timeout=2.0)
            with pytest.raises(OpcuaError, match=r"signal 'omega'.*no node 'ns=2;s=Motor.speed'"):
                await live.run(duration=2.0)
            lives, tasks, stop = {}, {}, asyncio.Event()
            for c, motor in cases.items():
                await plant.provision(arrs, f"Monitor{motor}", RENAME[c])
                mon = Monitor(arrs, dt=1e-3, diagnose=False)
                nmap = node_map(motor, folder=f"Monitor{motor}", names=RENAME[c])
                lives[c] = OpcuaMonitor(mon, url, nmap,
                                        on_block=blocks[c].append, timeout=2.0)
                tasks[c] = asyncio.create_task(lives[c].run(stop=stop))
            ns = await plant.server.get_namespace_index("urn:bondgraph-fdi:monitor")
            for c, motor in cases.items():
                await wait_for(lives[c].connected.is_set, task=tasks[c])
                await recs[c].watch(plant.server, ns, f"Monitor{motor}", lives[c].outputs.names,
                                    RENAME[c])
            n = max(len(d["t"]) for d in datas.values())
            await plant.write(range(1, n), cases.values())
            for c in cases:
                await wait_for(lambda c=c: lives[c].received == len(datas[c]["t"]))
            await asyncio.sleep(0.03)
            stop.set()
            summaries = {c: await tasks[c] for c in cases}
            last_flag = f"{arrs.names[-1]}.alarm"  # the last of a publication's values
            for c in cases:  # the recorder has seen the last publication
                await wait_for(lambda c=c: recs[c].values.get(last_flag, [(None, 0)])[-1][0]
                               == stamp(len(datas[c]["t"]) - 1))
            last = {}
            for c, motor in cases.items():
                last[c] = {
                    q: await plant.server.get_node(
                        ua.NodeId(f"Monitor{motor}.{RENAME[c].get(q, q)}", ns)).read_value()
                    for q in ("samples", "events", "verdict", "gaps")
                }
        return lives, summaries, last

    lives, summaries, last = plant.run(scenario())
    for case in cases:
        check_case(case, arrs, datas[case], lives[case], summaries[case], last[case],
                   blocks[case], recs[case])


def check_case(case, arrs, data, live, summary, last, blocks, rec) -> None:
    n = len(data["t"])
    ev = arrs.evaluate(data, method="filter", sampling="causal")
    check_against_batch(columns(blocks, arrs.names), ev)
    hits = [x for x in (ev.first_alarm(a) for a in ev.names) if x is not None]
    events = [e.to_json() for e in live.events]
    if case == "healthy":
        assert not hits and events == [] and summary["verdict"] == "healthy"
    else:
        t0 = min(hits)
        assert 0.9 <= t0 < 0.95
        fired = [a for a in ev.names if ev.alarms[a][round(t0 * 1000)]]
        assert events == [{"event": "detected", "t": t0, "arrs": fired}]
        assert summary["verdict"] == "detected"
    assert summary["samples"] == n and summary["gaps"] == 0 and summary["dropped"] == 0
    assert summary["alarms"] == {a: int(ev.alarms[a].sum()) for a in ev.names}
    # what was published: each value at its sample (the source time stamp), from batch
    assert last["samples"] == n and last["gaps"] == 0 and last["events"] == len(events)
    assert last["verdict"] == summary["verdict"]
    assert [json.loads(v) for _, v in rec.values.get("event", []) if v] == events

    def sample(s):
        return round((s - EPOCH) / timedelta(milliseconds=1))

    for a in ev.names:
        ks = [sample(s) for s, v in rec.values[f"{a}.r"] if not np.isnan(v)]
        assert len(ks) >= 3 and ks[-1] == n - 1
        scale = TOL * (1 + float(np.max(np.abs(ev.thresholds[a]))))
        for q, attr in (("r", "residuals"), ("lo", "lower"), ("hi", "upper")):
            got = {sample(s): v for s, v in rec.values[f"{a}.{q}"]}
            ref = getattr(ev, attr)[a]
            assert all(abs(got[k] - ref[k]) <= scale for k in ks), (a, q)
        # the alarm flag: any alarm among the samples since the previous publication
        prev = -1
        for s, flag in rec.values[f"{a}.alarm"][1:]:  # the first is the initial False
            k = sample(s)
            assert flag == bool(ev.alarms[a][prev + 1 : k + 1].any()), (a, k)
            prev = k
        assert prev == n - 1


# ------------------------------------------------------------ the server goes away, comes back
def test_server_restart_is_a_gap_and_the_monitor_restarts(runs, plant):
    arrs, rs = runs
    data = data_of(rs["fault"])
    n = len(data["t"])
    cut, back = 400, 430  # the server stops after sample 400, comes back holding sample 430
    url = plant.url
    blocks = []

    async def scenario():
        await plant.provision(arrs, "Monitor")
        mon = Monitor(arrs, dt=1e-3, diagnose=False)
        live = OpcuaMonitor(mon, url, node_map("Restart", with_t=False),
                            on_block=blocks.append, backoff=(0.05, 0.2), timeout=1.0)
        stop = asyncio.Event()
        task = asyncio.create_task(live.run(stop=stop))
        try:
            await wait_for(live.connected.is_set, task=task)
            await plant.write(range(1, cut + 1), ["Restart"])
            await wait_for(lambda: live.received == cut + 1)
            await plant.stop()  # the controller restarts: its address space is kept
            await wait_for(lambda: any(e.kind == "gap" for e in live.events))
            assert not task.done()
            await plant.restart(back, ["Restart"])
            await wait_for(live.connected.is_set, task=task)
            await plant.write(range(back + 1, n), ["Restart"])
            await wait_for(lambda: mon.samples == n - back)
            await asyncio.sleep(0.03)
            stop.set()
            summary = await task
            ns = await plant.server.get_namespace_index("urn:bondgraph-fdi:monitor")
            pub = {q: await plant.server.get_node(ua.NodeId(f"Monitor.{q}", ns)).read_value()
                   for q in ("gaps", "events", "event", "verdict", "samples", "ARR1.r")}
        finally:
            if not plant.running:
                await plant.restart(0, [])
        return live, summary, pub

    live, summary, pub = plant.run(scenario())
    got = columns(blocks, arrs.names)
    t = got["t"]
    before = t < (cut + 0.5) * 1e-3
    assert t[before].shape[0] == cut + 1 and t[~before][0] == pytest.approx(back * 1e-3, abs=TOL)
    part = {k: v[: cut + 1] for k, v in data.items()}
    for sel, sub in ((before, part), (~before, {k: v[back:] for k, v in data.items()})):
        ev = arrs.evaluate(sub, method="filter", sampling="causal")
        check_against_batch({"t": t[sel], **{q: {a: got[q][a][sel] for a in arrs.names}
                                             for q in ("residuals", "lower", "upper",
                                                       "alarms")}}, ev)
    kinds = [e.kind for e in live.events]
    assert kinds == ["gap", "detected"]
    gap = live.events[0].to_json()
    assert gap["t"] == pytest.approx(cut * 1e-3) and gap["reason"].startswith("connection lost")
    ev2 = arrs.evaluate({k: v[back:] for k, v in data.items()}, method="filter")
    t0 = min(x for x in (ev2.first_alarm(a) for a in ev2.names) if x is not None)
    assert live.events[1].t == pytest.approx(t0, abs=TOL) and t0 >= 0.9
    assert summary["gaps"] == 1 and summary["reconnects"] == 1
    assert summary["samples"] == cut + 1 + n - back
    assert pub["gaps"] == 1 and pub["events"] == 2 and pub["verdict"] == "detected"
    assert json.loads(pub["event"]) == live.events[1].to_json()
    assert pub["samples"] == summary["samples"]
    assert pub["ARR1.r"] == got["residuals"]["ARR1"][-1]


# ------------------------------------------------------------------------ mapping and errors
def test_mapping_file_and_its_errors(tmp_path):
    path = tmp_path / "map.toml"
    path.write_text(
        '[signals]\nU = "ns=2;s=Motor.U"\ni = "ns=2;s=Motor.i"\nomega = "ns=2;i=17"\n'
        't = "ns=2;s=Motor.t"\n[outputs]\nnamespace = "urn:plant:fdi"\nfolder = "FDI"\n'
        'server = "opc.tcp://127.0.0.1:4841"\n[outputs.names]\n"ARR2.alarm" = "J1_alarm"\n'
        '[subscription]\npublishing_interval = 20\nrate = 1000\n'
    )
    m = load_map(path, SIGNALS)
    assert m.names == {"ARR2.alarm": "J1_alarm"} and m.published("ARR2.alarm") == "J1_alarm"
    assert m.nodes == {"U": "ns=2;s=Motor.U", "i": "ns=2;s=Motor.i", "omega": "ns=2;i=17"}
    assert (m.time, m.namespace, m.folder, m.rate, m.publishing_interval) == (
        "ns=2;s=Motor.t", "urn:plant:fdi", "FDI", 1000.0, 20.0)
    good = {"signals": {"U": "ns=2;s=U", "i": "ns=2;s=i", "omega": "ns=2;s=w"}}
    bad = [
        ({"signals": {**good["signals"], "torque": "ns=2;s=T"}}, "'torque', not a signal"),
        ({"signals": {"U": "ns=2;s=U", "i": "ns=2;s=i"}}, "signal 'omega' has no node"),
        ({"signals": {**good["signals"], "i": "Motor.i"}}, "signal 'i': 'Motor.i' is not a "),
        ({**good, "outputs": {"colour": "red"}}, r"\[outputs\] has no key 'colour'"),
        ({**good, "outputs": {"server": "http://x"}}, "must be \"source\" or an opc.tcp"),
        ({**good, "subscription": {"rate": -1}}, "rate must be positive"),
        ({**good, "extra": {}}, r"unknown table \[extra\]"),
    ]
    for data, message in bad:
        with pytest.raises(OpcuaError, match=message):
            parse_map(data, SIGNALS)
    with pytest.raises(OpcuaError, match=r"\[outputs.names\] 'ARR1.r' must be a name"):
        parse_map({**good, "outputs": {"names": {"ARR1.r": "a.b"}}}, SIGNALS)
    mon = Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
    for names, message in (({"ARR3.r": "x"}, "names 'ARR3.r', not an output"),
                           ({"ARR1.r": "r", "ARR2.r": "r"}, "published as 'r'")):
        with pytest.raises(OpcuaError, match=message):
            OpcuaMonitor(mon, "opc.tcp://127.0.0.1:1", NodeMap(m.nodes, names=names))
    path.write_text("[signals\n")
    with pytest.raises(OpcuaError, match="is not TOML"):
        load_map(path, SIGNALS)


def test_a_server_that_is_not_there_is_named(runs):
    arrs, _ = runs
    dead = f"opc.tcp://127.0.0.1:{free_port()}"
    live = OpcuaMonitor(Monitor(arrs, dt=1e-3, diagnose=False), dead, node_map("Motor"),
                        timeout=0.5)
    with pytest.raises(OpcuaError, match=f"cannot connect to the OPC UA server {dead}"):
        asyncio.run(live.run(duration=1.0))


def test_assembler_drops_incomplete_samples_and_stale_values():
    a = SampleAssembler(["x", "y"])
    a.add("x", 1, 1.0)
    a.add("y", 1, 2.0)
    a.add("x", 2, 3.0)  # y's value of stamp 2 never comes
    a.add("x", 3, 5.0)
    a.add("y", 3, 6.0)
    assert a.take() == [(1, {"x": 1.0, "y": 2.0}), (3, {"x": 5.0, "y": 6.0})]
    assert a.dropped == 1
    a.add("x", 3, 9.0)  # at or before what was released: stale
    assert a.stale == 1 and a.take() == []


def test_a_bad_status_or_a_value_that_is_not_a_number_is_nan():
    from types import SimpleNamespace

    from bondgraph.monitor.opcua import _Handler

    a = SampleAssembler(["x", "y"])
    lost = []
    h = _Handler(a, {1: "x", 2: "y"}, lost.append)

    def note(handle, value, status=None):
        dv = ua.DataValue(ua.Variant(value), StatusCode=status, SourceTimestamp=stamp(0))
        h.datachange_notification(None, value, SimpleNamespace(
            monitored_item=SimpleNamespace(Value=dv, ClientHandle=handle)))

    note(1, 2.5, ua.StatusCode(ua.StatusCodes.BadSensorFailure))
    note(2, "n/a")
    ((_, vals),) = a.take()
    assert np.isnan(vals["x"]) and np.isnan(vals["y"])
    h.status_change_notification(SimpleNamespace(Status=ua.StatusCode(ua.StatusCodes.BadTimeout)))
    assert lost == ["subscription status BadTimeout"]


# ------------------------------------------------------------------------------------ the CLI
def test_cli_runs_against_a_live_server(plant, tmp_path, capsys):
    url = plant.url
    done = threading.Event()

    async def controller():
        # the motor at its steady state, sampled at about 1 kHz, time stamps going on
        last = {name: float(v[-1]) for name, v in plant.motors["Cli"].items()}
        k = len(plant.motors["Cli"]["t"])
        while not done.is_set():
            for _ in range(25):
                for name in ("t", *SIGNALS):
                    value = k * 1e-3 if name == "t" else last[name]
                    dv = ua.DataValue(ua.Variant(value, ua.VariantType.Double),
                                      SourceTimestamp=stamp(k))
                    await plant.server.write_attribute_value(plant.ids["Cli", name], dv)
                k += 1
            await asyncio.sleep(0.02)

    feeding = asyncio.run_coroutine_threadsafe(controller(), plant.loop)
    nodes = tmp_path / "map.toml"
    out_port = free_port()
    nodes.write_text("[signals]\n" + "".join(f'{s} = "ns=2;s=Cli.{s}"\n' for s in SIGNALS)
                     + f'[outputs]\nserver = "opc.tcp://127.0.0.1:{out_port}"\n'
                     "[subscription]\nrate = 1000\npublishing_interval = 20\n")
    try:
        code = main(["monitor", MODEL, "--opcua", url, "--nodes", str(nodes), "--duration",
                     "1.0", "--json", "--no-diagnosis"])
    finally:
        done.set()
        feeding.result(10)
    assert code == 0
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines() if x.strip()]
    end = lines[-1]
    assert end["event"] == "end" and end["samples"] > 100 and end["reconnects"] == 0
    # a healthy verdict and no event but gaps: on a loaded machine the feeding thread may
    # fall behind and leave a sample incomplete, which the monitor reports as a gap
    assert end["verdict"] == "healthy"
    assert [x["event"] for x in lines[:-1]] == ["gap"] * end["gaps"]
    bad = tmp_path / "bad.toml"
    bad.write_text('[signals]\nU = "ns=2;s=U"\n')
    assert main(["monitor", MODEL, "--opcua", url, "--nodes", str(bad)]) == 2
    assert "signal 'i' has no node" in capsys.readouterr().err
    assert main(["monitor", MODEL, "--opcua", url, "--nodes", str(nodes), "--out", "r.csv"]) == 2
    assert "--out goes with --input" in capsys.readouterr().err
    assert main(["monitor", MODEL, "--input", "run.csv", "--nodes", str(nodes)]) == 2
    assert "--nodes and --duration go with --opcua" in capsys.readouterr().err
