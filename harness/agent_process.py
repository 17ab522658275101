"""The process side of a run in separate processes (docs/processes.md): ``spec-agent``, started by
``spec-run --processes`` itself or by hand on another machine, and :class:`ElementHost`, the
elements it runs — their memory, and the steps the world process (harness/processes.py) asks for.
It answers what it is asked and nothing else: a message that is not ours is rejected and
counted, never acted on; a step names code only by one of the element's own functions.
"""
from __future__ import annotations

import argparse
import os
import signal
import socket
import sys
import threading
import time
from pathlib import Path
from typing import Any, Mapping

from easpec.compiler import __version__
from easpec.runtime import wire
from easpec.runtime.agent import (
    AgentDefinition,
    FallbackCounter,
    GivenInputTimes,
    InputTime,
    StepContext,
    spec_location,
)
from easpec.runtime.primitives import freeze
from easpec.runtime.values import Record

from .processes import (
    AUTHENTICATED,
    PROCESS_KEY_ENV,
    ProcessError,
    fingerprint,
    read_secret,
    require_zenoh,
    secure_endpoints,
    transferable,
    zenoh_config,
)

#: how many instants back an element's memory and outputs are kept (a step asked again, a link)
KEPT_INSTANTS = 4


class ElementHost:
    """The elements of one process: their memory, and the steps the world process asks for.
    ``handle(bytes)`` gives the reply's bytes, or None for a message it rejects (counted)."""

    def __init__(self, agent: AgentDefinition, name: str, seal: wire.Seal,
                 native: Mapping[tuple[str, str], Any] | None = None) -> None:
        self.agent = agent
        self.name = name
        #: the C++ steps (spec-agent --target cpp: harness/native.py's, by (element definition,
        #: step method)) computed in place of the generated Python ones; a step whose values the
        #: world records by name is the Python one (the C++ steps name none)
        self.native: Mapping[tuple[str, str], Any] = native or {}
        self.seal = seal  # every message in and out: sealed with this process's key of the run
        self.last_sequence = -1  # the world's last message taken: one with an older number is a replay
        self.memory: dict[str, dict[str, Any]] = {}
        self.pending: dict[str, dict[str, Any]] = {}  # memory for i+1, committed at the next step
        self.instant: dict[str, int] = {}
        self.rejected = 0
        self.rejections: list[str] = []
        self.steps = 0
        self.steps_in_cpp = 0  # of them, computed by the C++ steps (--target cpp)
        self.again = 0  # steps computed again (the world asked for a step it had asked for before)
        self.compute_s = 0.0
        self.finished = False
        self.world_alive: str | None = None
        self._shared: dict[str, frozenset] = {}  # element slot -> its transferable memory fields
        self.computed: dict[str, set[str]] = {}  # element slot -> what was computed at its instant
        self.cpu0 = time.process_time()  # the CPU time of the run counts from the handshake
        self._instances: dict[str, Any] = {}
        #: element slot -> instant -> the memory at its start, and the outputs of its step, for the
        #: last few (a step asked for again starts from that memory; a link reads those outputs)
        self.before: dict[str, dict[int, dict[str, Any]]] = {}
        self.outs: dict[str, dict[int, Mapping[str, Any]]] = {}

    def _reject(self, why: str) -> None:
        self.rejected += 1
        if len(self.rejections) < 10:
            self.rejections.append(why)

    def handle(self, data: bytes, kinds: tuple[int, ...] | None = None) -> bytes | None:
        """``kinds``: the message kinds accepted (on the steps channel, only steps). A message is
        taken only if it is sealed with this process's key and newer than the last one taken (the
        handshake's, repeated until it is answered, may come again)."""
        try:
            msg = wire.decode(self.seal.open(data))
        except wire.WireError as exc:
            self._reject(str(exc))
            return None
        if kinds is not None and msg.kind not in kinds:
            self._reject(f"a {wire.KINDS[msg.kind]} message on the steps channel")
            return None
        if msg.sequence < self.last_sequence or (msg.sequence == self.last_sequence and msg.kind != wire.INIT):
            self._reject(f"a replayed {wire.KINDS[msg.kind]} message (#{msg.sequence}, the last taken #{self.last_sequence})")
            return None
        self.last_sequence = msg.sequence
        try:
            if msg.kind == wire.INIT:
                return self._init(msg)
            if msg.kind == wire.STEPS:
                return self._steps(msg)
            if msg.kind == wire.STEP:
                return self._step(msg)
            if msg.kind == wire.FINISH and msg.element == self.name:
                self.finished = True
                return self._reply(wire.STATS, msg, {"rejected_messages": self.rejected, "steps": self.steps,
                                                     "steps_in_cpp": self.steps_in_cpp,
                                                     "steps_computed_again": self.again,
                                                     "compute_s": round(self.compute_s, 6), "pid": os.getpid(),
                                                     "cpu_s": round(time.process_time() - self.cpu0, 3),
                                                     "first_rejection": self.rejections[0] if self.rejections else None})
            self._reject(f"unexpected {wire.KINDS[msg.kind]} message for {msg.element!r}")
            return None
        except _Rejected as exc:
            self._reject(str(exc))
            return None
        except Exception as exc:  # never crash on what was received; say why
            return self._reply(wire.ERROR, msg, {"message": f"{type(exc).__name__}: {exc}"})

    def _reply(self, kind: int, msg: wire.Message, body: Any) -> bytes:
        return self.seal.seal(wire.encode(wire.Message(kind, msg.sequence, msg.element, msg.instant, msg.time_us,
                                                       body)))

    def _init(self, msg: wire.Message) -> bytes | None:
        body = msg.body
        if msg.element != self.name or not isinstance(body, dict):
            raise _Rejected(f"an init for {msg.element!r}, this is {self.name!r}")
        if body.get("fingerprint") != fingerprint(self.agent) or body.get("agent") != self.agent.name:
            return self._reply(wire.ERROR, msg, {"message": f"this process loaded another spec of agent "
                                                 f"{self.agent.name} (fingerprint {fingerprint(self.agent)}, the world "
                                                 f"runs {body.get('agent')!r} {body.get('fingerprint')!r})"})
        elements, memory = body.get("elements"), body.get("memory")
        if not isinstance(elements, tuple) or not isinstance(memory, dict):
            raise _Rejected("a malformed init")
        initial = self.agent.initial_memory()
        self.memory, self.pending, self.instant, self.before, self.outs = {}, {}, {}, {}, {}
        for slot in elements:
            try:
                inst = self.agent.element(slot) if isinstance(slot, str) else None
            except KeyError:
                inst = None
            if inst is None or inst.is_device:
                return self._reply(wire.ERROR, msg, {"message": f"no virtual element {slot!r} in {self.agent.name}"})
            given = memory.get(slot, {})
            if not isinstance(given, dict) or not set(given) <= set(inst.definition.memory):
                raise _Rejected(f"a malformed memory for {slot}")
            self.memory[slot] = {**initial.get(slot, {}), **given}
            self.instant[slot] = -1
        if isinstance(body.get("world_alive"), str):
            self.world_alive = body["world_alive"]
        self.cpu0 = time.process_time()
        return self._reply(wire.READY, msg, {"pid": os.getpid(), "host": socket.gethostname(),
                                             "elements": tuple(self.memory)})

    def _step(self, msg: wire.Message) -> bytes | None:
        """A ``step`` message: one element's step (its body a record)."""
        body = msg.body
        if not isinstance(body, dict) or set(body) - {"now", "times"} != {"fn", "x", "period", "named"}:
            raise _Rejected(f"a malformed step of {msg.element}")
        result = self._compute(msg, msg.element, msg.instant, body["fn"], body["x"], body["period"], body["named"],
                               body.get("now", msg.time_us), body.get("times", ()))
        if type(result) is bytes:
            return result
        out, mem, fallbacks, named, compute_us = result
        return self._reply(wire.RESULT, msg, {"out": out, "mem": mem, "fallbacks": fallbacks, "named": named,
                                              "compute_us": compute_us})

    def _steps(self, msg: wire.Message) -> bytes | None:
        """A ``steps`` message: steps of this process's elements, each computed from its own
        snapshot with its own memory, in the order given; an input it links is taken from what
        this process computed for that producer's step (named by its number: a step asked for
        before, in this message or an earlier one). One ``results`` reply."""
        body = msg.body
        if msg.element != self.name or type(body) is not tuple or not body:
            raise _Rejected(f"a malformed steps message for {msg.element!r}")
        seen = set()
        for item in body:
            if type(item) is not tuple or len(item) != 9 or type(item[0]) is not str or type(item[1]) is not int \
                    or item[0] in seen or not self._links_ok(item):
                raise _Rejected("a malformed steps message")
            seen.add(item[0])
        results: list[wire.StepReply] = []
        for item in map(wire.StepRequest._make, body):
            slot, instant, fn_name, x, period, named, now_us, times, links = item
            if links:
                fields = dict(x)
                for k, producer, step, buffer, fresh in map(wire.LinkedInput._make, links):
                    out = self.outs.get(producer, {}).get(step)
                    if out is None:
                        return self._reply(wire.ERROR, msg, {"message": f"step {instant} of {slot} reads the outputs "
                                                             f"of step {step} of {producer}, which it did not compute "
                                                             f"(its last: {self.instant.get(producer)})"})
                    if buffer in out:  # (else none: the world does not use a step computed so)
                        fields[k] = freeze(out[buffer]) if fresh else None
                x = Record.of(fields)
            result = self._compute(msg, slot, instant, fn_name, x, period, named, now_us, times)
            if type(result) is bytes:
                return result
            results.append(wire.StepReply(slot, *result))
        return self._reply(wire.RESULTS, msg, tuple(results))

    def _links_ok(self, item: tuple) -> bool:
        """A step's links name inputs of the element and outputs of this process's own elements."""
        links = item[8]
        if type(links) is not tuple or item[0] not in self.memory:
            return False
        if not links:
            return True
        inputs = self._instance(item[0]).definition.inputs
        for link in links:
            if type(link) is not tuple or len(link) != 5 or link[0] not in inputs or link[1] not in self.memory \
                    or type(link[2]) is not int or type(link[4]) is not bool \
                    or link[3] not in self._instance(link[1]).definition.outputs:
                return False
        return True

    def _instance(self, slot: str):
        inst = self._instances.get(slot)
        if inst is None:
            inst = self._instances[slot] = self.agent.element(slot)
        return inst

    def _memory_at(self, slot: str, instant: int, fn_name: str) -> None:
        """The element's memory for its step ``instant``: a new instant's (what the last step
        wrote applied; one of each instant kept, for a step asked again), an earlier one's kept
        (asked again after its inputs changed: the later ones forgotten), or the same instant's
        again (the step sent ahead was not used: it replaces the last one)."""
        current = self.instant[slot]
        if instant > current:
            memory = dict(self.memory[slot])  # (a new dict)
            memory.update(self.pending.pop(slot, {}))
            self.memory[slot] = memory
            kept = self.before.setdefault(slot, {})
            kept[instant] = memory
            for j in [j for j in kept if j < instant - KEPT_INSTANTS]:
                del kept[j]
            self.instant[slot] = instant
            self.computed[slot] = set()
        elif instant < current:
            kept = self.before.get(slot, {})
            if instant not in kept:
                raise _Rejected(f"step {instant} of {slot} after step {current}")
            for j in [j for j in kept if j > instant]:
                del kept[j]
            outs = self.outs.get(slot, {})
            for j in [j for j in outs if j >= instant]:
                del outs[j]
            self.memory[slot] = kept[instant]
            self.pending.pop(slot, None)
            self.again += 1
            self.instant[slot] = instant
            self.computed[slot] = set()
        elif fn_name in self.computed.setdefault(slot, set()):
            self.pending.pop(slot, None)
            self.again += 1
            self.computed[slot] = set()

    def _keep(self, slot: str, instant: int, out: dict, mem: dict) -> None:
        """What a step wrote: its memory for the element's next instant, its outputs for the steps
        that link them (the last few instants')."""
        self.pending.setdefault(slot, {}).update(mem)
        outs = self.outs.setdefault(slot, {})
        outs[instant] = {**outs[instant], **out} if instant in outs else out
        for j in [j for j in outs if j < instant - KEPT_INSTANTS]:
            del outs[j]

    def _compute(self, msg: wire.Message, slot: str, instant: int, fn_name: Any, x: Any, period: Any,
                 named: Any, now_us: Any = 0, times: Any = ()) -> tuple | bytes:
        """One element's step with its own memory: (out, mem, fallbacks, named, compute_us), or
        an error reply's bytes; :class:`_Rejected` for a step that is not one of its own. The
        step's time ``now_us`` and ``times`` of its inputs (GivenInputTimes) are the world's."""
        if slot not in self.memory:
            raise _Rejected(f"a step of {slot!r}, which this process does not run")
        inst = self._instance(slot)
        d = inst.definition
        # only the element's own transition functions and fused steps: nothing received names code
        if not (fn_name in d.functions or fn_name in d.fused_steps.values()) or not isinstance(x, Record) \
                or x.keys() != d.inputs.keys() or type(period) is not float or type(named) is not bool \
                or type(now_us) is not int or not _times_ok(times, d.inputs):
            raise _Rejected(f"a step of {slot} with an unknown function or wrong inputs")
        self._memory_at(slot, instant, fn_name)
        self.computed[slot].add(fn_name)
        ctx = StepContext(period, FallbackCounter(), {} if named else None, now_us,
                          GivenInputTimes(times) if times else None)
        step = None if named else self.native.get((d.__name__, fn_name))
        t0 = time.perf_counter()
        try:
            out, mem = (step or getattr(d, fn_name))(x, Record(self.memory[slot]), ctx)
        except Exception as exc:
            where = spec_location(exc) or self.agent.source
            fn = d.functions[fn_name].symbol if fn_name in d.functions else "the step"
            return self._reply(wire.ERROR, msg, {"message": f"{where}: in {fn} of {inst.symbol} at step "
                                                 f"{instant}: {type(exc).__name__}: {exc}"})
        dt = time.perf_counter() - t0
        self.compute_s += dt
        self.steps += 1
        self.steps_in_cpp += step is not None
        self._keep(slot, instant, out, mem)
        shared = self._shared.get(slot)
        if shared is None:
            shared = self._shared[slot] = frozenset(k for k, t in d.memory.items() if transferable(t))
        return (dict(out), {k: v for k, v in mem.items() if k in shared}, dict(ctx.fallbacks), ctx.named,
                int(dt * 1e6))


