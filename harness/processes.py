"""Agents in separate OS processes over eclipse-zenoh (docs/processes.md), run in lock step so
that a run split over processes computes exactly what the single process computes.

The world process keeps the simulated world, the devices, the clocks and the order of events
(the :class:`~easpec.runtime.scheduler.Scheduler`); a *process* is a group of an agent's virtual
elements (its virtual effectors, receptors and control subsystem, or one virtual receptor on
its own), whose memory lives there. When elements of a process are due at an instant, the world
process sends that process one ``steps`` message (runtime/wire.py) with each one's instant-i
input buffers; the process computes each step with its own memory, keeps the memory for i+1, and
replies one ``results`` message: per element the outputs, the memory fields that can cross
processes (opaque ones such as a kinematic model stay), the ``??`` fallbacks taken and, when
recorded, the named values. The world process commits and transports as usual
(:meth:`Scheduler.delegate_steps`). The steps of the next instant are sent as soon as the
transport of this one is done, so that the processes compute them while the world moves its
physics and devices to that instant; they are used only if the elements, steps and input values
due then are exactly those sent (a fault hook may change an input in between: then they are
sent again).

Transport: Zenoh publisher/subscriber pairs in peer mode, no router (express, reliable; steps on
``PREFIX/PROCESS/steps``, results on ``PREFIX/PROCESS/results``, both taken from channels on the
main threads, so that no Python callback waits for the GIL; the low-latency transport, messages
over 60 kB in fragments), and a query (``PREFIX/PROCESS/step``) for the handshake and the end.
The world process listens on an endpoint (a Unix socket by default, TCP for processes started by
hand), every process connects to it; multicast scouting is off. A process whose liveliness token goes
(killed, crashed, its machine gone) or that does not answer within the timeout (hung) is *lost*:
its elements stop stepping, their outputs age, consumers' ``within`` limits make them treat the
data as missing, the real effectors hold their last command, and metrics.json names the lost
process. A message that is not ours (foreign bytes, another version, a wrong element or
sequence) is rejected and counted on either side, never acted on.

``spec-agent`` (harness/agent_process.py) is the process side: started by ``spec-run --processes`` itself,
or by hand on another machine (``--zenoh-connect``).
"""
from __future__ import annotations

import hashlib
import json
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple

from easpec.runtime import wire
from easpec.runtime.agent import AgentDefinition, StepContext
from easpec.runtime.value_types import (
    OpaqueType,
    OptionalType,
    RecordType,
    RuntimeType,
    TrajectoryType,
)
from easpec.runtime.values import Record

MODES = ("agents", "receptors", "elements")
#: chained steps whose compute takes less (µs, mean so far) are answered with the first steps
MERGE_BELOW_US = 50.0
ZENOH_HINT = "agents in separate processes need eclipse-zenoh: pip install -e '.[processes]'"


class ProcessError(RuntimeError):
    """A process could not be started, did not join, or speaks another spec or format."""


def require_zenoh():
    try:
        import zenoh
    except ImportError as exc:
        raise ProcessError(f"{ZENOH_HINT} ({exc})") from None
    return zenoh


@dataclass(frozen=True)
class ProcessOptions:
    """How ``spec-run --processes`` splits and connects a run. ``source`` (and ``agent``,
    ``libraries``) is what each spawned process loads: the spec file or folder, or a generated
    module, as given to spec-run. ``remote``: processes not spawned here but started by hand
    (``spec-agent``), possibly on another machine; ``kill``: (process, simulated time) pairs at
    which a spawned process is sent SIGKILL (the fault test)."""

    source: str
    agent: str | None = None
    mode: str = "agents"
    listen: tuple[str, ...] = ()  # default: tcp/127.0.0.1 on a free port
    connect: tuple[str, ...] = ()
    key: str | None = None  # key-expression prefix; default easpec/<random>
    remote: tuple[str, ...] = ()
    timeout_s: float = 2.0
    startup_s: float = 60.0
    libraries: tuple[str, ...] = ()
    kill: tuple[tuple[str, float], ...] = ()


@dataclass(frozen=True)
class ProcessGroup:
    """One OS process: a name (a Zenoh key chunk), the agent, the element slots it runs."""

    name: str
    agent: str
    elements: tuple[str, ...]


def plan_processes(agent: AgentDefinition, idle: frozenset[str] | set[str], mode: str = "agents") -> list[ProcessGroup]:
    """The processes of a run: ``agents``: one per agent, with all its running virtual elements;
    ``receptors``: besides, each running virtual receptor in a process of its own (the usual
    candidate for another machine); ``elements``: every running virtual element on its own.
    Real effectors and receptors stay with the world (they are its devices), and so do idle
    elements (nothing reads their outputs under this behaviour: they never run)."""
    if mode not in MODES:
        raise ProcessError(f"--processes {mode!r}: choose one of {', '.join(MODES)}")
    by_agent: dict[str, list[str]] = {}
    alone: list[ProcessGroup] = []
    for inst in agent.elements:
        if inst.is_device or inst.slot in idle:
            continue
        owner = agent.agent_of(inst.slot).name
        kind = inst.definition.kind
        if mode == "elements" or (mode == "receptors" and kind == "virtual_receptor"):
            alone.append(ProcessGroup(f"{owner}-{inst.slot}", owner, (inst.slot,)))
        else:
            by_agent.setdefault(owner, []).append(inst.slot)
    return [ProcessGroup(a, a, tuple(slots)) for a, slots in by_agent.items()] + alone


