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
over 32 kB in fragments), and a query (``PREFIX/PROCESS/step``) for the handshake and the end.
The world process listens on an endpoint, every process connects to it; multicast scouting is off.
By default a Unix socket in the run's private folder (0700); any TCP link is TLS with mutual
authentication (tcp/ is taken as tls/; plain only with --insecure-transport), on credentials made
for the run (:class:`RunCredentials`: a CA, a certificate for the world and for each spawned
process, removed once they have joined) with access control by their names
(:func:`access_control`: each process to its own keys), or on the user's own Zenoh configuration
(--zenoh-config: their certificates, for processes started by hand on other machines). A process whose liveliness token goes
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
import shutil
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
    listen: tuple[str, ...] = ()  # default: the run's private Unix socket (remote processes: tls/127.0.0.1, a free port)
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
    #: a Zenoh configuration file of the user's (their TLS certificates, for a run across machines),
    #: the base of the world's configuration and of every spawned process's; None: TLS credentials
    #: made for the run whenever a link is TCP
    zenoh_config: str | None = None
    #: let tcp/ endpoints stay plain TCP (no authentication, nothing hidden): said in a warning
    insecure: bool = False
    #: the target of the steps the spawned processes compute ("cpp": spec-agent --target cpp)
    target: str = "python"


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
    """Whether values of ``rtype`` can cross processes: everything but the opaque values the wire
    format does not carry (a kinematic model; a segmentation, the vision library's, crosses)."""
    if isinstance(rtype, OpaqueType):
        return rtype.path in wire.CARRIED_OPAQUE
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


def zenoh_config(listen: tuple[str, ...] | list[str] = (), connect: tuple[str, ...] | list[str] = (),
                 base: str | Path | None = None, tls: Mapping[str, Any] | None = None,
                 access: Mapping[str, Any] | None = None):
    """A peer-mode Zenoh configuration on explicit endpoints: no router, no multicast scouting,
    and the low-latency transport (no batching pipeline and its thread between a put and the
    socket: measured here, 40 % less CPU per exchange), which needs QoS off and carries no message
    over 64 KiB: larger ones go as :func:`wire.fragments`. A peer configured otherwise still
    connects (the transport then falls back to Zenoh's usual one). ``base``: a Zenoh configuration
    file (--zenoh-config: the user's TLS certificates, or the one the run made for a spawned
    process) these settings go over; ``tls``: ``transport/link/tls`` settings (the run's
    credentials, :meth:`RunCredentials.tls`); ``access``: an ``access_control`` section
    (:func:`access_control`)."""
    zenoh = require_zenoh()
    config = zenoh.Config.from_file(str(base)) if base is not None else zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("transport/unicast/lowlatency", "true")
    config.insert_json5("transport/unicast/qos/enabled", "false")
    config.insert_json5("listen/endpoints", json.dumps(list(listen)))
    config.insert_json5("connect/endpoints", json.dumps(list(connect)))
    for k, v in (tls or {}).items():
        config.insert_json5(f"transport/link/tls/{k}", json.dumps(v))
    if access is not None:
        config.insert_json5("access_control", json.dumps(access))
    return config


#: the link protocols that authenticate both ends (Zenoh's TLS, with mutual authentication):
#: the only ones a run uses without --insecure-transport, but for the run's private Unix socket
AUTHENTICATED = ("tls",)


def secure_endpoints(endpoints: tuple[str, ...] | list[str], insecure: bool = False,
                     private: tuple[str, ...] = ()) -> tuple[str, ...]:
    """``endpoints`` as the run uses them: ``tcp/`` taken as ``tls/`` (Zenoh's TLS over the same
    TCP port), ``tls/`` as it is; any other link (udp, ws, a Unix socket not in ``private``)
    refused, unless ``insecure``: then every endpoint stays as given."""
    out = []
    for ep in endpoints:
        proto, sep, address = ep.partition("/")
        if not sep or not address:
            raise ProcessError(f"{ep!r} is not a Zenoh endpoint: PROTOCOL/ADDRESS, e.g. tls/192.168.1.5:7447")
        if insecure or proto in AUTHENTICATED or proto in private:
            out.append(ep)
        elif proto == "tcp":
            out.append(f"tls/{address}")
        else:
            raise ProcessError(f"{ep}: a {proto} link authenticates no one; give a tls/ (or tcp/, taken as tls/) "
                               f"endpoint, or --insecure-transport to use it anyway")
    return tuple(out)