class _Rejected(Exception):
    pass


def _process_key(args: argparse.Namespace) -> bytes:
    """This process's key of the run: from the environment (spawned by spec-run), or derived from
    the run's secret (started by hand with --run-secret-file)."""
    given = os.environ.get(PROCESS_KEY_ENV)
    if args.run_secret_file is None and given:
        return bytes.fromhex(given)
    if args.run_secret_file is None:
        raise ValueError(f"no key of the run: a process started by hand needs --run-secret-file (the file spec-run "
                         f"--run-secret-file wrote); one spawned by spec-run gets {PROCESS_KEY_ENV}")
    return wire.process_key(read_secret(Path(args.run_secret_file)), args.name)


def _endpoints(args: argparse.Namespace) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """--zenoh-listen and --zenoh-connect as the process uses them: tcp/ taken as tls/ unless
    --insecure-transport, a Unix socket as it is (the world's private one: its folder is its
    owner's only); a TLS link needs --zenoh-config (its certificates)."""
    private = ("unixsock-stream",)
    listen = secure_endpoints(args.listen, args.insecure_transport, private)
    connect = secure_endpoints(args.connect, args.insecure_transport, private)
    if not listen and not connect:
        raise ProcessError("give the world process's endpoint: --zenoh-connect ENDPOINT (or --zenoh-listen)")
    tls = [ep for ep in listen + connect if ep.partition("/")[0] in AUTHENTICATED]
    if tls and args.zenoh_config is None:
        raise ProcessError(f"{', '.join(tls)}: a TLS link needs this process's certificates: --zenoh-config FILE "
                           f"(docs/processes.md, 'Running agents on other machines'), or --insecure-transport "
                           f"for plain tcp/")
    return listen, connect