def transferable(rtype: RuntimeType) -> bool:
    """Whether values of ``rtype`` can cross processes: everything but opaque values."""
    if isinstance(rtype, OpaqueType):
        return False
    if isinstance(rtype, (OptionalType, TrajectoryType)):
        return transferable(rtype.inner)
    if isinstance(rtype, RecordType):
        return all(transferable(t) for _, t in rtype.fields)
    return True


def fingerprint(agent: AgentDefinition) -> str:
    """A digest of the agent's structure (elements, buffers, memory fields, functions, links):
    both ends of a run must have compiled the same spec."""
    parts: list[str] = [agent.name]
    for inst in agent.elements:
        d = inst.definition
        parts.append(repr((inst.slot, inst.symbol, d.kind, inst.period_us, inst.phase_us, inst.device,
                           tuple((k, str(t)) for k, t in d.inputs.items()),
                           tuple((k, str(t)) for k, t in d.outputs.items()),
                           tuple((k, str(t)) for k, t in d.memory.items()),
                           tuple(sorted(d.max_age_us.items())), tuple(d.functions), tuple(d.fused_steps.items()))))
    parts += [repr((ln.producer, ln.producer_buffer, ln.consumer, ln.consumer_buffer)) for ln in agent.links]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:32]


def zenoh_config(listen: tuple[str, ...] | list[str] = (), connect: tuple[str, ...] | list[str] = ()):
    """A peer-mode Zenoh configuration on explicit endpoints: no router, no multicast scouting,
    and the low-latency transport (no batching pipeline and its thread between a put and the
    socket: measured here, 40 % less CPU per exchange), which needs QoS off and carries no message
    over 64 KiB: larger ones go as :func:`wire.fragments`. A peer configured otherwise still
    connects (the transport then falls back to Zenoh's usual one)."""
    zenoh = require_zenoh()
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("transport/unicast/lowlatency", "true")
    config.insert_json5("transport/unicast/qos/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    return config


def local_endpoint(folder: str | Path) -> str | None:
    """A Unix socket in ``folder`` for processes on this machine (cheaper than TCP loopback), or
    None where there are none or the path would be too long for one."""
    path = str(Path(folder) / "world.sock")
    if not hasattr(socket, "AF_UNIX") or len(path.encode()) > 100:
        return None
    return f"unixsock-stream/{path}"


def free_endpoint(host: str = "127.0.0.1") -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return f"tcp/{host}:{s.getsockname()[1]}"


def _loopback(endpoint: str) -> str:
    """Where a process on this machine connects to reach ``endpoint`` (0.0.0.0 -> 127.0.0.1)."""
    return endpoint.replace("/0.0.0.0:", "/127.0.0.1:").replace("/[::]:", "/[::1]:")


def _stats(values: list[float]) -> dict | None:
    if not values:
        return None
    v = sorted(values)
    return {"median": round(v[len(v) // 2] * 1e3, 4), "p99": round(v[min(len(v) - 1, int(len(v) * 0.99))] * 1e3, 4),
            "max": round(v[-1] * 1e3, 4), "count": len(v)}


class RemoteStepError(RuntimeError):
    """A transition function raised in its process; the message points at the spec line."""


@dataclass
class _Remote:
    group: ProcessGroup
    publisher: Any = None  # PREFIX/NAME/steps, express: each message goes out at once
    subscribers: list = field(default_factory=list)  # its results, and its liveliness
    results: Any = None  # the subscriber (a channel) of PREFIX/NAME/results
    gone: bool = False  # its liveliness token was dropped: it died
    waiting_since: float | None = None  # when the world began to wait for it (the watchdog's)
    abandoned: set[int] = field(default_factory=set)  # sequences of steps sent ahead and not used
    reassembly: wire.Reassembly = field(default_factory=wire.Reassembly)  # of its fragmented results
    waits: list[float] = field(default_factory=list)  # how long the world waited for each answer
    child: subprocess.Popen | None = None
    stderr: Path | None = None
    pid: int | None = None
    host: str | None = None
    steps: int = 0
    replies: int = 0  # results messages taken
    lost: dict | None = None
    stats: dict | None = None  # what the process reported at the end
    round_trips: list[float] = field(default_factory=list)
    computes: list[float] = field(default_factory=list)


class ProcessCluster:
    """The world process's side: spawns the processes of :func:`plan_processes`, hands them
    their elements, and computes those elements' steps through them."""

    def __init__(self, options: ProcessOptions, agent: AgentDefinition, world: str | Path | None = None) -> None:
        self.zenoh = require_zenoh()
        self.world = world  # the world file whose [kinematics] the processes register
        self.options = options
        self.agent = agent
        self.key = options.key or f"easpec/{secrets.token_hex(6)}"
        self._tmp = tempfile.TemporaryDirectory(prefix="easpec-processes-")
        # by default a Unix socket: every process is spawned here (one started by hand, remote,
        # needs an endpoint it can reach: TCP, given with --zenoh-listen or a free loopback port)
        local = None if options.remote else local_endpoint(self._tmp.name)
        self.listen = options.listen or ((local,) if local else (free_endpoint(),))
        self.session: Any = None
        self.remotes: dict[str, _Remote] = {}
        self.host_of: dict[str, _Remote] = {}  # element slot -> its process
        self.rejected = 0  # replies that were not ours or malformed
        self.rejections: list[str] = []  # the first few, why
        self.lost: list[dict] = []
        self._sequence = 0
        self._scheduler: Any = None
        self._kills = sorted(((t, name) for name, t in options.kill), reverse=True)
        self._token: Any = None
        self._pending: dict[str, _Exchange] = {}  # element slot -> the exchange computing its step now
        self._ahead: dict[str, _Exchange] = {}  # process -> the steps of the next instant, sent ahead
        self._chained: dict[str, _Exchange] = {}  # process -> the steps of the instant after, chained
        self._links_into: dict[tuple[str, str], list[tuple[str, str]]] = {}  # (consumer, input) -> producers
        #: whether the steps of the instant after the next are sent along when they can be (chained)
        self.chain = True
        self._running: list = []
        self._definitions: dict[str, Any] = {}  # element slot -> its definition (remote ones)
        self._compute_us: dict[str, float] = {}  # element slot -> its steps' compute time in its process, mean
        self._periods: list[tuple[Any, int]] = []  # the running elements and their periods
        self._inputs: dict[str, Mapping[str, Any]] = {}
        self._links_of: dict[tuple, tuple | None] = {}  # _chain_links, by its arguments
        self._wake_token = b"wake " + secrets.token_bytes(16)
        self._closing = threading.Event()
        self._cpu0: float | None = None
        self.cpu_s: float | None = None  # the world process's CPU time over the run (all its threads)
        self._required: dict[str, tuple[str, ...]] = {}

    # ---- starting ----
    def start(self, scheduler, overrides: Mapping[str, Mapping[str, Any]] | None = None) -> None:
        """Plan, spawn, hand over: after this every remote element steps in its process.
        ``overrides``: the run's initial-memory overrides (--set), checked to be transferable."""
        self._scheduler = scheduler
        idle = {slot for slot, v in scheduler.elements.items() if v.idle}
        groups = plan_processes(self.agent, idle, self.options.mode)
        unknown = set(self.options.remote) - {g.name for g in groups}
        unknown |= {n for n, _ in self.options.kill} - {g.name for g in groups}
        if unknown:
            raise ProcessError(f"no process {', '.join(sorted(unknown))} in this run (its processes: "
                               f"{', '.join(g.name for g in groups)})")
        for name, _ in self.options.kill:
            if name in self.options.remote:
                raise ProcessError(f"process {name} is remote: it cannot be killed from here")
        for g in groups:
            for slot in g.elements:
                inst = self.agent.element(slot)
                for k in (overrides or {}).get(slot, {}):
                    if not transferable(inst.definition.memory[k]):
                        raise ProcessError(f"{inst.symbol}.{inst.memory_symbols.get(k, k)} is opaque: it cannot be "
                                           "set for a run in separate processes (it stays in its process)")
        for attempt in range(3):
            try:
                self.session = self.zenoh.open(zenoh_config(self.listen, self.options.connect))
                break
            except Exception as exc:  # the free port was taken meanwhile (or no Unix socket): a TCP port, unless given
                if self.options.listen or attempt == 2:
                    raise ProcessError(f"cannot open a Zenoh session listening on {', '.join(self.listen)}: "
                                       f"{exc}") from None
                self.listen = (free_endpoint(),)
        self._token = self.session.liveliness().declare_token(f"{self.key}/world/alive")
        for g in groups:
            r = _Remote(g)
            r.publisher = self.session.declare_publisher(
                f"{self.key}/{g.name}/steps", express=True, congestion_control=self.zenoh.CongestionControl.BLOCK,
                reliability=self.zenoh.Reliability.RELIABLE, priority=self.zenoh.Priority.REAL_TIME)
            # the results through a channel: taken on the main thread, no Python callback (which
            # would wait for the GIL while the world computes)
            r.results = self.session.declare_subscriber(f"{self.key}/{g.name}/results",
                                                        self.zenoh.handlers.FifoChannel(64))
            r.subscribers.append(r.results)
            r.subscribers.append(self.session.liveliness().declare_subscriber(
                f"{self.key}/{g.name}/alive", lambda sample, r=r: self._gone(r, sample)))
            self.remotes[g.name] = r
            for slot in g.elements:
                self.host_of[slot] = r
            if g.name not in self.options.remote:
                self._spawn(r)
        for r in self.remotes.values():
            self._handshake(r)
        for slot in self.host_of:
            scheduler.delegate_steps(slot, self._make_step)
        scheduler.add_before_compute(self._prefetch)
        self._definitions = {slot: self.agent.element(slot).definition for slot in self.host_of}
        for ln in self.agent.links:
            self._links_into.setdefault((ln.consumer, ln.consumer_buffer), []).append((ln.producer, ln.producer_buffer))
        self._running = [v for v in scheduler.elements.values() if not v.idle]
        self._periods = [(v, v.instance.period_us) for v in self._running]
        self._inputs = {v.slot: v.inputs for v in self._running}  # (live read-only views)
        self._required = {v.slot: tuple(k for k, t in v.instance.definition.inputs.items()
                                        if not isinstance(t, OptionalType)) for v in self._running}
        scheduler.add_after_transport(self._send_ahead)
        threading.Thread(target=self._watch, name="easpec-processes-watchdog", daemon=True).start()
        self._cpu0 = time.process_time()
        scheduler.add_run_condition(lambda sched, view: (r := self.host_of.get(view.slot)) is None or r.lost is None)

    def _spawn(self, r: _Remote) -> None:
        assert r.group.name not in self.options.remote
        r.stderr = Path(self._tmp.name) / f"{r.group.name}.stderr"
        cmd = [sys.executable, "-m", "easpec.harness.agent_process", self.options.source, "--name", r.group.name,
               "--key", self.key, "--parent-pid", str(os.getpid())]
        for ep in self.listen:
            cmd += ["--zenoh-connect", _loopback(ep)]
        if self.options.agent:
            cmd += ["--agent", self.options.agent]
        if self.world is not None:
            cmd += ["--world", str(self.world)]
        for lib in self.options.libraries:
            cmd += ["--allow-library", lib]
        with open(r.stderr, "wb") as err:
            r.child = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err,
                                       env=dict(os.environ))

    def _stderr_tail(self, r: _Remote) -> str:
        if r.stderr is None or not r.stderr.exists():
            return ""
        text = r.stderr.read_text(errors="replace").strip()
        return ("; its stderr: " + text[-2000:]) if text else ""

    def _handshake(self, r: _Remote) -> None:
        """INIT -> READY: the process loads the same spec (checked by its fingerprint) and gets
        the initial memory of its elements (the transferable fields, after --set)."""
        sched = self._scheduler
        memory = {slot: {k: v for k, v in sched.elements[slot].memory.items()
                         if transferable(self.agent.element(slot).definition.memory[k])}
                  for slot in r.group.elements}
        body = {"agent": self.agent.name, "elements": r.group.elements, "fingerprint": fingerprint(self.agent),
                "memory": memory, "world_alive": f"{self.key}/world/alive"}
        seq = self._next()
        payload = wire.encode(wire.Message(wire.INIT, seq, r.group.name, body=body))
        if len(payload) > wire.FRAGMENT_BYTES:  # a query goes in one transport message
            raise ProcessError(f"the initial memory of {', '.join(r.group.elements)} takes {len(payload)} bytes: more "
                               f"than the {wire.FRAGMENT_BYTES} one handshake message carries")
        deadline = time.monotonic() + self.options.startup_s
        where = "spawned here" if r.child is not None else "expected from spec-agent"
        while True:
            if r.child is not None and r.child.poll() is not None:
                raise ProcessError(f"process {r.group.name} exited with status {r.child.returncode} before it was "
                                   f"ready{self._stderr_tail(r)}")
            for reply in self._get(r, payload):
                msg = self._decode(reply, seq, r.group.name, (wire.READY, wire.ERROR))
                if msg is None:
                    continue
                if msg.kind == wire.ERROR:
                    raise ProcessError(f"process {r.group.name} refused its elements: {_message(msg.body)}")
                if isinstance(msg.body, dict):
                    r.pid = msg.body.get("pid") if isinstance(msg.body.get("pid"), int) else None
                    r.host = msg.body.get("host") if isinstance(msg.body.get("host"), str) else None
                return
            if time.monotonic() > deadline:
                raise ProcessError(f"process {r.group.name} ({where}) did not join {self.key} on "
                                   f"{', '.join(self.listen)} within {self.options.startup_s:g} s"
                                   f"{self._stderr_tail(r)}")
            time.sleep(0.05)

    def _get(self, r: _Remote, payload: bytes):
        """Every queryable on the process's key answers (a foreign one cannot hide the real one)."""
        return self.session.get(f"{self.key}/{r.group.name}/step", payload=payload, timeout=2.0,
                                target=self.zenoh.QueryTarget.ALL, consolidation=self.zenoh.ConsolidationMode.NONE)

    def _next(self) -> int:
        self._sequence += 1
        return self._sequence

    def _decode(self, reply, seq: int, element: str, kinds: tuple[int, ...]) -> wire.Message | None:
        """A query's reply as our message, or None (counted) if it is not one."""
        sample = reply.ok
        if sample is None:
            self._decode_failed("an error reply")
            return None
        return self._decode_bytes(sample.payload.to_bytes(), seq, element, kinds)

    def _decode_bytes(self, data: bytes, seq: int, element: str, kinds: tuple[int, ...],
                      abandoned: set[int] | None = None) -> wire.Message | None:
        """``data`` as our message answering #``seq``, or None (counted) if it is not one: foreign
        bytes, another kind, element or sequence (a second or a late answer). The answer to a
        request in ``abandoned`` (steps sent ahead, not used) is dropped without counting."""
        try:
            msg = wire.decode(data)
        except wire.WireError as exc:
            self._decode_failed(str(exc))
            return None
        if abandoned and msg.sequence in abandoned and msg.element == element and msg.kind in kinds:
            abandoned.discard(msg.sequence)
            return None
        if msg.kind not in kinds or msg.sequence != seq or msg.element != element:
            self._decode_failed(f"unexpected {wire.KINDS.get(msg.kind)} #{msg.sequence} for {msg.element!r} "
                                f"(waiting for #{seq} of {element!r})")
            return None
        return msg

    # ---- stepping ----
    def _make_step(self, view, slot: str) -> Callable:
        r = self.host_of[view.slot]
        definition = view.instance.definition

        def step(x: Record, m: Record, ctx: StepContext) -> tuple[dict, dict]:
            return self._step(r, view, definition, slot, x, ctx)
        return step

    def _send(self, r: _Remote, steps: list[_Due], time_us: int,
              then: tuple[list[_Due], int, dict] | None = None) -> "_Exchange":
        """One ``steps`` message to ``r``: every step in it, in the scheduler's
        order; the reply is collected when the first of them is needed (:meth:`_Exchange.wait`).
        ``then``: (steps, time, links) of the instant after, chained in the same message (the
        process answers them apart, as sequence + 1): links, element slot -> ((input, producer,
        buffer, fresh), ...), are inputs the process takes from the outputs of the first steps."""
        seq = self._next()
        body: tuple[tuple, ...] = tuple((d.view.slot, d.view.step, d.fn, d.x, d.view.instance.period_us * 1e-6,
                                         d.named, d.now_us, d.times, None) for d in steps)
        follower = None
        merged = False
        if then is not None:
            steps2, time2, links = then
            body += tuple((d.view.slot, d.view.step, d.fn, d.x, d.view.instance.period_us * 1e-6, d.named,
                           d.now_us, d.times, links[d.view.slot]) for d in steps2)
            # the chained steps' results with the first ones when they take the process less than a
            # message would cost (a message fewer each way), else apart, not to delay the first
            compute = self._compute_us
            merged = all(compute.get(d.view.slot, MERGE_BELOW_US) < MERGE_BELOW_US for d in steps2)
            seq2 = seq if merged else self._next()
        payload = wire.encode(wire.Message(wire.STEPS, seq, r.group.name, 1 if merged else 0, time_us, body))
        t0 = time.perf_counter()
        for piece in wire.fragments(payload):  # (the message itself when it fits one)
            r.publisher.put(piece)
        leader = _Exchange(r, seq, {d.view.slot: (d.view.step, d.fn) for d in steps},
                           {d.view.slot: d for d in steps}, t0, time_us)
        if then is not None:
            follower = _Exchange(r, seq2, {d.view.slot: (d.view.step, d.fn) for d in steps2},
                                 {d.view.slot: d for d in steps2}, t0, time2, links, leader)
            if merged:
                leader.merged = follower
            self._chained[r.group.name] = follower
        return leader

    def _due_steps(self, scheduler, views, at_us: int | None) -> dict[str, list[_Due]]:
        """The remote steps among ``views``, by process, as they would be at ``at_us`` (None: now)."""
        due: dict[str, list] = {}
        for view in views:
            r = self.host_of.get(view.slot)
            if r is None or r.lost is not None:
                continue
            functions = view.step_functions
            if len(functions) != 1:  # debug mode: each function on its own, when it is computed
                continue
            due.setdefault(r.group.name, []).append(_Due(
                view, functions[0], scheduler.step_inputs(view.slot, at_us), view.observes_named_values,
                scheduler.time_us if at_us is None else at_us, scheduler.step_times(view.slot)))
        return due

    def _send_ahead(self, scheduler) -> None:
        """After the transport of an instant: the steps of the next instant, sent now, so that the
        processes compute them while the world moves to it (physics, devices). Nothing the world
        does in between changes a buffer, except what the hooks after this one do (faults): at
        that instant the steps are used only if what they were sent is still what they read,
        value for value (:meth:`_prefetch`), else sent again."""
        self._abandon_ahead()
        now = scheduler.time_us
        ticks = []
        for v, period in self._periods:
            t = v.next_tick_us
            ticks.append((v, period, t if t > now else t + period))
        if not ticks:
            return
        t_next = min(t for _, _, t in ticks)
        chained, self._chained = self._chained, {}
        for name, exchange in chained.items():  # the steps of this instant, sent with the last ones
            if exchange.time_us == t_next and exchange.leader is not None and exchange.leader.results is not None:
                self._ahead[name] = exchange
            else:
                exchange.remote.abandoned.add(exchange.sequence)
        host_of, ahead = self.host_of, self._ahead
        due = [v for v, _, t in ticks if t == t_next and (r := host_of.get(v.slot)) is not None
               and r.group.name not in ahead and self._ready_now(v)]
        if not due:
            return
        # and the instant after it: a process's steps whose inputs are all known now or are outputs
        # of its own steps at t_next, which it computes first (two instants for one message sent)
        after = [(v, t if t > t_next else t + period) for v, period, t in ticks]
        t_after = min(t for _, t in after)
        at_next = frozenset(v.slot for v, _, t in ticks if t == t_next)
        for name, steps in self._due_steps(scheduler, due, t_next).items():
            r = self.remotes[name]
            then = None
            if self.chain:
                first = frozenset(d.view.slot for d in steps)
                links: dict[str, tuple] = {}
                second = []
                for v, t in after:
                    if t != t_after or v.slot in first or host_of.get(v.slot) is not r or not self._ready_now(v):
                        continue
                    key = (v.slot, at_next, first, t_after - t_next)  # (the same few, period after period)
                    if key in self._links_of:
                        found = self._links_of[key]
                    else:
                        found = self._links_of[key] = self._chain_links(v.slot, at_next, first, t_after - t_next)
                    if found is not None:
                        second.append(v)
                        links[v.slot] = found
                for steps2 in self._due_steps(scheduler, second, t_after).values():
                    # (a step reading the times of an input it takes from its process's own
                    # outputs is not chained: those times are known only once they are committed)
                    steps2 = [d for d in steps2 if not any(link[0] == e[0] for e in d.times for link in links[d.view.slot])]
                    if steps2:
                        then = (steps2, t_after, links)
            self._ahead[name] = self._send(r, steps, t_next, then)

    def _ready_now(self, v) -> bool:
        inputs = self._inputs[v.slot]
        for k in self._required[v.slot]:
            if inputs[k] is None:
                return False
        return True

    def _chain_links(self, slot: str, stepping: frozenset[str], leading: frozenset[str], gap_us: int) -> tuple | None:
        """How ``slot``'s inputs at the instant after the next come from the steps ``leading`` of
        its own process at the next one: ((input, producer, buffer, within its age limit), ...);
        None when one of them comes from an element ``stepping`` then that is not among them."""
        links = []
        ages = self._definitions[slot].max_age_us
        for k in self._definitions[slot].inputs:
            sources = self._links_into.get((slot, k), ())
            if len(sources) > 1:
                return None
            for producer, buffer in sources:
                if producer in leading:
                    links.append((k, producer, buffer, not (k in ages and gap_us > ages[k])))
                elif producer in stepping:
                    return None
        return tuple(links)

    def _gone(self, r: _Remote, sample) -> None:
        """The liveliness callback: the process's token is gone (it died): wake a wait for it."""
        if sample.kind == self.zenoh.SampleKind.DELETE:
            r.gone = True
            self._wake(r)

    def _wake(self, r: _Remote) -> None:
        """Unblock the world waiting on ``r``'s results channel: a token only this process knows,
        put on that key from its own session."""
        session = self.session
        if session is not None:
            try:
                session.put(f"{self.key}/{r.group.name}/results", self._wake_token)
            except Exception:  # the session is closing: nobody waits any more
                pass

    def _watch(self) -> None:
        """The watchdog thread: a wait longer than the timeout (a hung process) is woken."""
        while not self._closing.wait(0.1):
            now = time.perf_counter()
            for r in list(self.remotes.values()):
                since = r.waiting_since
                if since is not None and now - since > self.options.timeout_s:
                    self._wake(r)

    def _abandon_ahead(self, name: str | None = None, chained: bool = False) -> None:
        """Steps sent ahead that will not be used: their answers are dropped when they come (and
        those of the steps chained after them: the process took their inputs from these)."""
        for n in [name] if name is not None else list(self._ahead):
            exchange = self._ahead.pop(n, None)
            if exchange is not None:
                self._abandon(exchange)
        if chained:
            for n in [name] if name is not None else list(self._chained):
                exchange = self._chained.pop(n, None)
                if exchange is not None:
                    self._abandon(exchange)

    def _abandon(self, exchange: "_Exchange") -> None:
        exchange.remote.abandoned.add(exchange.sequence)
        follower = self._chained.get(exchange.remote.group.name)
        if follower is not None and follower.leader is exchange:
            del self._chained[exchange.remote.group.name]
            follower.remote.abandoned.add(follower.sequence)

    def _prefetch(self, scheduler, views) -> None:
        """Before an instant's steps: one message to every process with an element due now (the
        one sent ahead, if it asked for exactly these steps with exactly these inputs), all sent
        before any reply is awaited, so that the processes compute at once (each element from
        the snapshot at i: the steps of one instant read nothing the others write)."""
        self._pending = {}
        for name, steps in self._due_steps(scheduler, views, None).items():
            exchange = self._ahead.pop(name, None)
            if exchange is None or not exchange.asked(steps):
                if exchange is not None:
                    self._abandon(exchange)
                exchange = self._send(self.remotes[name], steps, scheduler.time_us)
            for d in steps:
                self._pending[d.view.slot] = exchange
        self._abandon_ahead()

    def _step(self, r: _Remote, view, definition, slot: str, x: Record, ctx: StepContext) -> tuple[dict, dict]:
        if r.lost is not None:
            return {}, {}
        exchange = self._pending.pop(view.slot, None)
        if exchange is None or exchange.expected.get(view.slot) != (view.step, slot):
            exchange = self._send(r, [_Due(view, slot, x, ctx.named is not None, ctx.now_us,
                                           self._scheduler.step_times(view.slot))], self._scheduler.time_us)
        results = exchange.wait(self)
        if results is None:
            return {}, {}
        out, mem, fallbacks, named = results[view.slot]
        for site, n in fallbacks.items():
            ctx.fallbacks[site] = ctx.fallbacks.get(site, 0) + n
        if ctx.named is not None and named is not None:
            ctx.named.update(named)
        return out, mem

    def _collect(self, exchange: "_Exchange") -> dict | None:
        """The results of an exchange by element slot, after checking them; None: its process is lost."""
        r = exchange.remote
        found = None
        follower = exchange.merged
        expected = exchange.expected if follower is None else {**exchange.expected, **follower.expected}
        deadline = exchange.t0 + self.options.timeout_s
        t_wait = time.perf_counter()
        r.waiting_since = exchange.t0
        try:
            while found is None:
                if r.gone or time.perf_counter() >= deadline:  # what it sent before it went still counts
                    sample = r.results.try_recv()
                    if sample is None:
                        break
                else:
                    sample = r.results.recv()  # without the GIL; woken on loss or timeout (_wake)
                data = self._whole(r, sample.payload.to_bytes())
                if data is None or data == self._wake_token:
                    continue
                msg = self._decode_bytes(data, exchange.sequence, r.group.name, (wire.RESULTS, wire.ERROR),
                                         r.abandoned)
                if msg is None:
                    continue
                if msg.kind == wire.ERROR or self._valid_results(msg.body, expected):
                    found = msg
                else:
                    self._decode_failed(f"a malformed result for {', '.join(expected)}")
        finally:
            r.waiting_since = None
        arrived = time.perf_counter()
        gone = r.gone
        r.waits.append(arrived - t_wait)
        if found is None:
            steps = ", ".join(f"step {i} of {self.agent.element(s).symbol}" for s, (i, _) in exchange.expected.items())
            self._lose(r, f"no reply to {steps}: " + ("its process is gone" if gone else
                                                      f"none within {self.options.timeout_s:g} s"))
            return None
        if found.kind == wire.ERROR:
            raise RemoteStepError(f"in process {r.group.name}: {_message(found.body)}")
        r.steps += len(found.body)
        r.replies += 1
        r.round_trips.append(arrived - exchange.t0)
        r.computes.append(sum(res[5] for res in found.body) * 1e-6)
        compute = self._compute_us
        for res in found.body:  # (a running mean: whether chained steps' results come with the first)
            compute[res[0]] = 0.9 * compute.get(res[0], res[5]) + 0.1 * res[5]
        if follower is None:
            return {res[0]: res[1:5] for res in found.body}
        ours: dict[str, tuple] = {}
        theirs: dict[str, tuple] = {}
        for res in found.body:
            (ours if res[0] in exchange.expected else theirs)[res[0]] = res[1:5]
        follower.results, follower.done = theirs, True
        return ours

    def _whole(self, r: _Remote, data: bytes) -> bytes | None:
        """A whole message from what ``r``'s results channel gave (None: a fragment, or a broken
        fragmented message, counted)."""
        try:
            return r.reassembly.feed(data)
        except wire.WireError as exc:
            self._decode_failed(str(exc))
            return None

    def _valid_results(self, body: Any, expected: Mapping[str, tuple]) -> bool:
        """One result per element asked for, in order, each naming only that element's own
        buffers and memory fields: a foreign reply cannot write anything else."""
        if type(body) is not tuple or len(body) != len(expected):
            return False
        for res, slot in zip(body, expected):
            if type(res) is not tuple or len(res) != 6 or res[0] != slot \
                    or not _valid_result(res[1:], self._definitions[slot]):
                return False
        return True

    def _decode_failed(self, why: str) -> None:
        self.rejected += 1
        if len(self.rejections) < 10:
            self.rejections.append(why)

    def _lose(self, r: _Remote, reason: str) -> None:
        if r.lost is not None:
            return
        now = self._scheduler.time_us * 1e-6 if self._scheduler is not None else 0.0
        r.lost = {"process": r.group.name, "agent": r.group.agent,
                  "elements": [self.agent.element(s).symbol for s in r.group.elements],
                  "time_s": round(now, 6), "reason": reason}
        if r.child is not None and r.child.poll() is None:
            r.child.kill()  # hung rather than gone: it must not come back half-way
        if r.child is not None:
            try:
                r.child.wait(timeout=5)
            except subprocess.TimeoutExpired:
                pass
            r.lost["exit_status"] = r.child.returncode
        self.lost.append(r.lost)

    def advance(self, t_s: float) -> None:
        """Before the world moves to ``t_s``: the scheduled kills (SIGKILL, the fault test)."""
        while self._kills and self._kills[-1][0] <= t_s + 1e-12:
            _, name = self._kills.pop()
            r = self.remotes[name]
            self._abandon_ahead(name, chained=True)  # killed before it answered
            if r.child is not None and r.child.poll() is None:
                os.kill(r.child.pid, signal.SIGKILL)
                r.child.wait(timeout=10)

    # ---- ending ----
    def finish(self) -> None:
        """FINISH to every process still there: it reports its counts and exits."""
        if self.session is None:
            return
        if self.cpu_s is None and self._cpu0 is not None:
            self.cpu_s = time.process_time() - self._cpu0
        self._abandon_ahead(chained=True)
        for r in self.remotes.values():
            if r.lost is None and r.abandoned:
                time.sleep(0.05)  # the answers to steps sent ahead for an instant that did not come
            while r.results is not None:  # what came after the last exchange (a late or foreign answer)
                sample = r.results.try_recv()
                if sample is None:
                    break
                data = self._whole(r, sample.payload.to_bytes())
                if data is not None and data != self._wake_token:
                    self._decode_bytes(data, -1, r.group.name, (wire.RESULTS, wire.ERROR), r.abandoned)
            if r.lost is not None or r.stats is not None:
                continue
            seq = self._next()
            payload = wire.encode(wire.Message(wire.FINISH, seq, r.group.name))
            for reply in self._get(r, payload):
                msg = self._decode(reply, seq, r.group.name, (wire.STATS,))
                if msg is not None and isinstance(msg.body, dict):
                    r.stats = {k: v for k, v in msg.body.items() if isinstance(v, (int, float, str, type(None)))}

    def close(self) -> None:
        """End what was spawned here (after :meth:`finish`, they are ending already) and the
        session; safe to call more than once."""
        self._closing.set()
        try:
            self.finish()
        except Exception:  # ending anyway: what was spawned is ended below
            pass
        finally:
            for r in self.remotes.values():
                if r.child is not None and r.child.poll() is None:
                    try:
                        r.child.wait(timeout=5)
                    except subprocess.TimeoutExpired:
                        r.child.kill()
                        r.child.wait(timeout=5)
            if self.session is not None:
                for r in self.remotes.values():
                    for sub in r.subscribers:
                        sub.undeclare()
                    r.subscribers = []
                    if r.publisher is not None:
                        r.publisher.undeclare()
                        r.publisher = None
                if self._token is not None:
                    self._token.undeclare()
                    self._token = None
                self.session.close()
                self.session = None
            self._tmp.cleanup()

    def summary(self) -> dict:
        """metrics.json "processes": the processes, the lost ones, the messages rejected, and
        the latency measured over Zenoh (round trip; remote compute; their difference, the
        transport of two messages, halved: the per-message latency)."""
        procs = []
        one_way: list[float] = []
        for r in self.remotes.values():
            transport = [max(0.0, a - b) for a, b in zip(r.round_trips, r.computes)]
            one_way += [t / 2 for t in transport]
            procs.append({"name": r.group.name, "agent": r.group.agent,
                          "elements": [self.agent.element(s).symbol for s in r.group.elements],
                          "spawned": r.group.name not in self.options.remote, "pid": r.pid, "host": r.host,
                          "steps": r.steps, "results_messages": r.replies, "round_trip_ms": _stats(r.round_trips),
                          "compute_ms": _stats(r.computes), "transport_ms": _stats(transport),
                          "wait_ms": _stats(r.waits), "waited_s": round(sum(r.waits), 3),
                          "lost": r.lost, "reported": r.stats})
        return {"mode": self.options.mode, "wire_version": wire.VERSION, "key": self.key,
                "endpoints": list(self.listen), "timeout_s": self.options.timeout_s, "processes": procs,
                "lost": list(self.lost), "rejected_messages": self.rejected, "rejections": list(self.rejections),
                "world_cpu_s": None if self.cpu_s is None else round(self.cpu_s, 3),
                "processes_cpu_s": round(sum(r.stats.get("cpu_s", 0.0) for r in self.remotes.values()
                                             if r.stats and isinstance(r.stats.get("cpu_s"), float)), 3),
                "message_latency_ms": _stats(one_way)}


def _message(body: Any) -> str:
    if isinstance(body, dict) and isinstance(body.get("message"), str):
        return body["message"]
    return "(no message)"


def _valid_result(result: tuple, definition) -> bool:
    """(out, mem, fallbacks, named, compute_us) names only the element's own buffers and memory
    fields, with counts and names of the right kinds."""
    out, mem, fb, named, compute_us = result
    return (type(out) is dict and out.keys() <= definition.outputs.keys()
            and type(mem) is dict and mem.keys() <= definition.memory.keys()
            and type(fb) is dict and all(type(n) is int and n >= 0 for n in fb.values())
            and (named is None or type(named) is dict) and type(compute_us) is int)


class _Due(NamedTuple):
    """A remote element's step to compute: its view, the function or fused step, its inputs
    ``x`` and the times of those it reads times of (Scheduler.step_times) at instant ``now_us``."""

    view: Any
    fn: str
    x: Record
    named: bool
    now_us: int
    times: tuple


def _same_times(a: tuple, b: tuple) -> bool:
    """Whether two records of input times are the same (history values: the very objects)."""
    if len(a) != len(b):
        return False
    for (k, p, o, n, h), (k2, p2, o2, n2, h2) in zip(a, b):
        if k != k2 or p != p2 or o != o2 or n != n2 or len(h) != len(h2):
            return False
        if any(t != t2 or v is not v2 for (t, v), (t2, v2) in zip(h, h2)):
            return False
    return True


class _Exchange:
    """One ``steps`` message in flight and, once awaited, its checked results."""

    __slots__ = ("remote", "sequence", "expected", "inputs", "t0", "time_us", "chained", "leader", "results", "done",
                 "merged")

    def __init__(self, remote: _Remote, sequence: int, expected: dict, inputs: dict, t0: float, time_us: int = 0,
                 chained: dict | None = None, leader: "_Exchange | None" = None) -> None:
        self.remote, self.sequence, self.expected, self.inputs, self.t0 = remote, sequence, expected, inputs, t0
        self.time_us, self.chained, self.leader = time_us, chained or {}, leader
        self.results: dict | None = None
        self.done = False
        self.merged: _Exchange | None = None  # the chained steps answered in this exchange's results

    def asked(self, steps: list[_Due]) -> bool:
        """Whether this exchange asked for exactly ``steps``: the same elements, steps and
        functions, in order, the very same input values and the same times of them."""
        if len(steps) != len(self.expected):
            return False
        for d, (expected_slot, expected) in zip(steps, self.expected.items()):
            if d.view.slot != expected_slot or expected != (d.view.step, d.fn):
                return False
            given = self.inputs[expected_slot]
            if given.now_us != d.now_us or not _same_times(given.times, d.times):
                return False
            sent, x = given.x, d.x
            links = self.chained.get(expected_slot)
            if links:  # what the process took from its own outputs must be what the world delivered
                sent = dict(sent)
                leading = self.leader.results if self.leader is not None else None
                if leading is None:
                    return False
                for k, producer, buffer, fresh in links:
                    out = leading[producer][0] if producer in leading else None
                    if out is None:
                        return False
                    if buffer in out:
                        sent[k] = out[buffer] if fresh else None
            for k, v in x.items():
                if sent[k] is not v:
                    return False
        return True

    def wait(self, cluster: ProcessCluster) -> dict | None:
        if not self.done:
            self.done = True
            self.results = cluster._collect(self)
        return self.results
