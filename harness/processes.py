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
(:meth:`Scheduler.delegate_steps`). A step is sent as soon as the inputs it reads at its instant
are known — nothing reaches them before then, or they are outputs of its own process's steps
already asked for, which the process takes from what it computed — so that the processes
compute while the world moves its physics and devices (two instants ahead, in the paper's
agent); a step is used only if the step, its time and the input values it reads are exactly
those sent (a fault hook may change an input in between: then it is sent again, and the
process computes it again from the memory it had then).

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
from operator import itemgetter
from pathlib import Path
from typing import Any, Callable, Mapping, NamedTuple

from easpec.runtime import wire
from easpec.runtime.agent import AgentDefinition, InputTime, Link, StepContext
from easpec.runtime.value_types import (
    OpaqueType,
    OptionalType,
    RecordType,
    RuntimeType,
    TrajectoryType,
)
from easpec.runtime.values import Record

from .extras import MissingExtra, install_hint

MODES = ("agents", "receptors", "elements")
#: how many steps of each remote element may be asked for ahead of their instants
AHEAD_STEPS = 2


class ProcessError(RuntimeError):
    """A process could not be started, did not join, or speaks another spec or format."""


class ZenohMissing(ProcessError, MissingExtra):
    """eclipse-zenoh is not installed."""


def require_zenoh():
    try:
        import zenoh
    except ImportError as exc:
        raise ZenohMissing(f"agents in separate processes need eclipse-zenoh: {install_hint('processes')} "
                           f"({exc})") from None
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
    #: the file of the run's secret (hex; written fresh when it does not exist): for processes
    #: started by hand, which read it with spec-agent --run-secret-file; None: a fresh secret in memory
    secret_file: str | None = None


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


def read_secret(path: Path) -> bytes:
    """A run's secret from its file (hex)."""
    try:
        secret = bytes.fromhex(path.read_text(encoding="ascii").strip())
    except (UnicodeDecodeError, ValueError):
        raise ValueError(f"{path} does not hold a run's secret (hex)") from None
    if len(secret) < 16:
        raise ValueError(f"{path}: a run's secret has at least 16 bytes")
    return secret


#: the environment variable that gives a spawned process its key of the run (hex)
PROCESS_KEY_ENV = "EASPEC_PROCESS_KEY"