def _endpoint_host(endpoint: str) -> str | None:
    """The host of ``PROTO/HOST:PORT`` (IPv6 without its brackets), None for a Unix socket."""
    proto, _, address = endpoint.partition("/")
    if proto.startswith("unix"):
        return None
    address = address.split("#", 1)[0].split("?", 1)[0]
    host = address.rpartition(":")[0] if ":" in address else address
    return host[1:-1] if host.startswith("[") and host.endswith("]") else host or None


#: how long the certificates made for a run are valid: from 5 minutes before it starts (clocks
#: apart) to this after; only joining needs them, a link made then outlives them
CREDENTIALS_LIFETIME_S = 3600.0
#: the common name of the world process's certificate made for a run (a process's is its name)
WORLD_NAME = "easpec-world"


class RunCredentials:
    """TLS credentials made for one run (docs/processes.md): a certificate authority whose private
    key never leaves memory (it signs the run's certificates, then is dropped), and a certificate
    and private key for the world process (common name :data:`WORLD_NAME`, for TLS server and
    client, its names the hosts it listens on and loopback) and for each process it spawns (its
    name, client only: a process cannot pose as the world), short-lived, in ``folder`` (made
    owner-only, 0700; every file 0600), with a Zenoh configuration file per process that points at
    its own (spawned processes get it with ``spec-agent --zenoh-config``). :meth:`remove` deletes
    it all."""

    def __init__(self, folder: Path, processes: list[str] | tuple[str, ...], hosts: list[str] | tuple[str, ...] = (),
                 lifetime_s: float = CREDENTIALS_LIFETIME_S) -> None:
        try:
            import datetime
            import ipaddress

            from cryptography import x509
            from cryptography.hazmat.primitives import hashes, serialization
            from cryptography.hazmat.primitives.asymmetric import ec
            from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID
        except ImportError as exc:
            raise CryptographyMissing(f"TLS between the processes needs the cryptography package, to make the run's "
                                      f"certificates: {install_hint('processes')} ({exc})") from None
        self.folder = Path(folder)
        self.folder.mkdir(mode=0o700)
        os.chmod(self.folder, 0o700)  # (whatever the umask)
        now = datetime.datetime.now(datetime.timezone.utc)
        self.not_after = now + datetime.timedelta(seconds=lifetime_s)

        def name(cn: str):
            return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])

        def usage(ca: bool):
            return x509.KeyUsage(digital_signature=not ca, content_commitment=False, key_encipherment=False,
                                 data_encipherment=False, key_agreement=False, key_cert_sign=ca, crl_sign=ca,
                                 encipher_only=False, decipher_only=False)

        def certificate(subject, key, issuer, signer, ca: bool = False, server: bool = False, sans=()):
            b = (x509.CertificateBuilder().subject_name(subject).issuer_name(issuer).public_key(key.public_key())
                 .serial_number(x509.random_serial_number())
                 .not_valid_before(now - datetime.timedelta(minutes=5)).not_valid_after(self.not_after)
                 .add_extension(x509.BasicConstraints(ca=ca, path_length=0 if ca else None), critical=True)
                 .add_extension(usage(ca), critical=True)
                 .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False))
            if not ca:
                b = b.add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.CLIENT_AUTH] + (
                    [ExtendedKeyUsageOID.SERVER_AUTH] if server else [])), critical=False)
                b = b.add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(signer.public_key()),
                                    critical=False)
            if sans:
                b = b.add_extension(x509.SubjectAlternativeName(list(sans)), critical=False)
            return b.sign(signer, hashes.SHA256())

        def write(stem: str, data: bytes) -> str:
            path = self.folder / stem
            fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            return str(path)

        def pair(stem: str, cn: str, server: bool = False, sans=()) -> tuple[str, str]:
            key = ec.generate_private_key(ec.SECP256R1())
            cert = certificate(name(cn), key, ca_cert.subject, ca_key, server=server, sans=sans)
            return (write(f"{stem}.key", key.private_bytes(serialization.Encoding.PEM,
                                                           serialization.PrivateFormat.PKCS8,
                                                           serialization.NoEncryption())),
                    write(f"{stem}.pem", cert.public_bytes(serialization.Encoding.PEM)))

        ca_key = ec.generate_private_key(ec.SECP256R1())
        ca_name = name(f"easpec run {secrets.token_hex(4)}")
        ca_cert = certificate(ca_name, ca_key, ca_name, ca_key, ca=True)
        self.ca = write("ca.pem", ca_cert.public_bytes(serialization.Encoding.PEM))
        names: list[x509.GeneralName] = []
        for host in ("127.0.0.1", "::1", "localhost", *hosts):
            entry: x509.GeneralName
            try:
                entry = x509.IPAddress(ipaddress.ip_address(host))
            except ValueError:
                entry = x509.DNSName(host)
            if entry not in names:
                names.append(entry)
        self.world = pair("world", WORLD_NAME, server=True, sans=names)
        self.configs: dict[str, str] = {}
        for process in processes:
            key, cert = pair(process, process)
            self.configs[process] = write(f"{process}.json5", json.dumps({"transport": {"link": {"tls": {
                "root_ca_certificate": self.ca, "enable_mtls": True,
                "connect_private_key": key, "connect_certificate": cert}}}}, indent=2).encode())
        # (ca_key, never written, goes with this frame: no certificate of this run can be made any more)

    def tls(self) -> dict[str, Any]:
        """The world process's ``transport/link/tls`` settings: mutual authentication, its own
        certificate on both sides of a link."""
        key, cert = self.world
        return {"root_ca_certificate": self.ca, "enable_mtls": True, "listen_private_key": key,
                "listen_certificate": cert, "connect_private_key": key, "connect_certificate": cert}

    def remove(self) -> None:
        shutil.rmtree(self.folder, ignore_errors=True)