def _times_ok(times: Any, inputs: Mapping[str, Any]) -> bool:
    """Input times as Scheduler.step_times gives them: InputTime fields, in order, each."""
    if type(times) is not tuple:
        return False
    for e in times:
        if type(e) is not tuple or len(e) != len(InputTime._fields):
            return False
        t = InputTime(*e)
        if t.slot not in inputs or type(t.produced_us) is not int or type(t.origin_us) is not int \
                or type(t.new) is not bool or type(t.history) is not tuple:
            return False
        if not all(type(h) is tuple and len(h) == 2 and type(h[0]) is int for h in t.history):
            return False
    return True


def _die_with_parent(parent: int | None) -> None:
    """A spawned process ends when the world process does: PR_SET_PDEATHSIG on Linux, and a
    watch of the parent's pid everywhere."""
    if parent is None:
        return
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(3)
            time.sleep(0.5)
    threading.Thread(target=watch, daemon=True).start()


AGENT_DESCRIPTION = """\
Run elements of an agent for a world process (spec-run --processes), over Zenoh. spec-run
starts these processes itself; start one by hand, e.g. on another machine, for a process
spec-run was told is remote (--remote-process NAME):

  machine A:  spec-run spec/ -b pb_eol_eih --processes receptors --zenoh-config world.json5 \\
                --zenoh-key easpec/lab --remote-process a_1-r_1_2 --run-secret-file run.secret
  machine B:  spec-agent spec/ --name a_1-r_1_2 --zenoh-key easpec/lab --zenoh-connect tls/192.168.1.5:7447 \\
                --zenoh-config agent.json5 --run-secret-file run.secret

The link is TLS with mutual authentication (tcp/ is taken as tls/; plain TCP only with
--insecure-transport): world.json5 and agent.json5 give each end its certificate, signed by an
authority of yours (docs/processes.md: how to make them with openssl, what to copy to B). Every
message is sealed with a key of the run (HMAC-SHA256): spec-run writes a fresh secret into
--run-secret-file (readable by its owner only) unless the file holds one; copy it to machine B.
A process spawned by spec-run gets its own key in its environment (EASPEC_PROCESS_KEY), and the
run's certificate for it in --zenoh-config.

PATH is the same spec (or generated module) the world process runs: it is checked by a
fingerprint of the agent's structure. The process exits when the run ends, and when the world
process is gone.
"""