def load_or_make_secret(path: Path) -> bytes:
    """The run's secret from ``path``, or a fresh one written there (readable by its owner only)
    when the file does not exist: the operator copies it to the machines of the run."""
    if path.exists():
        return read_secret(path)
    secret = secrets.token_bytes(32)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(secret.hex() + "\n")
    return secret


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
    seal: wire.Seal  # every message to and from it: sealed with its own key of the run
    publisher: Any = None  # PREFIX/NAME/steps, express: each message goes out at once
    subscribers: list = field(default_factory=list)  # its results, and its liveliness
    results: Any = None  # the subscriber (a channel) of PREFIX/NAME/results
    gone: bool = False  # its liveliness token was dropped: it died
    waiting_since: float | None = None  # when the world began to wait for it (the watchdog's)
    inflight: dict = field(default_factory=dict)  # sequence -> the exchange awaiting its answer
    views: list = field(default_factory=list)  # its running elements, in the scheduler's order
    used_ahead: int = 0  # steps computed from a message sent ahead of their instant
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
        #: element slot -> the exchange computing its step now, and whether it was sent ahead
        self._pending: dict[str, tuple[_Exchange, bool]] = {}
        #: remote element slot -> its steps sent ahead, in order: (instant, step number, exchange)
        self._planned: dict[str, list[_Planned]] = {}
        self._plans: dict[tuple, tuple] = {}  # (element, running functions) -> _input_plan
        #: (element, j) -> the tick of a producer of another process or of the world before which
        #: its j-th next step cannot be sent (the step is not looked at again before then)
        self._known_after: dict[tuple[str, int], int] = {}
        self._running: list = []
        self._definitions: dict[str, Any] = {}  # element slot -> its definition (remote ones)
        self._periods: list[tuple[Any, int]] = []  # the running elements and their periods
        self._inputs: dict[str, Mapping[str, Any]] = {}
        self._next_tick: dict[str, int] = {}  # running element slot -> its next tick (after this instant)
        self._period_of: dict[str, int] = {}
        self._view_of: dict[str, Any] = {}
        self._wake_token = b"wake " + secrets.token_bytes(16)
        self._closing = threading.Event()
        self._cpu0: float | None = None
        self.cpu_s: float | None = None  # the world process's CPU time over the run (all its threads)
        self._plan: Any = None  # the run's plan (the scheduler's): what each step reads, from which producer

    # ---- starting ----
    def start(self, scheduler, overrides: Mapping[str, Mapping[str, Any]] | None = None) -> None:
        """Plan, spawn, hand over: after this every remote element steps in its process.
        ``overrides``: the run's initial-memory overrides (--set), checked to be transferable."""
        self._scheduler = scheduler
        idle = {slot for slot, v in scheduler.elements.items() if v.idle}
        groups = plan_processes(self.agent, idle, self.options.mode)
        self._check(groups, overrides or {})
        self._secret = self._run_secret()
        self._open_session()
        for g in groups:
            self._connect(g)
        for r in self.remotes.values():
            self._handshake(r)
        for slot in self.host_of:
            scheduler.delegate_steps(slot, self._make_step)
        scheduler.add_before_compute(self._prefetch)
        self._take_plan(scheduler)
        scheduler.add_after_transport(self._send_ahead)
        threading.Thread(target=self._watch, name="easpec-processes-watchdog", daemon=True).start()
        self._cpu0 = time.process_time()
        scheduler.add_run_condition(lambda sched, view: (r := self.host_of.get(view.slot)) is None or r.lost is None)

    def _check(self, groups: list[ProcessGroup], overrides: Mapping[str, Mapping[str, Any]]) -> None:
        """The processes named by --remote-process and --kill-process are this run's, none is both,
        and no memory field --set overrides in a process is opaque."""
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
                for k in overrides.get(slot, {}):
                    if not transferable(inst.definition.memory[k]):
                        raise ProcessError(f"{inst.symbol}.{inst.memory_symbols.get(k, k)} is opaque: it cannot be "
                                           "set for a run in separate processes (it stays in its process)")

    def _run_secret(self) -> bytes:
        """The run's secret: each process's key is derived from it. In a file when a process is
        started by hand (it must get the secret there), else fresh and in memory only."""
        if self.options.secret_file is not None:
            try:
                return load_or_make_secret(Path(self.options.secret_file))
            except (OSError, ValueError) as exc:
                raise ProcessError(f"--run-secret-file {self.options.secret_file}: {exc}") from None
        if self.options.remote:
            raise ProcessError(f"process {', '.join(self.options.remote)} is started by hand: it needs the run's "
                               f"secret; give --run-secret-file FILE here and to its spec-agent")
        return secrets.token_bytes(32)

    def _open_session(self) -> None:
        """The world's Zenoh session, listening where the processes join it, and its liveliness."""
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

    def _connect(self, g: ProcessGroup) -> None:
        """A process's channels (steps out, results and liveliness in), and the process spawned
        unless it is started by hand."""
        r = _Remote(g, wire.Seal(wire.process_key(self._secret, g.name)))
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

    def _take_plan(self, scheduler) -> None:
        """What the send-ahead reads of the run's plan: the running elements, their periods and
        order, the remote ones by process."""
        self._definitions = {slot: self.agent.element(slot).definition for slot in self.host_of}
        self._plan = scheduler.plan
        self._running = [scheduler.elements[e.slot] for e in self._plan.running]
        self._periods = [(scheduler.elements[e.slot], e.clock.period_us) for e in self._plan.running]
        self._period_of = {v.slot: p for v, p in self._periods}
        self._view_of = {v.slot: v for v in self._running}
        self._order_of = {v.slot: i for i, v in enumerate(self._running)}
        self._planned = {slot: [] for slot in self.host_of}
        for v in self._running:
            if v.slot in self.host_of:
                self.host_of[v.slot].views.append(v)
        self._inputs = {v.slot: v.inputs for v in self._running}  # (live read-only views)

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
        env = {**os.environ, PROCESS_KEY_ENV: wire.process_key(self._secret, r.group.name).hex()}
        with open(r.stderr, "wb") as err:  # (its key in its environment: only its own user can read that)
            r.child = subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err, env=env)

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
        payload = r.seal.seal(wire.encode(wire.Message(wire.INIT, seq, r.group.name, body=body)))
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
                msg = self._decode(reply, seq, r, (wire.READY, wire.ERROR))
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

    def _decode(self, reply, seq: int, r: _Remote, kinds: tuple[int, ...]) -> wire.Message | None:
        """A query's reply as our message answering #``seq``, or None (counted) if it is not one:
        an error reply, foreign bytes, another kind, element or sequence (a second or a late answer)."""
        sample = reply.ok
        if sample is None:
            self._decode_failed("an error reply")
            return None
        element = r.group.name
        try:
            msg = wire.decode(r.seal.open(sample.payload.to_bytes()))
        except wire.WireError as exc:
            self._decode_failed(str(exc))
            return None
        if msg.kind not in kinds or msg.sequence != seq or msg.element != element:
            self._decode_failed(f"unexpected {wire.KINDS.get(msg.kind)} #{msg.sequence} for {msg.element!r} "
                                f"(waiting for #{seq} of {element!r})")
            return None
        return msg

    # ---- stepping ----
    def _make_step(self, view, slot: str) -> Callable:
        r = self.host_of[view.slot]

        def step(x: Record, m: Record, ctx: StepContext) -> tuple[dict, dict]:
            return self._step(r, view, slot, x, ctx)
        return step

    def _send(self, r: _Remote, steps: list[_Due], links: Mapping[str, tuple] | None = None,
              sources: Mapping[str, Mapping[tuple, "_Exchange | None"]] | None = None) -> "_Exchange":
        """One ``steps`` message to ``r``: ``steps`` in the order given (by instant, then the
        scheduler's order). ``links``: element slot -> its :class:`~easpec.runtime.wire.LinkedInput` s,
        the inputs the process takes from what it computed for a step of its own asked for before; ``sources``: element slot -> (producer, step) -> the
        exchange that asked for that step (None: this one). Only the inputs a step reads are sent
        (the others as none). The reply is taken when needed (:meth:`_collect`)."""
        seq = self._next()
        links = links or {}
        body = []
        for d in steps:
            linked = links.get(d.view.slot, ())
            taken = {link.input for link in linked}
            x = d.x
            sent = Record.of({k: x[k] if k in d.reads and k not in taken else None for k in x})
            body.append(wire.StepRequest(d.view.slot, d.step, d.fn, sent, d.view.instance.period_us * 1e-6, d.named,
                                         d.now_us, d.times, linked))
        payload = r.seal.seal(wire.encode(wire.Message(wire.STEPS, seq, r.group.name, 0, steps[0].now_us,
                                                       tuple(body))))
        t0 = time.perf_counter()
        for piece in wire.fragments(payload):  # (the message itself when it fits one)
            r.publisher.put(piece)
        exchange = _Exchange(r, seq, {d.view.slot: d for d in steps}, t0, links)
        for slot, found in (sources or {}).items():
            exchange.sources[slot] = {p: exchange if ex is None else ex for p, ex in found.items()}
        r.inflight[seq] = exchange
        return exchange

    def _send_ahead(self, scheduler) -> None:
        """After the transport of an instant: the remote elements' next steps (up to
        ``AHEAD_STEPS`` of each), every one sent as soon as each input it reads then is known —
        nothing reaches it before that instant — or is the output of a step of its own process
        already asked for (the process takes it from what it computed: it computes the steps in
        the order they come). So the processes compute while the world moves on: once a
        device's reading at i is in, the virtual effector reading it gets its step at i+2 and the
        control subsystem reading that one its step at i+3, its step at i+1 still computing, one
        message for the two. Nothing the world does in between changes a buffer
        except the hooks after this one (faults): at its instant a step is used only if what it
        was sent is still what it reads, value for value (:meth:`_step`), else sent again (and
        the process computes it again from the memory it had then)."""
        now = scheduler.time_us
        nxt = self._next_tick
        for v, period in self._periods:
            t = v.next_tick_us
            nxt[v.slot] = t if t > now else t + period
        planned, known_after = self._planned, self._known_after
        for r in self.remotes.values():
            if r.lost is not None:
                continue
            candidates = []
            for v in r.views:
                n = len(planned[v.slot])
                if n < AHEAD_STEPS and len(v.step_functions) == 1 and self._ready_now(v):
                    period = self._period_of[v.slot]
                    for j in range(n, AHEAD_STEPS):
                        if known_after.get((v.slot, j), now) <= now:
                            candidates.append(_Candidate(nxt[v.slot] + j * period, self._order_of[v.slot], j, v))
            if not candidates:
                continue
            candidates.sort(key=itemgetter(0, 1))  # (by instant, then the scheduler's order)
            batch: list[_Due] = []
            links: dict[str, tuple] = {}
            sources: dict[str, dict] = {}
            in_batch: set[tuple[str, int]] = set()
            blocked: set[str] = set()
            for at, _, j, v in candidates:
                if v.slot in blocked:
                    continue
                found = self._ahead_step(scheduler, v, at, j, r, in_batch)
                if found is None:
                    blocked.add(v.slot)  # (and its later steps: they need this one's memory)
                    continue
                d, links[v.slot], sources[v.slot] = found
                batch.append(d)
                in_batch.add((v.slot, d.step))
                blocked.add(v.slot)  # (one step of an element per message: its next goes in the next one)
            # one message for the steps that come together; a step due much later (a receptor's, a
            # camera period ahead) in one of its own, not to hold back the answer to the first
            groups: list[list[_Due]] = []
            for d in batch:
                if groups and d.now_us - groups[-1][0].now_us <= self._period_of[batch[0].view.slot]:
                    groups[-1].append(d)
                else:
                    groups.append([d])
            sent: dict[tuple[str, int], _Exchange] = {}
            for group in groups:
                given = {g.view.slot: {p: sent.get(p) if ex is None else ex for p, ex in sources[g.view.slot].items()}
                         for g in group}  # (None: in the message being sent)
                exchange = self._send(r, group, {g.view.slot: links[g.view.slot] for g in group}, given)
                for g in group:
                    planned[g.view.slot].append(_Planned(g.now_us, g.step, exchange))
                    sent[(g.view.slot, g.step)] = exchange

    def _ahead_step(self, scheduler, v, at: int, j: int, r: _Remote,
                    in_batch: set[tuple[str, int]]) -> tuple[_Due, tuple, dict] | None:
        """Element ``v``'s step at ``at`` (its ``j``-th from now) if every input it reads then is
        known now, with its links (see :meth:`_send`); None if one is not: its producer steps
        before then and is not of ``r``, or that step is not asked for yet."""
        times = scheduler.step_times(v.slot)
        if times and j:  # (the times of its inputs at a later step are not those it has now)
            return None
        nxt, planned = self._next_tick, self._planned
        links = []
        sources: dict[tuple, Any] = {}
        reads, inputs = self._input_plan(v, r)
        for k, link, linkable, age in inputs:  # (an _InputSource each)
            producer, buffer = link.producer, link.producer_buffer
            t = nxt.get(producer)
            if t is None or t >= at:  # nothing reaches it before then (an idle producer never steps)
                continue
            if not linkable:  # (known once that producer has stepped: not looked at again before)
                self._known_after[(v.slot, j)] = t
                return None
            writes = self._view_of[producer].step_plan.outputs
            if (times and any(e.slot == k for e in times)) or buffer not in writes:
                return None
            seen = self._plan.producer_tick(link, t, at)  # its last tick before then
            assert seen is not None  # (t < at)
            step = self._view_of[producer].step + seen.ahead
            if (producer, step) in in_batch:
                sources[(producer, step)] = None
            else:
                for p in planned[producer]:
                    if p.step == step:
                        sources[(producer, step)] = p.exchange
                        break
                else:
                    return None
            links.append(wire.LinkedInput(k, producer, step, buffer, age is None or at - seen.time_us <= age))
        d = _Due(v, v.step_functions[0], scheduler.step_inputs(v.slot, at), v.observes_named_values, at, times,
                 v.step + j, reads)
        return d, tuple(links), sources

    def _input_plan(self, v, r: _Remote) -> tuple[tuple[str, ...], tuple]:
        """The inputs ``v``'s step reads (the plan's), and for each link into them: (input, the
        link, whether it can be taken in ``r`` from the producer's outputs (its only source, of
        ``r``), the input's age limit or None)."""
        key = (v.slot, v.running_functions)
        found = self._plans.get(key)
        if found is None:
            reads = v.step_plan.reads
            ages = self._definitions[v.slot].max_age_us
            plan = []
            for k in reads:
                into = self._plan.links_into.get((v.slot, k), ())
                for link in into:
                    plan.append(_InputSource(k, link, len(into) == 1 and self.host_of.get(link.producer) is r,
                                             ages.get(k)))
            found = self._plans[key] = (reads, tuple(plan))
        return found

    def _ready_now(self, v) -> bool:
        inputs = self._inputs[v.slot]
        for k in self._plan.plan.element(v.slot).required:
            if inputs[k] is None:
                return False
        return True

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

    def _drop_ahead(self, name: str | None = None) -> None:
        """Steps sent ahead that will not be used (of process ``name``, or all): forgotten; their
        answers are kept, unread, if they come while an answer is awaited."""
        for slot, plan in self._planned.items():
            if name is None or self.host_of[slot].group.name == name:
                plan.clear()

    def _prefetch(self, scheduler, views) -> None:
        """Before an instant's steps: each remote step due now that was sent ahead is taken from
        its exchange (checked when it is computed, :meth:`_step`); the others go now, one message
        to every process, all sent before any reply is awaited, so that the processes compute at
        once (each element from the snapshot at i: the steps of one instant read nothing the
        others write). Steps sent ahead for an instant that has come and that did not run (a
        fault held it back) are dropped, with the element's later ones (computed after them)."""
        pending: dict[str, tuple[_Exchange, bool]] = {}
        self._pending = pending
        now = scheduler.time_us
        planned = self._planned
        fresh: dict[str, list[_Due]] = {}
        for view in views:
            r = self.host_of.get(view.slot)
            if r is None or r.lost is not None:
                continue
            plan = planned[view.slot]
            if plan and plan[0].now_us == now:
                pending[view.slot] = (plan.pop(0).exchange, True)
                continue
            plan.clear()
            functions = view.step_functions
            if len(functions) == 1:  # (debug mode: each function on its own, when it is computed)
                fresh.setdefault(r.group.name, []).append(_Due(
                    view, functions[0], scheduler.step_inputs(view.slot), view.observes_named_values, now,
                    scheduler.step_times(view.slot), view.step, view.step_plan.reads))
        for name, steps in fresh.items():
            exchange = self._send(self.remotes[name], steps)
            for d in steps:
                pending[d.view.slot] = (exchange, False)
        for plan in planned.values():
            if plan and plan[0].now_us <= now:
                plan.clear()

    def _step(self, r: _Remote, view, slot: str, x: Record, ctx: StepContext) -> tuple[dict, dict]:
        """A remote step: its answer, from the exchange that asked for it — sent ahead, if that
        asked for exactly this step with exactly these inputs (else it is sent again now, and the
        element's later steps sent ahead are dropped: they were computed after it)."""
        if r.lost is not None:
            return {}, {}
        exchange, ahead = self._pending.pop(view.slot, (None, False))
        d = _Due(view, slot, x, ctx.named is not None, ctx.now_us, self._scheduler.step_times(view.slot), view.step,
                 view.step_plan.reads)
        if exchange is not None and ahead:
            if exchange.matches(d):
                r.used_ahead += 1
            else:
                exchange = None
                self._planned[view.slot].clear()
        if exchange is None or exchange.due[view.slot].fn != slot:
            exchange = self._send(r, [d])
        results = exchange.wait(self)
        if results is None:
            return {}, {}
        if exchange.error is not None:
            raise RemoteStepError(f"in process {r.group.name}: {exchange.error}")
        reply = results[view.slot]
        out, mem, fallbacks, named = reply.outputs, reply.memory, reply.fallbacks, reply.named
        r.steps += 1
        for site, n in fallbacks.items():
            ctx.fallbacks[site] = ctx.fallbacks.get(site, 0) + n
        if ctx.named is not None and named is not None:
            ctx.named.update(named)
        return out, mem

    def _collect(self, exchange: "_Exchange") -> dict | None:
        """The results of an exchange by element slot, after checking them (an error: the
        exchange's ``error``); None: its process is lost. The answers to other exchanges in flight
        that come first (asked for later instants) are kept on them."""
        r = exchange.remote
        deadline = exchange.t0 + self.options.timeout_s
        t_wait = time.perf_counter()
        r.waiting_since = exchange.t0
        blocked = False
        try:
            while exchange.sequence in r.inflight:
                if r.gone or time.perf_counter() >= deadline:  # what it sent before it went still counts
                    sample = r.results.try_recv()
                    if sample is None:
                        break
                else:
                    sample = r.results.try_recv()
                    if sample is None:
                        blocked = True
                        sample = r.results.recv()  # without the GIL; woken on loss or timeout (_wake)
                data = self._whole(r, sample.payload.to_bytes())
                if data is None or data == self._wake_token:
                    continue
                self._take(r, data)
        finally:
            r.waiting_since = None
        arrived = time.perf_counter()
        gone = r.gone
        r.waits.append(arrived - t_wait)
        if not exchange.done:
            r.inflight.pop(exchange.sequence, None)
            steps = ", ".join(f"step {d.view.step} of {d.view.symbol}" for d in exchange.due.values())
            self._lose(r, f"no reply to {steps}: " + ("its process is gone" if gone else
                                                      f"none within {self.options.timeout_s:g} s"))
            return None
        if blocked:  # (an answer that was there already says nothing of the transport)
            r.round_trips.append(arrived - exchange.t0)
            r.computes.append(exchange.compute_s)
        return exchange.results

    def _take(self, r: _Remote, data: bytes) -> None:
        """An answer on ``r``'s results channel: the results (or error) of the exchange in flight
        it answers, checked; anything else (not sealed with ``r``'s key: foreign, altered, of
        another run or process) is rejected and counted."""
        try:
            msg = wire.decode(r.seal.open(data))
        except wire.WireError as exc:
            self._decode_failed(str(exc))
            return
        exchange = r.inflight.get(msg.sequence) if msg.element == r.group.name else None
        if exchange is None or msg.kind not in (wire.RESULTS, wire.ERROR):
            self._decode_failed(f"unexpected {wire.KINDS.get(msg.kind)} #{msg.sequence} for {msg.element!r}")
            return
        if msg.kind == wire.ERROR:
            exchange.error = _message(msg.body)
            exchange.results = {}
        elif self._valid_results(msg.body, exchange.due):
            replies = [wire.StepReply(*res) for res in msg.body]
            exchange.results = {reply.element: reply for reply in replies}
            exchange.compute_s = sum(reply.compute_us for reply in replies) * 1e-6
            r.replies += 1
        else:
            self._decode_failed(f"a malformed result for {', '.join(exchange.due)}")
            return
        exchange.done = True
        del r.inflight[msg.sequence]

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
            self._drop_ahead(name)  # killed before it answered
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
        self._drop_ahead()
        for r in self.remotes.values():
            if r.lost is None and r.inflight:
                time.sleep(0.05)  # the answers to steps sent ahead for instants that did not come
            while r.results is not None:  # what came after the last exchange (a late or foreign answer)
                sample = r.results.try_recv()
                if sample is None:
                    break
                data = self._whole(r, sample.payload.to_bytes())
                if data is not None and data != self._wake_token:
                    self._take(r, data)
            if r.lost is not None or r.stats is not None:
                continue
            seq = self._next()
            payload = r.seal.seal(wire.encode(wire.Message(wire.FINISH, seq, r.group.name)))
            for reply in self._get(r, payload):
                msg = self._decode(reply, seq, r, (wire.STATS,))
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
                          "steps": r.steps, "results_messages": r.replies, "steps_sent_ahead": r.used_ahead,
                          "round_trip_ms": _stats(r.round_trips),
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