@dataclass(frozen=True)
class _UserConfig:
    """A Zenoh configuration file of the user's (--zenoh-config), and what the run reads of it:
    its endpoints (taken when none is given on the command line), its TLS settings, and whether it
    has an access control of its own."""

    path: Path
    listen: tuple[str, ...]
    connect: tuple[str, ...]
    tls: Mapping[str, Any]
    access_control: bool

    @classmethod
    def read(cls, zenoh, path: str) -> "_UserConfig":
        where = Path(path).expanduser().resolve()
        try:
            config = zenoh.Config.from_file(str(where))
        except Exception as exc:
            raise ProcessError(f"--zenoh-config {path}: {exc}") from None

        def value(key: str) -> Any:
            try:
                return json.loads(config.get_json(key))
            except Exception:  # (not set)
                return None

        def endpoints(key: str) -> tuple[str, ...]:
            v = value(key)
            return tuple(v) if isinstance(v, list) and all(isinstance(e, str) for e in v) else ()
        tls = {k: value(f"transport/link/tls/{k}") for k in ("root_ca_certificate", "enable_mtls",
                                                               "listen_certificate", "connect_certificate")}
        return cls(where, endpoints("listen/endpoints"), endpoints("connect/endpoints"),
                   {k: v for k, v in tls.items() if v is not None}, value("access_control/enabled") is True)


class CryptographyMissing(ProcessError, MissingExtra):
    """The cryptography package (the run's TLS certificates) is not installed."""


