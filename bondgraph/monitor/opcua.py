"""A live OPC UA source: the controller's variables in, residuals, alarms and verdicts out.

:class:`OpcuaMonitor` connects to the controller's OPC UA server, subscribes to the
variables of every signal the ARRs read (``[signals]`` of a mapping file, :func:`load_map`),
assembles the notifications into samples by their source time stamp, feeds them to a
:class:`~bondgraph.monitor.Monitor` block by block, and publishes the residuals, bounds,
alarms, the verdict and every event as OPC UA variables under a namespace of its own.
Needs the ``[opcua]`` extra (asyncua).

Data in: a data-change subscription, not polling.  At 1 kHz a read per sample is a round
trip per sample (and a poll can miss or repeat a sample); a subscription whose monitored
items have a queue and the trigger ``StatusValueTimestamp`` delivers every value the
controller wrote, a constant one included, with its source time stamp, in one publish
response per publishing interval.  A sample is the set of values with one source time
stamp; it is complete when every signal has one.  Values are delivered in order per
variable, so once every variable has delivered a later time stamp, an incomplete sample
will never complete: it is dropped, and the jump in the time stamps is a reported gap.

Data out: by default on a small OPC UA server the monitor hosts (``[outputs] server =
"opc.tcp://0.0.0.0:4841"``): a plant's controller servers seldom let a client add nodes
(the AddNodes service) or write into their address space, and the monitor then needs no
write access to the controller at all.  ``server = "source"`` creates the namespace and
its variables on the controller's server instead (it must allow AddNodes and the write of
its NamespaceArray), and creates them again after a reconnection.

Reconnection: when the connection is lost the monitor releases the samples it holds,
reports a :class:`~bondgraph.monitor.sources.Gap` (signal ``""``, reason ``connection
lost``), and connects again with exponential backoff; after the reconnection the filters
restart with their start-up bound (as ``--gaps skip`` after a gap in a file).  Events that
could not be published while the output server was away are published on reconnection.

Examples
--------
>>> m = parse_map({"signals": {"U": "ns=2;s=U", "i": "ns=2;s=i", "omega": "ns=2;i=7"}},
...               ("U", "i", "omega"))
>>> m.nodes["omega"], m.time, m.server
('ns=2;i=7', None, 'opc.tcp://0.0.0.0:4841')
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import math
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime, timedelta
from pathlib import Path
from typing import Any

import numpy as np

from bondgraph.arr import ARRSet
from bondgraph.errors import DataError
from bondgraph.monitor.core import Monitor, MonitorBlock
from bondgraph.monitor.sources import Feeder, Gap

__all__ = [
    "NodeMap",
    "OpcuaError",
    "OpcuaMonitor",
    "SampleAssembler",
    "load_map",
    "parse_map",
    "run_cli",
]

#: The namespace of the published variables unless the mapping names one.
NAMESPACE = "urn:bondgraph-fdi:monitor"
#: Where the monitor serves its outputs unless the mapping says otherwise.
SERVER = "opc.tcp://0.0.0.0:4841"
_STATUSES = ("isolated", "ambiguous", "unexplained")


class OpcuaError(DataError):
    """A bad mapping file, a node the server does not hold, a server that cannot be reached.

    Examples
    --------
    >>> issubclass(OpcuaError, DataError)
    True
    """


def _asyncua() -> Any:
    """The asyncua package (the ``[opcua]`` extra), or an :class:`OpcuaError` saying so."""
    try:
        import asyncua
    except ImportError:  # pragma: no cover - the extra
        raise OpcuaError(
            "the OPC UA source needs asyncua: pip install 'bondgraph-fdi[opcua]'"
        ) from None
    return asyncua


@dataclass(frozen=True)
class NodeMap:
    """The mapping file: where each signal is read, where the outputs are published.

    Attributes
    ----------
    nodes : dict of str to str
        Signal name to the node id (``"ns=2;s=Motor.i"``) of its variable.
    time : str or None
        The node id of the controller's time stamp variable (seconds), or None: ``t`` is
        then the source time stamp in seconds after the first sample's.
    namespace, folder : str
        The outputs' namespace URI and the folder (an object under ``Objects``) holding
        them; every output's node id is ``ns=<index of namespace>;s=<folder>.<name>``.
    server : str
        ``"source"`` (the controller's server) or the endpoint of the server the monitor
        hosts.
    publishing_interval : float
        Of the subscription, milliseconds.
    queue_size : int
        Of each monitored item (0: the server's maximum).
    rate : float or None
        The sampling rate (Hz), when the file gives it.
    names : dict of str to str
        Outputs published under another name (``[outputs.names]``: ``"ARR1.r" =
        "Joint1_residual"``); the others keep theirs (:meth:`output_names`).

    Examples
    --------
    >>> NodeMap({"i": "ns=2;s=i"}).folder
    'Monitor'
    """

    nodes: Mapping[str, str]
    time: str | None = None
    namespace: str = NAMESPACE
    folder: str = "Monitor"
    server: str = SERVER
    publishing_interval: float = 50.0
    queue_size: int = 0
    rate: float | None = None
    names: Mapping[str, str] = field(default_factory=dict)

    def published(self, name: str) -> str:
        """The browse name (and node id after ``<folder>.``) of output ``name``.

        Examples
        --------
        >>> NodeMap({}, names={"ARR1.r": "Joint1_residual"}).published("ARR1.r")
        'Joint1_residual'
        """
        return self.names.get(name, name)

    def output_names(self, arrs: Sequence[str]) -> list[str]:
        """The published variables' names (after ``<folder>.``), in publishing order.

        Examples
        --------
        >>> NodeMap({}).output_names(["ARR1"])[:5]
        ['t', 'samples', 'ARR1.r', 'ARR1.lo', 'ARR1.hi']
        """
        names = ["t", "samples"]
        for a in arrs:
            names += [f"{a}.r", f"{a}.lo", f"{a}.hi", f"{a}.alarm"]
        return [*names, "verdict", "event", "events", "gaps"]


def parse_map(data: Mapping[str, Any], signals: Sequence[str], source: str = "map") -> NodeMap:
    """A mapping (the parsed TOML) checked against the monitor's ``signals``.

    Raises
    ------
    OpcuaError
        A signal without a node, a name that is not a signal, a node id that does not
        parse, an unknown key or a value of the wrong type; each names the entry.

    Examples
    --------
    >>> parse_map({"signals": {"i": "ns=2;s=i", "x": "ns=2;s=x"}}, ["i"])
    Traceback (most recent call last):
    ...
    bondgraph.monitor.opcua.OpcuaError: map: [signals] names 'x', not a signal of the model (i)
    """
    ua = _asyncua().ua

    unknown = sorted(set(data) - {"signals", "outputs", "subscription"})
    if unknown:
        raise OpcuaError(f"{source}: unknown table [{unknown[0]}] (use [signals], [outputs], "
                         "[subscription])")
    table = data.get("signals")
    if not isinstance(table, Mapping):
        raise OpcuaError(f"{source}: no [signals] table (signal = \"node id\")")
    nodes: dict[str, str] = {}
    time_node = None
    for name, node in table.items():
        if name != "t" and name not in signals:
            raise OpcuaError(f"{source}: [signals] names {name!r}, not a signal of the model "
                             f"({', '.join(signals)})")
        if not isinstance(node, str):
            raise OpcuaError(f"{source}: signal {name!r}: the node id must be a string, got "
                             f"{node!r}")
        try:
            ua.NodeId.from_string(node)
        except Exception:  # asyncua raises several kinds on a bad node id
            raise OpcuaError(f"{source}: signal {name!r}: {node!r} is not a node id "
                             "(ns=2;s=Name or ns=2;i=42)") from None
        if name == "t":
            time_node = node
        else:
            nodes[name] = node
    missing = [s for s in signals if s not in nodes]
    if missing:
        raise OpcuaError(f"{source}: signal {missing[0]!r} has no node in [signals]")
    kw: dict[str, Any] = {}
    for tab, keys in (("outputs", {"namespace": str, "folder": str, "server": str}),
                      ("subscription", {"publishing_interval": float, "queue_size": int,
                                        "rate": float})):
        part = dict(data.get(tab, {})) if isinstance(data.get(tab, {}), Mapping) else None
        if part is None:
            raise OpcuaError(f"{source}: [{tab}] must be a table")
        if tab == "outputs" and "names" in part:
            kw["names"] = _renames(part.pop("names"), source)
        for key, value in part.items():
            if key not in keys:
                raise OpcuaError(f"{source}: [{tab}] has no key {key!r} "
                                 f"(keys: {', '.join(keys)})")
            kind = keys[key]
            ok = isinstance(value, kind) or (kind is float and isinstance(value, int))
            if not ok or isinstance(value, bool):
                raise OpcuaError(f"{source}: [{tab}] {key} must be a {kind.__name__}, got "
                                 f"{value!r}")
            kw[key] = kind(value)
    for key in ("publishing_interval", "rate"):
        if key in kw and not (math.isfinite(kw[key]) and kw[key] > 0):
            raise OpcuaError(f"{source}: [subscription] {key} must be positive")
    if kw.get("queue_size", 0) < 0:
        raise OpcuaError(f"{source}: [subscription] queue_size must be 0 or more")
    server = kw.get("server", SERVER)
    if server != "source" and not server.startswith("opc.tcp://"):
        raise OpcuaError(f"{source}: [outputs] server must be \"source\" or an "
                         f"opc.tcp:// endpoint, got {server!r}")
    return NodeMap(nodes, time_node, **kw)


def _renames(table: Any, source: str) -> dict[str, str]:
    if not isinstance(table, Mapping):
        raise OpcuaError(f"{source}: [outputs.names] must be a table (output = \"name\")")
    out: dict[str, str] = {}
    for key, value in table.items():
        if not isinstance(value, str) or not value or "." in value:
            raise OpcuaError(f"{source}: [outputs.names] {key!r} must be a name without "
                             f"'.', got {value!r}")
        out[key] = value
    return out


def load_map(path: str | Path, signals: Sequence[str]) -> NodeMap:
    """Read a mapping file ``map.toml`` (:func:`parse_map` checks it).

    Examples
    --------
    >>> import os, tempfile
    >>> p = os.path.join(tempfile.mkdtemp(), "map.toml")
    >>> _ = open(p, "w").write('[signals]\\ni = "ns=2;s=i"\\n[outputs]\\nserver = "source"\\n')
    >>> load_map(p, ["i"]).server
    'source'
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise OpcuaError(f"no such mapping file {str(path)!r}") from None
    except tomllib.TOMLDecodeError as exc:
        raise OpcuaError(f"{str(path)!r} is not TOML: {exc}") from None
    return parse_map(data, signals, str(path))


class SampleAssembler:
    """Notifications (variable, source time stamp, value) into whole samples, in order.

    A sample is complete when every key has a value at its time stamp.  Each variable
    delivers its values in order, so a time stamp at or before every variable's latest is
    final: complete samples up to there are released, incomplete ones dropped (counted in
    ``dropped``); a value at or before the last released time stamp is stale (``stale``).

    Examples
    --------
    >>> a = SampleAssembler(["U", "i"])
    >>> a.add("U", 1, 24.0); a.add("i", 1, 0.5); a.add("U", 2, 24.0)
    >>> a.take()
    [(1, {'U': 24.0, 'i': 0.5})]
    >>> a.add("U", 3, 24.0); a.add("i", 3, 0.4); a.take(), a.dropped
    ([(3, {'U': 24.0, 'i': 0.4})], 1)
    """

    def __init__(self, keys: Sequence[str]) -> None:
        self.keys = tuple(keys)
        self.dropped = 0
        self.stale = 0
        self._released: Any = None
        self.reset()

    def reset(self) -> None:
        """Forget the pending values (after a reconnection)."""
        self._pending: dict[Any, dict[str, float]] = {}
        self._latest: dict[str, Any] = {}

    def add(self, key: str, stamp: Any, value: float) -> None:
        """One notification: ``value`` of ``key`` at source time stamp ``stamp``."""
        if self._released is not None and stamp <= self._released:
            self.stale += 1
            return
        self._pending.setdefault(stamp, {})[key] = value
        self._latest[key] = stamp

    def take(self) -> list[tuple[Any, dict[str, float]]]:
        """The samples that are final, oldest first (complete ones only)."""
        if len(self._latest) < len(self.keys) or not self._pending:
            return []
        horizon = min(self._latest.values())
        out = []
        for stamp in sorted(s for s in self._pending if s <= horizon):
            vals = self._pending.pop(stamp)
            if len(vals) == len(self.keys):
                out.append((stamp, vals))
            else:
                self.dropped += 1
        self._released = horizon
        return out


def _number(value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        return math.nan
    return x


class _Handler:
    """The subscription's callback: every value into the assembler (nothing else)."""

    def __init__(self, assembler: SampleAssembler, keys: Mapping[int, str],
                 lost: Callable[[str], None]) -> None:
        self.assembler = assembler
        self.keys = keys
        self.lost = lost

    def datachange_notification(self, node: Any, val: Any, data: Any) -> None:
        dv = data.monitored_item.Value
        key = self.keys[data.monitored_item.ClientHandle]
        stamp = dv.SourceTimestamp or dv.ServerTimestamp
        good = dv.StatusCode is None or dv.StatusCode.is_good()
        self.assembler.add(key, stamp, _number(val) if good else math.nan)

    def status_change_notification(self, status: Any) -> None:
        code = getattr(status, "Status", None)
        if code is not None and not code.is_good():
            self.lost(f"subscription status {code.name}")


class _Outputs:
    """The published variables: on a server object (hosted) or through a client."""

    def __init__(self, node_map: NodeMap, names: Sequence[str]) -> None:
        self.map = node_map
        self.arrs = tuple(names)
        self.names = node_map.output_names(self.arrs)
        self.ready = False
        self._ids: list[Any] = []
        self._target: Any = None

    async def create(self, target: Any) -> None:
        """The namespace, the folder and the variables on ``target`` (server or client)."""
        ua = _asyncua().ua

        try:
            idx = await target.register_namespace(self.map.namespace)
        except Exception as exc:
            raise OpcuaError(
                f"cannot register the output namespace {self.map.namespace!r} on the server: "
                f"{exc!r} (the server may not allow it: publish on a server of the monitor's "
                "own, [outputs] server = \"opc.tcp://HOST:PORT\")"
            ) from None
        folder_id = ua.NodeId(self.map.folder, idx)
        objects = target.nodes.objects
        await self._node(target, objects, folder_id, self.map.folder, None)
        folder = target.get_node(folder_id)
        self._ids = []
        for name in self.names:
            shown = self.map.published(name)
            nid = ua.NodeId(f"{self.map.folder}.{shown}", idx)
            await self._node(target, folder, nid, shown, self._initial(name))
            self._ids.append(nid)
        self._target = target
        self.ready = True

    @staticmethod
    def _initial(name: str) -> Any:
        ua = _asyncua().ua

        if name.endswith(".alarm"):
            return ua.Variant(False, ua.VariantType.Boolean)
        if name in ("verdict", "event"):
            return ua.Variant("healthy" if name == "verdict" else "", ua.VariantType.String)
        if name in ("samples", "events", "gaps"):
            return ua.Variant(0, ua.VariantType.Int64)
        return ua.Variant(math.nan, ua.VariantType.Double)

    async def _node(self, target: Any, parent: Any, nid: Any, name: str, value: Any) -> None:
        ua = _asyncua().ua

        node = target.get_node(nid)
        try:
            await node.read_browse_name()
            return  # already there (a server that kept it over a restart)
        except ua.UaStatusCodeError:
            pass
        try:
            if value is None:
                await parent.add_folder(nid, name)
            else:
                await parent.add_variable(nid, name, value.Value, value.VariantType)
        except ua.UaStatusCodeError as exc:
            raise OpcuaError(
                f"the server has no output node {nid.to_string()!r} and does not let the "
                f"monitor add it ({exc.__class__.__name__}): create it there (writable), or "
                "publish on a server of the monitor's own ([outputs] server = "
                "\"opc.tcp://HOST:PORT\")"
            ) from None

    def values(self, block: MonitorBlock | None, state: dict) -> list[Any]:
        """The variables' values after ``block`` (the last sample; alarms over the block)."""
        ua = _asyncua().ua

        d = ua.VariantType.Double
        out: list[Any] = []
        last = len(block) - 1 if block is not None and len(block) else None
        out.append(ua.Variant(float(block.t[last]) if last is not None else state["t"], d))
        out.append(ua.Variant(int(state["samples"]), ua.VariantType.Int64))
        for a in self.arrs:
            if last is None:
                vals = state["last"].get(a, (math.nan, math.nan, math.nan, False))
            else:
                vals = (float(block.residuals[a][last]), float(block.lower[a][last]),
                        float(block.upper[a][last]), bool(block.alarms[a].any()))
                state["last"][a] = vals
            out += [ua.Variant(vals[0], d), ua.Variant(vals[1], d), ua.Variant(vals[2], d),
                    ua.Variant(vals[3], ua.VariantType.Boolean)]
        return out

    async def write(self, values: Sequence[Any], stamp: datetime) -> None:
        """Write the first ``len(values)`` variables (one request through a client)."""
        ua = _asyncua().ua

        dvs = [ua.DataValue(v, SourceTimestamp=stamp) for v in values]
        ids = self._ids[: len(dvs)]
        await self._write(ids, dvs)

    async def write_named(self, items: Sequence[tuple[str, Any]], stamp: datetime) -> None:
        ua = _asyncua().ua

        ids = [self._ids[self.names.index(n)] for n, _ in items]
        await self._write(ids, [ua.DataValue(v, SourceTimestamp=stamp) for _, v in items])

    async def _write(self, ids: list[Any], dvs: list[Any]) -> None:
        Server, ua = _asyncua().Server, _asyncua().ua

        if isinstance(self._target, Server):
            for nid, dv in zip(ids, dvs, strict=True):
                await self._target.write_attribute_value(nid, dv)
        else:
            res = await self._target.uaclient.write_attributes(ids, dvs, ua.AttributeIds.Value)
            for nid, r in zip(ids, res, strict=True):
                if not r.is_good():
                    raise OpcuaError(f"the server refuses the write of output node "
                                     f"{nid.to_string()!r}: {r.name} (make it writable)")


class OpcuaMonitor:
    """A :class:`~bondgraph.monitor.Monitor` fed by an OPC UA server, publishing back.

    Parameters
    ----------
    monitor : Monitor
    url : str
        The controller's endpoint, ``opc.tcp://HOST:PORT``.
    node_map : NodeMap
        From :func:`load_map`.
    on_event, on_block : callable, optional
        Called with each event (the monitor's, and :class:`~bondgraph.monitor.sources.Gap`)
        and each block of results, as they come.
    backoff : (float, float)
        The first delay before a reconnection attempt and its cap (seconds); the delay
        doubles on each failed attempt.
    timeout : float
        Of each request, and of the first connection (seconds).

    Attributes
    ----------
    connected : asyncio.Event
        Set while subscribed (inside :meth:`run`).
    reconnects : int
        Reconnections made.
    events : list
        Every event so far.

    Examples
    --------
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> mon = Monitor(dc_motor_joint().arrs(), dt=1e-3, diagnose=False)
    >>> nmap = NodeMap({"U": "ns=2;s=U", "i": "ns=2;s=i", "omega": "ns=2;s=omega"})
    >>> OpcuaMonitor(mon, "opc.tcp://127.0.0.1:4840", nmap)
    OpcuaMonitor(opc.tcp://127.0.0.1:4840, 3 signals, 0 samples)
    """

    def __init__(
        self,
        monitor: Monitor,
        url: str,
        node_map: NodeMap,
        *,
        on_event: Callable[[Any], None] | None = None,
        on_block: Callable[[MonitorBlock], None] | None = None,
        backoff: tuple[float, float] = (0.1, 5.0),
        timeout: float = 4.0,
    ) -> None:
        missing = [s for s in monitor.signals if s not in node_map.nodes]
        if missing:
            raise OpcuaError(f"signal {missing[0]!r} has no node in the mapping")
        outputs = node_map.output_names(monitor.names)
        unknown = sorted(set(node_map.names) - set(outputs))
        if unknown:
            raise OpcuaError(f"[outputs.names] names {unknown[0]!r}, not an output (outputs: "
                             f"{', '.join(outputs)})")
        published = [node_map.published(n) for n in outputs]
        twice = sorted({n for n in published if published.count(n) > 1})
        if twice:
            raise OpcuaError(f"[outputs.names]: two outputs would be published as {twice[0]!r}")
        self.monitor = monitor
        self.url = url
        self.map = node_map
        self.on_event = on_event
        self.on_block = on_block
        self.backoff = (float(backoff[0]), float(backoff[1]))
        self.timeout = float(timeout)
        self.keys = [*monitor.signals, *(["t"] if node_map.time else [])]
        self.assembler = SampleAssembler(self.keys)
        self.events: list[Any] = []
        self.reconnects = 0
        self.received = 0
        self.connected = asyncio.Event()
        self.outputs = _Outputs(node_map, monitor.names)
        self._feeder = Feeder(monitor, gaps="skip", on_block=self._block,
                              on_event=self._event)
        self._t_last = math.nan
        self._stamp0: datetime | None = None
        self._stamp: datetime | None = None
        self._unpublished: list[Any] = []
        self._blocks: list[MonitorBlock] = []
        self._state: dict[str, Any] = {"t": math.nan, "samples": 0, "last": {},
                                       "verdict": "healthy", "gaps": 0}

    # ------------------------------------------------------------------ feeding
    def _block(self, block: MonitorBlock) -> None:
        self._blocks.append(block)
        self._t_last = float(block.t[-1])
        if self.on_block is not None:
            self.on_block(block)

    def _event(self, event: Any) -> None:
        self.events.append(event)
        self._unpublished.append(event)
        if event.kind == "detected" and self._state["verdict"] == "healthy":
            self._state["verdict"] = "detected"
        elif event.kind in _STATUSES:
            self._state["verdict"] = event.kind
        elif event.kind == "gap":
            self._state["gaps"] += 1
        if self.on_event is not None:
            self.on_event(event)

    def _drain(self) -> int:
        """Feed the samples the assembler released; returns their number."""
        samples = self.assembler.take()
        if not samples:
            return 0
        if self._stamp0 is None:
            self._stamp0 = samples[0][0]
        block: dict[str, np.ndarray] = {}
        if self.map.time is not None:
            block["t"] = np.array([v["t"] for _, v in samples])
        else:
            block["t"] = np.array([_seconds(s - self._stamp0) for s, _ in samples])
        for name in self.monitor.signals:
            block[name] = np.array([v[name] for _, v in samples])
        self._stamp = samples[-1][0]
        k0 = self.received
        self.received += len(samples)
        self._feeder.feed(k0, block)
        self._state["samples"] = self._feeder.fed
        return len(samples)

    def _lost(self, reason: str) -> None:
        self._feeder.gap(Gap(self._t_last, self.received, "", f"connection lost: {reason}"))
        self.assembler.reset()

    # ------------------------------------------------------------------ publishing
    async def _publish(self) -> None:
        out = self.outputs
        if not out.ready:
            return
        blocks, self._blocks = self._blocks, []
        block = _concat(blocks) if len(blocks) > 1 else (blocks[0] if blocks else None)
        if block is not None and len(block):
            self._state["t"] = float(block.t[-1])
        stamp = self._stamp or datetime.now().astimezone()
        try:
            if block is not None:
                await out.write(out.values(block, self._state), stamp)
            ua = _asyncua().ua

            while self._unpublished:
                e = self._unpublished[0]
                count = len(self.events) - len(self._unpublished) + 1
                await out.write_named([
                    ("event", ua.Variant(json.dumps(e.to_json()), ua.VariantType.String)),
                    ("events", ua.Variant(count, ua.VariantType.Int64)),
                ], stamp)
                self._unpublished.pop(0)
            await out.write_named([
                ("verdict", ua.Variant(self._state["verdict"], ua.VariantType.String)),
                ("gaps", ua.Variant(self._state["gaps"], ua.VariantType.Int64)),
            ], stamp)
        except _link_errors() as exc:
            if self.map.server != "source":
                raise
            out.ready = False  # the controller went away: publish again on reconnection
            del exc

    # ------------------------------------------------------------------ the loop
    async def _resolve(self, client: Any) -> dict[int, str]:
        """The signals' nodes on the server: each must exist and be a variable."""
        ua = _asyncua().ua

        handles = {}
        nodes = {**self.map.nodes, **({"t": self.map.time} if self.map.time else {})}
        for k, (name, nid) in enumerate(nodes.items()):
            node = client.get_node(nid)
            try:
                cls = await node.read_node_class()
            except ua.UaStatusCodeError as exc:
                raise OpcuaError(f"signal {name!r}: the server {self.url} has no node {nid!r} "
                                 f"({exc.__class__.__name__})") from None
            if cls != ua.NodeClass.Variable:
                raise OpcuaError(f"signal {name!r}: node {nid!r} is a {cls.name}, not a "
                                 "variable")
            handles[1000 + k] = name
        return handles

    async def _subscribe(self, client: Any, handles: dict[int, str], lost) -> Any:
        ua = _asyncua().ua

        sub = await client.create_subscription(self.map.publishing_interval,
                                               _Handler(self.assembler, handles, lost))
        flt = ua.DataChangeFilter()
        flt.Trigger = ua.DataChangeTrigger.StatusValueTimestamp
        reqs = []
        names = {**self.map.nodes, **({"t": self.map.time} if self.map.time else {})}
        for handle, name in handles.items():
            rv = ua.ReadValueId()
            rv.NodeId = ua.NodeId.from_string(names[name])
            rv.AttributeId = ua.AttributeIds.Value
            p = ua.MonitoringParameters()
            p.ClientHandle = handle
            p.SamplingInterval = 0.0
            p.QueueSize = self.map.queue_size or 2**31 - 1
            p.DiscardOldest = True
            p.Filter = flt
            r = ua.MonitoredItemCreateRequest()
            r.ItemToMonitor = rv
            r.MonitoringMode = ua.MonitoringMode.Reporting
            r.RequestedParameters = p
            reqs.append(r)
        for name, res in zip(handles.values(), await sub.create_monitored_items(reqs),
                             strict=True):
            if isinstance(res, ua.StatusCode):
                raise OpcuaError(f"signal {name!r}: cannot subscribe to {names[name]!r}: "
                                 f"{res.name}")
        return sub

    async def run(self, duration: float | None = None,
                  stop: asyncio.Event | None = None) -> dict[str, Any]:
        """Connect, subscribe and monitor for ``duration`` seconds (None: until ``stop``).

        Returns the summary: samples fed, alarm counts per ARR, the verdict, gaps,
        reconnections, samples dropped (incomplete).  The first connection failing is an
        :class:`OpcuaError`; later losses are gaps, followed by reconnection attempts.
        """
        Client, Server = _asyncua().Client, _asyncua().Server

        loop = asyncio.get_running_loop()
        stop = stop or asyncio.Event()
        server = None
        if self.map.server != "source":
            server = Server()
            await server.init()
            server.set_endpoint(self.map.server)
            server.set_server_name("bondgraph-fdi monitor")
            await self.outputs.create(server)
            await server.start()
        # the duration counts from here (a hosted server takes a second or two to start)
        end = None if duration is None else loop.time() + duration
        counts = dict.fromkeys(self.monitor.names, 0)

        def count(block: MonitorBlock) -> None:
            for a in counts:
                counts[a] += int(block.alarms[a].sum())

        user_block = self.on_block
        self.on_block = (lambda b: (count(b), user_block(b))) if user_block else count
        first = True
        live = False  # subscribed, since the last gap
        delay = self.backoff[0]
        try:
            while not stop.is_set() and (end is None or loop.time() < end):
                client = Client(self.url, timeout=self.timeout, watchdog_intervall=0.5)
                reason: list[str] = []
                lost_evt = asyncio.Event()

                def lost(why: str, reason=reason, lost_evt=lost_evt) -> None:
                    reason.append(why)
                    lost_evt.set()

                async def on_lost(exc: Exception, lost=lost) -> None:
                    lost(f"{exc.__class__.__name__}: {exc}")

                client.connection_lost_callback = on_lost
                try:
                    await asyncio.wait_for(client.connect(), self.timeout)
                except _link_errors() as exc:
                    if first:
                        raise OpcuaError(f"cannot connect to the OPC UA server {self.url}: "
                                         f"{exc!r}") from None
                    await _quiet_disconnect(client)
                    await _sleep_until(delay, stop, end, loop)
                    delay = min(2 * delay, self.backoff[1])
                    continue
                try:
                    handles = await self._resolve(client)
                    if server is None:
                        await self.outputs.create(client)
                    await self._subscribe(client, handles, lost)
                    if not first:
                        self.reconnects += 1
                    first = False
                    live = True
                    delay = self.backoff[0]
                    self.connected.set()
                    await self._publish()
                    tick = self.map.publishing_interval / 1000.0
                    while not (lost_evt.is_set() or stop.is_set()):
                        left = None if end is None else end - loop.time()
                        if left is not None and left <= 0:
                            break
                        wait = tick if left is None else min(tick, left)
                        waiters = [asyncio.ensure_future(stop.wait()),
                                   asyncio.ensure_future(lost_evt.wait())]
                        await asyncio.wait(waiters, timeout=wait,
                                           return_when=asyncio.FIRST_COMPLETED)
                        for w in waiters:  # none left pending: memory stays flat
                            w.cancel()
                        self._drain()
                        await self._publish()
                except _link_errors() as exc:
                    if first:
                        raise OpcuaError(f"the OPC UA server {self.url} failed: {exc!r}") \
                            from None
                    lost(f"{exc.__class__.__name__}: {exc}")
                self.connected.clear()
                self._drain()
                if lost_evt.is_set() and live:  # one gap per lost subscription
                    live = False
                    self._lost(reason[0] if reason else "unknown")
                    if server is None:
                        self.outputs.ready = False
                    else:
                        await self._publish()
                await _quiet_disconnect(client)
                if lost_evt.is_set():
                    await _sleep_until(delay, stop, end, loop)
                else:
                    break
            self._feeder.close()
            await self._publish()
        finally:
            self.on_block = user_block
            self.connected.clear()
            if server is not None:
                await server.stop()
        verdicts = [e.kind for e in self.events if e.kind in _STATUSES]
        return {
            "event": "end",
            "model": self.monitor.arrs.model,
            "samples": self._feeder.fed,
            "dt": self.monitor.dt,
            "alarms": counts,
            "verdict": verdicts[-1] if verdicts else
            ("detected" if any(counts.values()) else "healthy"),
            "gaps": self._state["gaps"],
            "reconnects": self.reconnects,
            "dropped": self.assembler.dropped,
        }

    def __repr__(self) -> str:
        return (f"OpcuaMonitor({self.url}, {len(self.map.nodes)} signals, "
                f"{self._feeder.fed} samples)")


def _link_errors() -> tuple[type[BaseException], ...]:
    """What a lost or broken connection raises (a refused request too: ``UaError``)."""
    return (TimeoutError, OSError, ConnectionError, _asyncua().ua.UaError)


def _seconds(delta: timedelta) -> float:
    return delta.total_seconds()


def _concat(blocks: list[MonitorBlock]) -> MonitorBlock:
    """Blocks as one (only what publishing reads: t, residuals, bounds, alarms)."""
    names = blocks[0].names
    cols: dict[str, Any] = {"t": np.concatenate([b.t for b in blocks])}
    for key, attr in (("r", "residuals"), ("lo", "lower"), ("hi", "upper"),
                      ("a", "thresholds"), ("alarm", "alarms"), ("raw", "raw_alarms")):
        cols[key] = {a: np.concatenate([getattr(b, attr)[a] for b in blocks]) for a in names}
    return MonitorBlock(names, [], [], cols)


async def _sleep_until(delay: float, stop: asyncio.Event, end: float | None, loop) -> None:
    if end is not None:
        delay = max(0.0, min(delay, end - loop.time()))
    with contextlib.suppress(asyncio.TimeoutError):
        await asyncio.wait_for(stop.wait(), delay)


async def _quiet_disconnect(client: Any) -> None:
    try:
        await asyncio.wait_for(client.disconnect(), 1.0)
    except Exception:  # the server is gone: nothing to close
        with contextlib.suppress(Exception):
            client.disconnect_socket()


def run_cli(args: Any, arrs: ARRSet, persistence: tuple[int, int] | None = None) -> int:
    """``bondgraph monitor MODULE:FACTORY --opcua URL --nodes map.toml`` (:mod:`bondgraph.cli`).

    ``args`` are the command line's (``opcua``, ``nodes``, ``rate``, ``duration``, ``tau``,
    ``no_diagnosis``, ``json``), ``arrs`` the model's ARRs.  Events are JSON lines on
    stdout as they come, then the summary (``--json``) or one line on stderr.

    Examples
    --------
    >>> import argparse
    >>> from bondgraph.examples.dc_motor import dc_motor_joint
    >>> run_cli(argparse.Namespace(nodes=None), dc_motor_joint().arrs())
    Traceback (most recent call last):
    ...
    bondgraph.cliutil.CLIError: --opcua needs the mapping file --nodes map.toml
    """
    import logging
    import sys

    from bondgraph.cliutil import CLIError

    # asyncua logs a lost connection with tracebacks: the gap event reports it here
    logging.getLogger("asyncua").setLevel(logging.CRITICAL)
    if args.nodes is None:
        raise CLIError("--opcua needs the mapping file --nodes map.toml")
    for flag in ("out", "map"):
        if getattr(args, flag, None):
            raise CLIError(f"--{flag} goes with --input: with --opcua the results are "
                           "published as OPC UA variables (--nodes map.toml, [outputs])")
    signals = sorted({n for a in arrs for n in a.signals})
    node_map = load_map(args.nodes, signals)
    rate = args.rate if args.rate is not None else node_map.rate
    if rate is None:
        raise CLIError("--opcua needs the sampling rate: --rate HZ or [subscription] rate")
    if not (math.isfinite(rate) and rate > 0):
        raise CLIError(f"--rate must be positive, got {rate}")
    if args.duration is not None and not args.duration > 0:
        raise CLIError(f"--duration must be positive, got {args.duration}")
    mon = Monitor(arrs, dt=1.0 / rate, tau=args.tau,
                  persistence=persistence,
                  diagnose=not args.no_diagnosis)

    def on_event(e: Any) -> None:
        print(json.dumps(e.to_json()), flush=True)

    live = OpcuaMonitor(mon, args.opcua, node_map, on_event=on_event)
    try:
        summary = asyncio.run(live.run(args.duration))
    except KeyboardInterrupt:  # pragma: no cover - interactive
        summary = {"event": "end", "samples": live._feeder.fed, "interrupted": True}
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"{arrs.model}: {summary['samples']} samples from {args.opcua}, verdict: "
              f"{summary.get('verdict')}, gaps: {summary.get('gaps')}", file=sys.stderr)
    return 0