class _InputSource(NamedTuple):
    """A link into an input a remote step reads: whether the process can take the value from
    the producer's outputs it computed (the link is the input's only one, from a producer of the
    same process), and the input's age limit (None: none)."""

    input: str
    link: Link
    linkable: bool
    age_limit_us: int | None


class _Candidate(NamedTuple):
    """A remote element's step that may be sent ahead: its instant, the scheduler's order of the
    element, how many of its steps come before it from now, the element."""

    at_us: int
    order: int
    ahead: int
    view: Any


class _Planned(NamedTuple):
    """A step sent ahead: its instant, its step number, the exchange that asked for it."""

    now_us: int
    step: int
    exchange: "_Exchange"


class _Due(NamedTuple):
    """A remote element's step to compute: its view, the function or fused step, its inputs
    ``x`` and the times of those it reads times of (Scheduler.step_times) at instant ``now_us``."""

    view: Any
    fn: str
    x: Record
    named: bool
    now_us: int
    times: tuple
    step: int  # its step number
    reads: tuple[str, ...]  # the inputs its functions read


def _same_times(a: tuple[InputTime, ...], b: tuple[InputTime, ...]) -> bool:
    """Whether two records of input times are the same (history values: the very objects)."""
    if len(a) != len(b):
        return False
    for t, u in zip(a, b):
        if t.slot != u.slot or t.produced_us != u.produced_us or t.origin_us != u.origin_us or t.new != u.new \
                or len(t.history) != len(u.history):
            return False
        if any(o != o2 or v is not v2 for (o, v), (o2, v2) in zip(t.history, u.history)):
            return False
    return True