def access_control(key: str, processes: list[str] | tuple[str, ...]) -> dict:
    """The world process's Zenoh ``access_control`` for a run whose processes hold certificates
    with their names as common names (:class:`RunCredentials`): everything denied but, for each
    process, its own channels under the run's key prefix — from it: its results, its replies,
    its subscription to its steps, its queryable, its liveliness token and its watch of the
    world's; to it: its steps, the queries for it, the world's subscription to its results and
    liveliness, and the world's token. A process cannot speak on, nor hear, another's keys, nor
    any key outside the run's."""
    rules, subjects, policies = [], [], []
    world_alive = f"{key}/world/alive"
    for i, name in enumerate(processes):
        own = f"{key}/{name}"
        allowed = [
            ("ingress", ["put"], [f"{own}/results"]),
            ("ingress", ["reply", "declare_queryable"], [f"{own}/step"]),
            ("ingress", ["declare_subscriber"], [f"{own}/steps"]),
            ("ingress", ["liveliness_token"], [f"{own}/alive"]),
            ("ingress", ["declare_liveliness_subscriber"], [world_alive]),
            ("egress", ["put"], [f"{own}/steps"]),
            ("egress", ["query"], [f"{own}/step"]),
            ("egress", ["declare_subscriber"], [f"{own}/results"]),
            ("egress", ["declare_liveliness_subscriber"], [f"{own}/alive"]),
            ("egress", ["liveliness_token"], [world_alive]),
        ]
        ids = []
        for j, (flow, messages, keys) in enumerate(allowed):
            ids.append(f"p{i}r{j}")
            rules.append({"id": ids[-1], "permission": "allow", "flows": [flow], "messages": messages,
                          "key_exprs": keys})
        subjects.append({"id": f"p{i}", "cert_common_names": [name]})
        policies.append({"id": f"p{i}", "rules": ids, "subjects": [f"p{i}"]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects,
            "policies": policies}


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
        # the links: TLS with mutual authentication for anything but the run's private Unix socket
        # (tcp/ is taken as tls/), unless --insecure-transport; the user's Zenoh configuration
        # (--zenoh-config: their certificates) or credentials made for the run (start)
        self._user = _UserConfig.read(self.zenoh, options.zenoh_config) if options.zenoh_config else None
        listen = secure_endpoints(options.listen or (self._user.listen if self._user else ()), options.insecure)
        self.connect = secure_endpoints(options.connect or (self._user.connect if self._user else ()),
                                        options.insecure)
        self._tmp = tempfile.TemporaryDirectory(prefix="easpec-processes-")
        # by default a Unix socket: every process is spawned here (one started by hand, remote,
        # needs an endpoint it can reach: TLS, given with --zenoh-listen or a free loopback port)
        local = None if options.remote else local_endpoint(self._tmp.name)
        self._private = (local,) if local and not listen else ()  # its folder is the owner's only (0700)
        self.listen = listen or self._private or (self._free_endpoint(),)
        self.credentials: RunCredentials | None = None  # made in start, when a link is TLS
        self._access: dict | None = None  # the access control of the world's session (with credentials)
        self._access_note: str | None = None
        try:
            self._check_transport()
        except ProcessError:
            self._tmp.cleanup()
            raise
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

    def _free_endpoint(self) -> str:
        return secure_endpoints((free_endpoint(),), self.options.insecure)[0]

    def _tls_links(self) -> list[str]:
        return [ep for ep in self.listen + self.connect if ep.partition("/")[0] in AUTHENTICATED]

    def _check_transport(self) -> None:
        """TLS links need certificates: the user's (--zenoh-config, which must give them), or made
        for the run, which only processes spawned here can be given: one started by hand needs the
        user's."""
        if not self._tls_links():
            return
        if self._user is not None:
            if not self._user.tls.get("root_ca_certificate"):
                raise ProcessError(f"--zenoh-config {self._user.path}: no transport.link.tls.root_ca_certificate: the "
                                   f"run's links ({', '.join(self._tls_links())}) are TLS and need the certificates "
                                   f"of your configuration (docs/processes.md, 'Running agents on other machines'); "
                                   f"or --insecure-transport for plain tcp/")
            return
        if self.options.remote:
            raise ProcessError(f"process {', '.join(self.options.remote)} is started by hand: its TLS link to the run "
                               f"needs certificates of yours, which it holds too: give --zenoh-config FILE here and to "
                               f"its spec-agent (docs/processes.md, 'Running agents on other machines'), or "
                               f"--insecure-transport for plain tcp/")

    def _make_credentials(self, groups: list[ProcessGroup]) -> None:
        """The run's TLS credentials, when a link is TLS and the user gave none: a certificate
        for the world and for each process spawned here, in the run's private folder; and access
        control by their common names."""
        if not self._tls_links() or self._user is not None:
            return
        hosts = [h for h in map(_endpoint_host, self.listen) if h and h not in ("0.0.0.0", "::")]
        names = [g.name for g in groups]
        self.credentials = RunCredentials(Path(self._tmp.name) / "tls", names, hosts)
        self._access = access_control(self.key, names)

    def _zenoh_config(self):
        """The world's Zenoh configuration: on the user's, or with the run's credentials and
        access control (left out, and said, if this eclipse-zenoh refuses it)."""
        base = self._user.path if self._user is not None else None
        tls = self.credentials.tls() if self.credentials is not None else None
        if self._access is not None:
            try:
                return zenoh_config(self.listen, self.connect, base, tls, self._access)
            except Exception as exc:  # an eclipse-zenoh without these access-control messages
                self._access = None
                self._access_note = (f"no access control: this eclipse-zenoh refuses the run's ({exc}); TLS with "
                                     f"mutual authentication and the seals remain")
        return zenoh_config(self.listen, self.connect, base, tls)

    # ---- starting ----
    def start(self, scheduler, overrides: Mapping[str, Mapping[str, Any]] | None = None) -> None:
        """Plan, spawn, hand over: after this every remote element steps in its process.
        ``overrides``: the run's initial-memory overrides (--set), checked to be transferable."""
        self._scheduler = scheduler
        idle = {slot for slot, v in scheduler.elements.items() if v.idle}
        groups = plan_processes(self.agent, idle, self.options.mode)
        self._check(groups, overrides or {})
        self._groups = groups
        self._secret = self._run_secret()
        self._make_credentials(groups)
        self._open_session()
        for g in groups:
            self._connect(g)
        for r in self.remotes.values():
            self._handshake(r)
        if self.credentials is not None:  # every process has joined: its keys are of no more use
            self.credentials.remove()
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
                self.session = self.zenoh.open(self._zenoh_config())
                break
            except Exception as exc:  # the free port was taken meanwhile (or no Unix socket): a TCP port, unless given
                if self.options.listen or (self._user is not None and self._user.listen) or attempt == 2:
                    raise ProcessError(f"cannot open a Zenoh session listening on {', '.join(self.listen)}: "
                                       f"{exc}") from None
                self._private = ()
                self.listen = (self._free_endpoint(),)
                if self.credentials is None:  # (from the private socket to a TLS port)
                    self._make_credentials(self._groups)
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
        # its Zenoh configuration: the run's credentials for it (its own certificate), or the user's
        config = self.credentials.configs.get(r.group.name) if self.credentials is not None else \
            self._user.path if self._user is not None else None
        if config is not None:
            cmd += ["--zenoh-config", str(config)]
        if self.options.insecure:
            cmd += ["--insecure-transport"]
        if self.options.target != "python":
            cmd += ["--target", self.options.target]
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

    def transport(self) -> dict:
        """metrics.json "processes.transport": how the links are protected. ``tls``: every link
        but the private socket is TLS; ``mutual_authentication``: both ends of each show a
        certificate of the run's authority (or, with --zenoh-config, whether its enable_mtls is
        on); ``credentials``: made for the run (removed once every process joined) or the user's
        file; ``access_control``: each process limited to its own keys under the run's prefix;
        ``plain``: the endpoints that authenticate no one (--insecure-transport)."""
        links = self.listen + self.connect
        plain = [ep for ep in links if ep.partition("/")[0] not in AUTHENTICATED and ep not in self._private]
        tls = bool(self._tls_links())
        mutual: bool | None = None
        credentials: str | None = None
        access: str | None = None
        if self.credentials is not None:
            mutual, credentials = True, "made for this run (a CA, a certificate for the world and for each process)"
            access = "per process: its own keys under the run's prefix, by its certificate's name" \
                if self._access is not None else self._access_note
        elif self._user is not None:
            mutual, credentials = (bool(self._user.tls.get("enable_mtls")) if tls else None), \
                f"--zenoh-config {self._user.path}"
            access = f"the access_control of {self._user.path}" if self._user.access_control else None
        return {"protocols": sorted({ep.partition("/")[0] for ep in links}), "tls": tls and not plain,
                "mutual_authentication": mutual, "credentials": credentials, "access_control": access,
                "private_socket": list(self._private), "plain": plain, "insecure_transport": self.options.insecure}

    def transport_warnings(self, transport: Mapping[str, Any] | None = None) -> list[str]:
        """What leaves the run's links less protected than by default (metrics.json
        "processes.warnings", and spec-run's console)."""
        t = self.transport() if transport is None else transport
        found = []
        if t["plain"]:
            found.append(f"--insecure-transport: {', '.join(t['plain'])} authenticate no one and hide nothing: whoever "
                         f"reaches them can read every buffer of the run and join its key space (a forged or replayed "
                         f"message is still dropped: the seals); use tls/ endpoints")
        elif self.options.insecure:
            found.append("--insecure-transport changes nothing in this run: no link is plain")
        if t["tls"] and t["mutual_authentication"] is False:
            found.append(f"{t['credentials']}: TLS without mutual authentication (enable_mtls is off): any peer that "
                         f"trusts the world's certificate can join the run's key space")
        return found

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
        link = self.transport()
        return {"mode": self.options.mode, "wire_version": wire.VERSION, "key": self.key,
                "endpoints": list(self.listen), "connect": list(self.connect), "transport": link,
                "warnings": self.transport_warnings(link), "timeout_s": self.options.timeout_s, "processes": procs,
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