def main(argv: list[str] | None = None) -> int:
    """``spec-agent``: the process side of a run in separate processes."""
    p = argparse.ArgumentParser(prog="spec-agent", description=AGENT_DESCRIPTION,
                                formatter_class=argparse.RawDescriptionHelpFormatter, allow_abbrev=False)
    p.add_argument("path", metavar="PATH", help="the spec file or folder, or the generated module, of the run")
    p.add_argument("--version", action="version", version=f"spec-agent {__version__}")
    p.add_argument("--agent", help="agent when the spec defines several")
    p.add_argument("--name", required=True, help="the process's name in the run (spec-run --processes prints them)")
    p.add_argument("--zenoh-key", "--key", required=True, dest="key", metavar="PREFIX",
                   help="the run's key-expression prefix (spec-run --zenoh-key)")
    p.add_argument("--zenoh-connect", action="append", default=[], metavar="ENDPOINT", dest="connect",
                   help="Zenoh endpoint of the world process, e.g. tcp/192.168.1.5:7447 (repeatable)")
    p.add_argument("--zenoh-listen", action="append", default=[], metavar="ENDPOINT", dest="listen",
                   help="Zenoh endpoint to listen on instead (the world process connects)")
    p.add_argument("--world", metavar="FILE", help="the world file whose [kinematics] models the elements load "
                   "(default: world.toml in the spec's folder; needed for a module given by name)")
    p.add_argument("--allow-library", action="append", default=[], metavar="MODULE")
    p.add_argument("--run-secret-file", metavar="FILE",
                   help="the run's secret (spec-run --run-secret-file), for a process started by hand; a process "
                        "spawned by spec-run gets its key in EASPEC_PROCESS_KEY")
    p.add_argument("--zenoh-config", metavar="FILE",
                   help="a Zenoh configuration file (JSON5) with the TLS certificates of this process "
                        "(transport.link.tls: root_ca_certificate, connect_certificate, connect_private_key, "
                        "enable_mtls; docs/processes.md); a process spawned by spec-run gets the run's")
    p.add_argument("--insecure-transport", action="store_true",
                   help="let tcp/ endpoints stay plain TCP (no authentication, nothing hidden; else tcp/ is "
                        "taken as tls/)")
    p.add_argument("--target", choices=("python", "cpp"), default="python",
                   help="cpp: compute the steps the C++ target covers in C++ (built from the spec, cached by "
                        "content: docs/native.md), as spec-run --target cpp does; the spec must be a .spec file or "
                        "folder (default: python)")
    p.add_argument("--parent-pid", type=int, help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    if args.parent_pid is not None and hasattr(os, "SCHED_BATCH"):
        # spawned beside the world process: waking it for a step must not preempt the world
        # (which goes on with its physics meanwhile); it runs on a free core, or once the world
        # waits. Before any thread starts (Zenoh's own), so that every thread of it inherits this.
        try:
            os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0))
        except OSError:
            pass
    _die_with_parent(args.parent_pid)
    from easpec.runtime.ops import kinematics
    from easpec.runtime.world.description import WorldError, load_world

    from .loader import NoWorldError, SpecError, allow_libraries, load_agent_module, require_world
    from .native import NativeUnavailable, native_for_run

    allow_libraries(args.allow_library)
    try:
        world_file = require_world(args.path, args.world, prog="spec-agent")
    except NoWorldError as exc:
        print(exc, file=sys.stderr)
        return 2
    try:
        world = load_world(world_file)
        for name, k in world.kinematics.items():  # what the spec's load_kinematic_model loads
            kinematics.register_kinematic_model(name, world.mjcf, k.root, k.joints, k.frame)
        module = load_agent_module(args.path, args.agent, prog="spec-agent")
        native = native_for_run(args.path).steps if args.target == "cpp" else None
    except NativeUnavailable as exc:
        print(f"spec-agent: error: {exc}", file=sys.stderr)
        return 1
    except SpecError as exc:
        sys.stderr.write(exc.report)
        return 1
    except (ImportError, WorldError, ValueError) as exc:
        print(f"spec-agent: error: {exc}", file=sys.stderr)
        return 1
    try:
        listen, connect = _endpoints(args)
    except ProcessError as exc:
        print(f"spec-agent: error: {exc}", file=sys.stderr)
        return 2
    if args.insecure_transport and not args.parent_pid:
        plain = [ep for ep in listen + connect if ep.partition("/")[0] not in AUTHENTICATED + ("unixsock-stream",)]
        if plain:
            print(f"spec-agent: warning: --insecure-transport: {', '.join(plain)} authenticate no one and hide "
                  f"nothing (the messages are still sealed)", file=sys.stderr)
    try:
        zenoh = require_zenoh()
        session = zenoh.open(zenoh_config(listen, connect, args.zenoh_config))
    except Exception as exc:
        print(f"spec-agent: error: cannot open a Zenoh session ({exc})", file=sys.stderr)
        return 1
    try:
        seal = wire.Seal(_process_key(args))
    except (OSError, ValueError) as exc:
        print(f"spec-agent: error: {exc}", file=sys.stderr)
        return 1
    host = ElementHost(module.AGENT, args.name, seal, native)
    prefix = f"{args.key}/{args.name}"
    lock = threading.Lock()  # Zenoh may call back from more than one thread
    done = threading.Event()
    results = session.declare_publisher(f"{prefix}/results", express=True,
                                        congestion_control=zenoh.CongestionControl.BLOCK,
                                        reliability=zenoh.Reliability.RELIABLE, priority=zenoh.Priority.REAL_TIME)

    def on_query(query) -> None:  # the handshake, the end, and anything asked by hand
        payload = query.payload
        with lock:
            reply = host.handle(payload.to_bytes() if payload is not None else b"")
        if reply is not None:
            query.reply(f"{prefix}/step", reply)
        if host.world_alive is not None and not watcher:
            # the world process's liveliness token: once it is gone, so is this process (declared
            # here, in the callback's own Python thread, not Zenoh's)
            watcher.append(session.liveliness().declare_subscriber(host.world_alive, _exit_on_delete))
        if host.finished:
            done.set()
            session.put(f"{prefix}/steps", b"")  # wakes the loop below, which then ends

    token = session.liveliness().declare_token(f"{prefix}/alive")  # the world notices at once when it goes
    # the lock step's hot path, on this thread: a channel (no Python callback, no thread hop)
    steps = session.declare_subscriber(f"{prefix}/steps", zenoh.handlers.FifoChannel(64))
    watcher: list = []
    queryable = session.declare_queryable(f"{prefix}/step", on_query)
    reassembly = wire.Reassembly()

    def publish(reply: bytes) -> None:
        for piece in wire.fragments(reply):  # (the reply itself when it fits one)
            results.put(piece)
    try:
        while not done.is_set():
            sample = steps.recv()  # blocks without the GIL
            if done.is_set():
                break
            with lock:
                try:
                    data = reassembly.feed(sample.payload.to_bytes())
                except wire.WireError as exc:
                    host._reject(str(exc))  # a fragment breaking the message being joined
                    continue
                if data is None:  # a fragment of a message not yet whole
                    continue
                reply = host.handle(data, (wire.STEPS,))
            if reply is not None:
                publish(reply)
    except KeyboardInterrupt:
        pass
    finally:
        queryable.undeclare()
        for w in watcher:
            w.undeclare()
        steps.undeclare()
        results.undeclare()
        token.undeclare()
        session.close()
    return 0


def _exit_on_delete(sample) -> None:
    if str(sample.kind).endswith("DELETE"):
        os._exit(4)


if __name__ == "__main__":
    sys.exit(main())