class _Exchange:
    """One ``steps`` message in flight and, once answered, its checked results (or the error a
    transition function raised, the world's to raise if it uses the step)."""

    __slots__ = ("remote", "sequence", "due", "t0", "links", "sources", "results", "error", "compute_s", "done")

    def __init__(self, remote: _Remote, sequence: int, due: dict, t0: float, links: Mapping[str, tuple]) -> None:
        self.remote, self.sequence, self.due, self.t0, self.links = remote, sequence, due, t0, links
        self.sources: dict[str, dict[tuple[str, int], _Exchange]] = {}  # element -> (producer, step) -> exchange
        self.results: dict | None = None
        self.error: str | None = None
        self.compute_s = 0.0
        self.done = False

    def matches(self, d: _Due) -> bool:
        """Whether this exchange asked for step ``d`` as it is due now: the same step, function
        and time, the same times of the inputs, and the very same input values — those the
        process took from its own outputs being the ones the world delivered from them."""
        sent = self.due.get(d.view.slot)
        if sent is None or sent.step != d.step or sent.fn != d.fn or sent.now_us != d.now_us \
                or sent.named != d.named or not _same_times(sent.times, d.times):
            return False
        given = sent.x
        taken = {}
        for ln in self.links.get(d.view.slot, ()):
            source = self.sources[d.view.slot][(ln.producer, ln.step)]
            if source.results is None or ln.producer not in source.results:
                return False
            out = source.results[ln.producer].outputs
            if ln.output not in out:
                return False
            taken[ln.input] = out[ln.output] if ln.fresh else None
        x = d.x
        for k in d.reads:  # (what it does not read changes nothing it computes)
            if (taken[k] if k in taken else given[k]) is not x[k]:
                return False
        return True

    def wait(self, cluster: ProcessCluster) -> dict | None:
        if not self.done and self.sequence in self.remote.inflight:
            cluster._collect(self)
        return self.results if self.done else None
