"""Agents in separate OS processes (docs/processes.md): the wire format round-trips every buffer
type exactly and rejects anything else; a run split over processes gives the single process's
trace bit for bit; a killed process is noticed, named, and the arm holds; malformed and foreign
messages are counted, never acted on, never crash a process."""
from __future__ import annotations

import json
import math
import os
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import PAPER_WORLD, ROOT
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from easpec.generated import a_1
from easpec.harness.agent_process import ElementHost
from easpec.harness.processes import fingerprint, plan_processes, transferable
from easpec.runtime import value_types as vt
from easpec.runtime import wire
from easpec.runtime.values import Record, Segments
from easpec.testing import strategies as S

GENERATED = str(ROOT / "generated" / "a_1.py")
#: a generated module has no world beside it (generated/): the paper's, beside its spec
WORLD = ["--world", str(PAPER_WORLD.path)]


# ---- the wire format ----------------------------------------------------------------------
def _types_of_the_agent() -> list[vt.RuntimeType]:
    """Every buffer and memory type of the paper's agent that crosses processes (opaque excluded)."""
    types = []
    for inst in a_1.AGENT.elements:
        d = inst.definition
        for table in (d.inputs, d.outputs, d.memory):
            types += [t for t in table.values() if transferable(t) and t not in types]
    return types


AGENT_TYPES = _types_of_the_agent()
EXTRA_TYPES = [vt.OpaqueType("easpec.runtime.values:Segments"), vt.Array("matrix", (None, 12)),
               vt.Array("binary", (None, None)), vt.Scalar("string"), vt.Scalar("bool"), vt.TrajectoryType(vt.PositionType("0", "B"))]


def _odd_values() -> st.SearchStrategy:
    """What a transition function may also leave in a buffer: numpy scalars, NaN with a payload,
    -0.0, infinities, Fortran-ordered and empty arrays, nested tuples and records."""
    floats = st.floats(allow_nan=True, allow_infinity=True)
    scalars = st.one_of(floats, st.integers(-2**63, 2**63 - 1), st.booleans(), st.none(), st.text(max_size=8),
                        floats.map(np.float64), st.integers(-2**31, 2**31 - 1).map(np.int32),
                        st.booleans().map(np.bool_), st.just(struct.unpack("<d", b"\x01\x00\x00\x00\x00\x00\xf8\x7f")[0]),
                        st.just(-0.0))
    arrays = st.one_of(
        S.matrices((3, 4)).map(np.asfortranarray), S.matrices((None,)), st.just(np.zeros((0, 12))),
        st.lists(st.floats(width=32), min_size=1, max_size=6).map(lambda v: np.array(v, dtype=np.float32)),
        st.just(np.arange(12, dtype=np.int32).reshape(3, 4)[:, ::2]))  # a non-contiguous view
    return st.recursive(st.one_of(scalars, arrays), lambda inner: st.one_of(
        st.lists(inner, max_size=4).map(tuple),
        st.dictionaries(st.text(max_size=6), inner, max_size=4).map(Record),
        st.dictionaries(st.text(max_size=6), inner, max_size=4)), max_leaves=12)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.one_of(*(S.from_type(t) for t in AGENT_TYPES + EXTRA_TYPES), _odd_values()),
       st.integers(0, 2**64 - 1), st.integers(-2**63, 2**63 - 1))
def test_every_buffer_type_round_trips_bit_for_bit(value, seq, t_us):
    msg = wire.Message(wire.STEP, seq, "e_x", seq % 1000, t_us, {"x": value})
    back = wire.decode(wire.encode(msg))
    assert (back.kind, back.sequence, back.element, back.instant, back.time_us) == (wire.STEP, seq, "e_x", seq % 1000, t_us)
    assert wire.same(back.body["x"], value)
    for leaf in _arrays(back.body):
        assert not leaf.flags.writeable and leaf.flags.aligned  # frozen as buffers are, and aligned


def _arrays(v):
    if isinstance(v, np.ndarray):
        yield v
    elif isinstance(v, (tuple, list)):
        for x in v:
            yield from _arrays(x)
    elif isinstance(v, (dict, Record)):
        for x in v.values():
            yield from _arrays(x)
    elif isinstance(v, Segments):
        yield from (v.labels, v.stats, v.centroids)


def test_the_format_keeps_what_equality_would_miss():
    """-0.0 and 0.0, float and numpy float64, C and Fortran order, tuple and list, record and
    map are different values on the wire; ``same`` tells them apart, so the round-trip test can fail."""
    assert not wire.same(-0.0, 0.0) and not wire.same(np.float64(1.0), 1.0)
    f = np.asfortranarray(np.arange(6.0).reshape(2, 3))
    assert not wire.same(f, np.ascontiguousarray(f))
    back = wire.decode(wire.encode(wire.Message(wire.RESULT, 1, "e", body=f))).body
    assert back.flags.f_contiguous and not back.flags.c_contiguous
    assert type(wire.decode(wire.encode(wire.Message(wire.RESULT, 1, "e", body=Record(a=1)))).body) is Record
    assert type(wire.decode(wire.encode(wire.Message(wire.RESULT, 1, "e", body={"a": 1}))).body) is dict


def test_opaque_values_do_not_cross():
    model = a_1.AGENT.initial_memory()["e_1_1"]["model"]
    assert not wire.encodable(model)
    with pytest.raises(wire.WireError, match="opaque"):
        wire.encode(wire.Message(wire.RESULT, 1, "e", body={"model": model}))
    for bad in (object(), [1, 2], {1: "a"}, 2**70, np.zeros(2, dtype=np.complex128), lambda: 0):
        assert not wire.encodable(bad)


VALID = wire.encode(wire.Message(wire.STEP, 5, "e_1_1", 3, 6000, {"fn": "step", "x": Record(
    E_x=np.arange(6.0), c_x=None), "period": 0.002, "named": False}))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_garbage_is_a_wire_error_and_nothing_else(data):
    for candidate in (data, wire.MAGIC + data, VALID[:14] + data):
        try:
            wire.decode(candidate)
        except wire.WireError:
            pass


@settings(max_examples=200, deadline=None)
@given(st.integers(0, len(VALID) - 1), st.integers(0, 255))
def test_a_flipped_byte_is_rejected_or_decodes_to_a_message(position, byte):
    data = bytearray(VALID)
    data[position] = byte
    try:
        msg = wire.decode(bytes(data))
    except wire.WireError:
        return
    assert isinstance(msg, wire.Message)


def test_truncated_wrong_version_and_foreign_messages_are_rejected():
    for n in range(len(VALID)):
        with pytest.raises(wire.WireError):
            wire.decode(VALID[:n])
    with pytest.raises(wire.WireError, match=f"version {wire.VERSION - 1}"):  # the last format
        wire.decode(VALID[:4] + struct.pack("<H", wire.VERSION - 1) + VALID[6:])
    with pytest.raises(wire.WireError, match="magic"):
        wire.decode(b"XXXX" + VALID[4:])
    with pytest.raises(wire.WireError, match="after the value"):
        wire.decode(VALID + b"\x00")
    huge = bytearray(wire.encode(wire.Message(wire.RESULT, 1, "e", body=np.zeros(3))))
    huge[-3 * 8 - 4:-3 * 8] = struct.pack("<I", 2**31)  # an array claiming 2^31 elements
    with pytest.raises(wire.WireError, match="truncated"):
        wire.decode(bytes(huge))


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=400).map(lambda b: wire.MAGIC + b), st.integers(10, 120), st.data())  # a message
def test_fragments_join_to_the_message_whatever_comes_between_and_a_gap_is_an_error(data, limit, draw):
    """A message larger than one transport message goes in fragments (the low-latency transport
    has no fragmentation of its own): they join to the very bytes, foreign publications in
    between pass through untouched, a missing or repeated fragment is a WireError (never a
    wrong message), and the next message joins again."""
    pieces = wire.fragments(data, limit)
    assert (len(pieces) == 1 and pieces[0] == data) == (len(data) <= limit)
    joiner = wire.Reassembly()
    got = []
    for piece in pieces:
        foreign = draw.draw(st.one_of(st.none(), st.binary(max_size=20).filter(lambda b: b[:4] != wire.FRAGMENT_MAGIC)))
        if foreign is not None:
            assert joiner.feed(foreign) == foreign
        got.append(joiner.feed(piece))
    assert got[-1] == data and all(g is None for g in got[:-1])
    if len(pieces) > 2:
        broken = list(pieces)
        del broken[draw.draw(st.integers(1, len(pieces) - 2))]  # one lost in the middle
        outcomes = []
        for piece in broken:
            try:
                outcomes.append(joiner.feed(piece))
            except wire.WireError:
                outcomes.append("error")
        assert "error" in outcomes and data not in outcomes
        again = []  # and the next message is whole again, on the same subscription
        for piece in pieces:
            try:
                again.append(joiner.feed(piece))
            except wire.WireError:  # (the broken one's rest, dropped when this one starts)
                again.append("error")
        assert again[-1] == data and data not in again[:-1]


def test_a_fragment_of_another_version_or_out_of_sequence_is_rejected():
    pieces = wire.fragments(bytes(range(200)), 64)
    joiner = wire.Reassembly()
    other = bytearray(pieces[0])
    other[4:6] = struct.pack("<H", wire.VERSION - 1)
    with pytest.raises(wire.WireError, match="version"):
        joiner.feed(bytes(other))
    with pytest.raises(wire.WireError, match="out of sequence"):
        joiner.feed(pieces[1])
    assert joiner.feed(pieces[0]) is None  # a new message starts at fragment 0
    with pytest.raises(wire.WireError, match="left after 1"):
        joiner.feed(pieces[0])  # ... again: the first is dropped, the second goes on
    assert [joiner.feed(p) for p in pieces[1:]][-1] == bytes(range(200))
    with pytest.raises(wire.WireError, match="shorter than a fragment header"):
        joiner.feed(wire.FRAGMENT_MAGIC + b"\x03")


# ---- the process side, without a network --------------------------------------------------
#: the key of process a_1 in these tests (a run derives each process's key from its secret)
KEY = wire.process_key(b"a test run's secret, 32 bytes .", "a_1")
SEAL = wire.Seal(KEY)
_SEQUENCE = iter(range(100, 10**9))  # the world's messages are numbered in the order it sends them


def _host() -> ElementHost:
    return ElementHost(a_1.AGENT, "a_1", SEAL)


def _ask_host(host: ElementHost, msg: wire.Message) -> wire.Message | None:
    """A message sealed as the world seals it, and the reply opened."""
    reply = host.handle(SEAL.seal(wire.encode(msg)))
    return None if reply is None else wire.decode(SEAL.open(reply))


def _init(host: ElementHost, elements=("e_1_1",), **change) -> wire.Message:
    initial = a_1.AGENT.initial_memory()
    memory = {s: {k: v for k, v in initial[s].items() if transferable(a_1.AGENT.element(s).definition.memory[k])}
              for s in elements if s in initial}
    body = {"agent": "a_1", "elements": tuple(elements), "fingerprint": fingerprint(a_1.AGENT), "memory": memory,
            "world_alive": "k/world/alive", **change}
    reply = _ask_host(host, wire.Message(wire.INIT, next(_SEQUENCE), host.name, body=body))
    assert reply is not None
    return reply


def _step(host, instant, fn="step", x=None, element="e_1_1", **body):
    x = Record(E_x=a_1.AGENT.initial_memory()["e_1_1"]["Theta_p"] * 0 + 1.0, c_x=np.eye(4)) if x is None else x
    msg = wire.Message(wire.STEP, next(_SEQUENCE), element, instant, 2000 * instant,
                       {"fn": fn, "x": x, "period": 0.002, "named": False, **body})
    return _ask_host(host, msg)


def test_a_process_rejects_and_counts_what_is_not_its_own_and_keeps_serving():
    host = _host()
    assert _init(host).kind == wire.READY
    good = _step(host, 0)
    assert good.kind == wire.RESULT and set(good.body["out"]) == {"E_y", "c_y", "c_y_2"}
    bad = [b"", b"garbage", wire.MAGIC + b"\x00" * 40, VALID[:20],
           VALID[:4] + struct.pack("<H", 99) + VALID[6:]]  # another version
    for data in bad:
        assert host.handle(data) is None
    assert _step(host, 1, element="r_9_9") is None  # an element this process does not run
    for fn in ("__init__", "initial_memory", "__class__", "f_r_c", "guard_x"):  # nothing received names code
        assert _step(host, 1, fn=fn) is None
    assert _step(host, 1, x=Record(E_x=np.zeros(6))) is None  # wrong inputs
    assert _step(host, 1, period=1) is None  # an int period: malformed
    assert _step(host, 1, extra=1) is None
    assert _ask_host(host, wire.Message(wire.RESULT, next(_SEQUENCE), "e_1_1", body={})) is None  # a reply is no request
    assert host.rejected == len(bad) + 1 + 5 + 3 + 1
    again = _step(host, 1)
    assert again.kind == wire.RESULT and wire.same(again.body["out"], _step(host, 1).body["out"])
    assert all(_step(host, i).kind == wire.RESULT for i in range(2, 8))
    assert _step(host, 0) is None  # an instant further back than a step can be asked for again
    stats = _ask_host(host, wire.Message(wire.FINISH, next(_SEQUENCE), "a_1"))
    assert stats.kind == wire.STATS and stats.body["rejected_messages"] == host.rejected and host.finished


def test_a_process_takes_only_messages_sealed_with_its_key_and_never_one_twice():
    """What a foreign peer cannot do: speak without the process's key of the run (another run's,
    another process's, none, or a message altered on the way), or have the process act on a
    message it already acted on (a replay, or an older one)."""
    host = _host()
    assert _init(host).kind == wire.READY
    x = Record(E_x=np.ones(6), c_x=np.eye(4))
    step = wire.encode(wire.Message(wire.STEP, next(_SEQUENCE), "e_1_1", 0, 0,
                                    {"fn": "step", "x": x, "period": 0.002, "named": False}))
    other_process = wire.Seal(wire.process_key(b"a test run's secret, 32 bytes .", "a_1-r_1_2"))
    other_run = wire.Seal(wire.process_key(b"another run's secret, 32 bytes", "a_1"))
    sealed = SEAL.seal(step)
    for data in (step, other_process.seal(step), other_run.seal(step), sealed[:-1] + bytes([sealed[-1] ^ 1]),
                 sealed.replace(b"step", b"f_e_x")):
        assert host.handle(data) is None
    assert host.rejected == 5 and all("not sealed with this run's key" in r for r in host.rejections)
    assert wire.decode(SEAL.open(host.handle(sealed))).kind == wire.RESULT
    assert host.handle(sealed) is None and "a replayed step message" in host.rejections[-1]
    older = SEAL.seal(wire.encode(wire.Message(wire.FINISH, 1, "a_1")))
    assert host.handle(older) is None and not host.finished


def test_a_run_s_secret_is_written_owner_only_and_needed_for_a_process_started_by_hand(tmp_path):
    from easpec.harness.processes import ProcessCluster, ProcessError, load_or_make_secret

    path = tmp_path / "run.secret"
    secret = load_or_make_secret(path)
    assert len(secret) == 32 and (path.stat().st_mode & 0o777) == 0o600
    assert load_or_make_secret(path) == secret  # read back, not replaced
    cluster = ProcessCluster.__new__(ProcessCluster)
    cluster.options = ProcessOptions(GENERATED, remote=("a_1-r_1_2",))
    with pytest.raises(ProcessError, match="started by hand: it needs the run's secret; give --run-secret-file"):
        cluster._run_secret()
    cluster.options = ProcessOptions(GENERATED, remote=("a_1-r_1_2",), secret_file=str(path))
    assert cluster._run_secret() == secret


def test_a_process_refuses_another_spec_and_unknown_elements():
    host = _host()
    assert _init(host, fingerprint="0" * 32).kind == wire.ERROR
    assert "another spec" in _init(host, fingerprint="0" * 32).body["message"]
    assert _init(host, elements=("E_1",)).kind == wire.ERROR  # a device stays with the world
    assert _init(host, elements=("nope",)).kind == wire.ERROR


def test_memory_lives_in_the_process_and_commits_at_the_next_instant():
    """The process keeps its memory: a step's updates are the memory of the next instant; the
    opaque kinematic model never leaves (the reply carries the transferable fields only)."""
    host = _host()
    _init(host)
    before = host.memory["e_1_1"]["Theta_p"]
    r0 = _step(host, 0)
    assert "model" not in r0.body["mem"] and "Theta_p" in r0.body["mem"]
    assert host.memory["e_1_1"]["Theta_p"] is before  # not yet: instant 0 may still be asked again
    _step(host, 1)
    now = host.memory["e_1_1"]["Theta_p"]
    assert now is not before and wire.same(now, r0.body["mem"]["Theta_p"])


def test_a_step_asked_for_again_after_later_ones_is_computed_from_its_own_memory():
    """Sent ahead, steps 1 to 3 of e_{1,1} were computed; the world asks for step 1 again (a fault
    changed an input): the process computes it from the memory it had at step 1, and the steps
    after it again from there, giving what it gave the first time."""
    host = _host()
    _init(host)
    first = [_step(host, i).body for i in range(4)]
    again = [_step(host, i).body for i in range(1, 4)]
    for a, b in zip(first[1:], again):
        assert wire.same(a["out"], b["out"]) and wire.same(a["mem"], b["mem"])
    other = _step(host, 2, x=Record(E_x=np.full(6, 0.5), c_x=np.eye(4))).body  # another input at 2: another step
    assert not wire.same(other["out"], first[2]["out"])
    assert wire.same(_step(host, 3).body["mem"], _step(host, 3).body["mem"])


def test_the_plan_puts_devices_with_the_world():
    idle = {"r_1_1", "r_1_3", "r_1_4"}  # pb_eol_eih: the stand-alone camera's and the predictive servos' receptors
    agents = plan_processes(a_1.AGENT, idle, "agents")
    assert [(g.name, g.elements) for g in agents] == [("a_1", ("e_1_1", "r_1_2", "c_1"))]
    receptors = plan_processes(a_1.AGENT, idle, "receptors")
    assert [(g.name, g.elements) for g in receptors] == [("a_1", ("e_1_1", "c_1")), ("a_1-r_1_2", ("r_1_2",))]
    elements = plan_processes(a_1.AGENT, idle, "elements")
    assert [g.name for g in elements] == ["a_1-e_1_1", "a_1-r_1_2", "a_1-c_1"]  # the idle one never runs


# ---- runs over Zenoh -----------------------------------------------------------------------
zenoh = pytest.importorskip("zenoh")

from easpec.harness.experiment import RunOptions, run_experiment  # noqa: E402
from easpec.harness.faults import FaultPlan  # noqa: E402
from easpec.harness.processes import (  # noqa: E402
    PROCESS_KEY_ENV,
    ProcessOptions,
    RunCredentials,
    free_endpoint,
    zenoh_config,
)


def _traces_equal(a: dict, b: dict) -> list[str]:
    assert set(a) == set(b)
    return [k for k in a if a[k].dtype != b[k].dtype or a[k].shape != b[k].shape or a[k].tobytes() != b[k].tobytes()]


@pytest.fixture(scope="module")
def single_run():
    return run_experiment(a_1, RunOptions("pb_eol_eih", world=PAPER_WORLD, duration_s=1.0, settle_s=0.2, record=("c_1.^E_O P_c",)))


class _Rogue:
    """A foreign peer on the run's key space: a queryable answering garbage on a process's key
    (the world process gets its replies beside the real ones), and garbage published on its
    results key (the lock step's channel) once the process is there (its liveliness token: a
    tiny sample; a subscriber to its steps would get camera images, and in this Python process its
    callbacks wait for the GIL the world holds, stalling this peer's own publications)."""

    def __init__(self, key: str, name: str, published: int = 10) -> None:
        self.endpoint = free_endpoint()
        self.session = zenoh.open(zenoh_config([self.endpoint], []))
        # a well-formed results message, under a sequence the world never sends (one it sent
        # ahead and abandoned would make it indistinguishable from that late answer, dropped uncounted)
        self.answers = [b"not ours", wire.MAGIC + struct.pack("<H", 7) + b"\x00" * 30,
                        VALID, VALID[:-3], wire.encode(wire.Message(wire.RESULTS, 2**62, name, body=()))]
        self.asked = 0
        self.published = 0
        self.limit = published
        self.queryable = self.session.declare_queryable(f"{key}/{name}/step", self._answer)
        # (blocking, not dropping, when its link is busy: every one of them must reach the world)
        self.results = self.session.declare_publisher(f"{key}/{name}/results", express=True,
                                                      congestion_control=zenoh.CongestionControl.BLOCK,
                                                      reliability=zenoh.Reliability.RELIABLE)
        self.steps = self.session.liveliness().declare_subscriber(f"{key}/{name}/alive", self._publish)

    def _answer(self, query) -> None:
        self.asked += 1
        query.reply(query.key_expr, self.answers[self.asked % len(self.answers)])

    def _publish(self, sample) -> None:
        while self.published < self.limit:  # all at once, before the run: all counted by its end
            self.published += 1
            self.results.put(self.answers[self.published % len(self.answers)])

    def close(self) -> None:
        self.steps.undeclare()
        self.results.undeclare()
        self.queryable.undeclare()
        self.session.close()


def test_a_run_in_processes_gives_the_single_process_trace_bit_for_bit_despite_foreign_replies(single_run):
    """A foreign peer on the run's key space — one the world connects to over plain TCP (allowed
    only by --insecure-transport: on TLS it could not join, tested below), as a peer on the run's
    own Unix socket could: the seals alone keep it from driving anything."""
    key = f"easpec/test{os.getpid()}"
    rogue = _Rogue(key, "a_1-r_1_2")
    try:
        split = run_experiment(a_1, RunOptions(
            "pb_eol_eih", world=PAPER_WORLD, duration_s=1.0, settle_s=0.2, record=("c_1.^E_O P_c",),
            processes=ProcessOptions(GENERATED, mode="receptors", key=key, connect=(rogue.endpoint,),
                                     insecure=True)))
    finally:
        rogue.close()
    assert not _traces_equal(single_run.trace, split.trace)
    assert len(split.trace["time"]) == 100 and np.isfinite(split.trace["record/c_1.^E_O P_c"]).any()
    for k in ("fallbacks", "stale_inputs", "stale_inputs_by_buffer", "non_finite_inputs", "rms_error_m", "frames",
              "control_steps", "transitions"):
        assert single_run.metrics[k] == split.metrics[k], k
    p = split.metrics["processes"]
    assert [q["name"] for q in p["processes"]] == ["a_1", "a_1-r_1_2"] and not p["lost"]
    # (its 26 frames, 230 kB each, crossed in fragments: the trace above is the single run's)
    assert p["processes"][1]["elements"] == ["r_{1,2}"] and p["processes"][1]["steps"] == 26
    assert p["endpoints"][0].startswith("unixsock-stream/")  # all spawned here: a Unix socket
    # every foreign result counted, and the foreign answer to FINISH (the world reads every answer to
    # it), none used; the handshake stops at the real READY, so a foreign answer to INIT that comes
    # after it is not read at all (and may or may not be counted), and the INIT may even precede
    # the news of the foreign queryable
    assert rogue.asked >= 1 and rogue.published == rogue.limit
    assert p["rejected_messages"] >= rogue.published + 1
    # (latency: from the answers the world waited for; one already there says nothing of the transport)
    assert p["message_latency_ms"]["median"] > 0 and 10 <= p["message_latency_ms"]["count"] <= 1100
    json.dumps(split.metrics)  # metrics.json stays JSON


def test_steps_sent_ahead_that_a_fault_invalidates_are_computed_again_identically():
    """A link fault replaces e_{1,1}'s input after the transport and a freeze holds c_1 back: the
    steps sent ahead for those instants asked for other inputs or for a step that does not run,
    so they are sent again (and the process computes that step again from the same memory); the
    trace stays the single-process one, bit for bit."""
    faults = ["stale:e_1_1.^c_x e_{1,1}:0.3-0.33", "freeze:c_1:0.5-0.53"]
    options = dict(duration_s=0.7, settle_s=0.1)
    single = run_experiment(a_1, RunOptions("pb_eol_eih", world=PAPER_WORLD, **options), faults=FaultPlan(faults))
    split_plan = FaultPlan(faults)
    split = run_experiment(a_1, RunOptions("pb_eol_eih", world=PAPER_WORLD, **options, processes=ProcessOptions(GENERATED)),
                           faults=split_plan)
    assert all(f.injected > 0 for f in split_plan.faults)
    assert not _traces_equal(single.trace, split.trace)
    assert single.metrics["stale_inputs_by_buffer"] == split.metrics["stale_inputs_by_buffer"]
    assert not split.metrics["processes"]["lost"] and split.metrics["processes"]["rejected_messages"] == 0
    assert split.metrics["processes"]["processes"][0]["reported"]["steps_computed_again"] > 0


def test_a_killed_agent_process_is_named_and_the_arm_holds():
    plan = FaultPlan([])  # no fault: it logs and checks every motor command
    r = run_experiment(a_1, RunOptions("pb_eol_eih", world=PAPER_WORLD, duration_s=1.0, settle_s=0.2, processes=ProcessOptions(
        GENERATED, kill=(("a_1", 0.5),), timeout_s=5.0)), faults=plan)
    lost = r.metrics["processes"]["lost"]
    assert len(lost) == 1 and lost[0]["process"] == "a_1" and lost[0]["agent"] == "a_1"
    assert 0.5 <= lost[0]["time_s"] <= 0.503 and "c_1" in lost[0]["elements"]
    assert lost[0]["exit_status"] == -9
    assert r.metrics["status"] == "completed" and len(r.trace["time"]) == 100  # the run went on to its end
    mc = r.metrics["faults"]["motor_commands"]
    assert mc["count"] == 500 and mc["non_finite"] == 0 and mc["out_of_limits"] == 0
    times, commands = np.array(plan.log.times), plan.log.array()
    after = commands[times > lost[0]["time_s"] + 0.002]
    assert len(after) > 200 and np.all(after == after[0])  # the real effector holds its last command
    gripper = r.trace[r.metrics["metric"]["follower"]]
    assert np.abs(gripper[-1] - gripper[70]).max() < 2e-3  # the arm stands still


def test_killed_receptor_and_control_processes_make_their_consumers_hold_through_within():
    """Every element in a process of its own: r_{1,2}'s process killed at 0.3 s, c_1's at 0.6 s.
    c_1's input from r_{1,2} ages past its within: no target, the servo brakes and holds; then
    e_{1,1}'s increment from c_1 ages past its within: e_{1,1} holds the last joints (a repeated
    increment would keep the arm moving). The motors never get a non-finite or out-of-limit command."""
    plan = FaultPlan([])
    r = run_experiment(a_1, RunOptions("pb_eol_eih", world=PAPER_WORLD, duration_s=1.0, settle_s=0.2, processes=ProcessOptions(
        GENERATED, mode="elements", kill=(("a_1-r_1_2", 0.3), ("a_1-c_1", 0.6)))), faults=plan)
    m = r.metrics
    assert [(x["process"], x["elements"]) for x in m["processes"]["lost"]] == [
        ("a_1-r_1_2", ["r_{1,2}"]), ("a_1-c_1", ["c_1"])]
    assert 0.3 <= m["processes"]["lost"][0]["time_s"] <= 0.341 and 0.6 <= m["processes"]["lost"][1]["time_s"] <= 0.603
    stale = m["stale_inputs_by_buffer"]
    assert stale.get("c_1.^r_x c_{1,2}", 0) > 50 and stale.get("e_{1,1}.^c_x e_{1,1}", 0) > 150
    mc = m["faults"]["motor_commands"]
    assert mc["non_finite"] == 0 and mc["out_of_limits"] == 0
    times, commands = np.array(plan.log.times), plan.log.array()
    held = commands[times > 0.62]
    assert len(held) > 150 and np.all(held == held[0])
    assert m["status"] == "completed" and len(r.trace["time"]) == 100


def test_spec_agent_survives_garbage_on_its_key_and_reports_it(tmp_path):
    """A process started by hand (spec-agent, as on another machine: over TLS, its certificate in
    its --zenoh-config) gets garbage and foreign requests on its key space, rejects and counts
    them, then still serves and ends on FINISH."""
    endpoint = free_endpoint().replace("tcp/", "tls/")
    credentials = RunCredentials(tmp_path / "tls", ["a_1"])
    session = zenoh.open(zenoh_config([endpoint], [], tls=credentials.tls()))
    key = f"easpec/agent{os.getpid()}"
    child = subprocess.Popen([sys.executable, "-m", "easpec.harness.agent_process", GENERATED, *WORLD, "--name", "a_1",
                              "--zenoh-key", key, "--zenoh-connect", endpoint,
                              "--zenoh-config", credentials.configs["a_1"]], stderr=subprocess.PIPE,
                             env={**os.environ, PROCESS_KEY_ENV: KEY.hex()})
    try:
        init = _init_bytes()
        ready = _ask(session, f"{key}/a_1/step", init, until=time.monotonic() + 60)
        assert ready is not None and wire.decode(SEAL.open(ready)).kind == wire.READY
        sealed = SEAL.seal(VALID)
        garbage = [b"", b"\xff" * 64, VALID[:17], VALID[:4] + struct.pack("<H", 9) + VALID[6:],
                   SEAL.seal(wire.encode(wire.Message(wire.STEP, 3, "r_7_7", body={}))),
                   sealed.replace(b"step", b"f_e_x"),  # altered on the way
                   VALID,  # not sealed
                   wire.Seal(wire.process_key(b"another run's secret, 32 bytes", "a_1")).seal(VALID)]
        for g in garbage:
            assert _ask(session, f"{key}/a_1/step", g) is None  # no answer, and no crash
        good = _ask(session, f"{key}/a_1/step", sealed)
        assert good is not None and wire.decode(SEAL.open(good)).kind == wire.RESULT
        assert _ask(session, f"{key}/a_1/step", sealed) is None  # replayed
        stats = wire.decode(SEAL.open(_ask(session, f"{key}/a_1/step",
                                           SEAL.seal(wire.encode(wire.Message(wire.FINISH, 9, "a_1"))))))
        assert stats.body["rejected_messages"] == len(garbage) + 1
        assert child.wait(timeout=20) == 0
    finally:
        if child.poll() is None:
            child.kill()
        child.wait()
        session.close()


def _init_bytes() -> bytes:
    """The init the world process would send to process a_1, sealed with its key."""
    memory = {"e_1_1": {k: v for k, v in a_1.AGENT.initial_memory()["e_1_1"].items()
                        if transferable(a_1.e_1_1.memory[k])}}
    return SEAL.seal(wire.encode(wire.Message(wire.INIT, 1, "a_1", body={
        "agent": "a_1", "elements": ("e_1_1",), "fingerprint": fingerprint(a_1.AGENT), "memory": memory})))


def _ask(session, key: str, payload: bytes, until: float | None = None) -> bytes | None:
    while True:
        for reply in session.get(key, payload=payload, timeout=2.0):
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
        if until is None or time.monotonic() > until:
            return None
        time.sleep(0.05)


def test_a_spawned_process_ends_with_the_world_process():
    """The world process killed: its spawned process does not linger (parent-death signal)."""
    out = ROOT / "build" / "test-processes-orphan"
    proc = subprocess.Popen([sys.executable, "-m", "easpec.harness.cli", GENERATED, *WORLD, "-b", "pb_eol_eih", "--duration",
                             "30", "--processes", "--out", str(out), "--no-plot", "--quiet"],
                            stderr=subprocess.DEVNULL, env={**os.environ, "MUJOCO_GL": "egl"})
    children: list[int] = []
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline and not children:
        children = _children(proc.pid)
        time.sleep(0.2)
    assert children, "spec-run --processes started no process"
    time.sleep(1.0)
    proc.kill()
    proc.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and any(_alive(c) for c in children):
        time.sleep(0.1)
    assert not any(_alive(c) for c in children)


def _children(pid: int) -> list[int]:
    try:
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            return [int(c) for c in f.read().split()]
    except OSError:
        return []


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except OSError:
        return False


@pytest.mark.slow
def test_spec_run_processes_20_s_trace_is_the_single_process_one(tmp_path):
    """The issue's criterion: spec-run spec/ --behaviour pb_eol_eih --processes, 20 s."""
    env = {**os.environ, "MUJOCO_GL": "egl"}
    for name, extra in (("single", []), ("split", ["--processes"])):
        subprocess.run([sys.executable, "-m", "easpec.harness.cli", str(ROOT / "spec"), "-b", "pb_eol_eih",
                        "--out", str(tmp_path / name), "--no-plot", "--quiet", *extra], check=True, env=env, cwd=ROOT)
    a, b = (np.load(tmp_path / n / "trace.npz") for n in ("single", "split"))
    assert set(a.files) == set(b.files)
    assert all(a[k].tobytes() == b[k].tobytes() for k in a.files)
    m = json.loads((tmp_path / "split" / "metrics.json").read_text())
    assert m["processes"]["processes"][0]["steps"] > 10000 and not m["processes"]["lost"]
    assert math.isfinite(m["rms_error_m"])


def test_the_system_of_two_agents_in_processes_gives_its_single_process_trace_with_its_steps_sent_ahead():
    """a_1 and a_2 (spec/), each in its process: the trace is the single process's; almost every
    step was asked for two instants ahead, in one message with the step after it (e_{1,1}'s at
    i+2 and c_1's at i+3, which reads it: the process takes it from what it computed)."""
    from easpec.harness.loader import load_agent_module
    system = load_agent_module(str(ROOT / "spec"), None)
    options = dict(duration_s=0.6, settle_s=0.1)
    single = run_experiment(system, RunOptions("pb_eol_eih", **options))
    split = run_experiment(system, RunOptions("pb_eol_eih", **options, processes=ProcessOptions(str(ROOT / "spec"))))
    assert not _traces_equal(single.trace, split.trace)
    assert single.metrics["rms_error_m"] == split.metrics["rms_error_m"]
    p = {q["name"]: q for q in split.metrics["processes"]["processes"]}
    assert set(p) == {"a_1", "a_2"} and not split.metrics["processes"]["lost"]
    for q in p.values():
        assert q["steps"] > 500 and q["steps_sent_ahead"] > 0.95 * q["steps"], q
        assert q["results_messages"] < 0.6 * q["steps"], q


@pytest.mark.parametrize("behaviour", ["pb_eol_eih_predictive", "pb_eol_sac_predictive"])
def test_steps_that_read_their_inputs_times_compute_in_processes_what_they_compute_here(behaviour):
    """The predictive servos read ``now``, ``origin``, ``new`` and ``at`` (a 100 ms history): their
    process is told each step's time and those inputs' times (Scheduler.step_times), so the trace
    is the single process's, bit for bit (without them ``now`` was 0 there: 41 mm apart)."""
    from easpec.harness.loader import load_agent_module
    system = load_agent_module(str(ROOT / "spec"), None)
    options = dict(duration_s=0.8, settle_s=0.1)
    single = run_experiment(system, RunOptions(behaviour, **options))
    split = run_experiment(system, RunOptions(behaviour, **options, processes=ProcessOptions(str(ROOT / "spec"))))
    assert not _traces_equal(single.trace, split.trace)
    assert single.metrics["fallbacks"] == split.metrics["fallbacks"] and not split.metrics["processes"]["lost"]


@pytest.mark.parametrize("args, says", [
    (["--kill-process", "a_1:1"], "--kill-process need --processes"),
    (["--zenoh-listen", "tcp/127.0.0.1:7447"], "--zenoh-listen need --processes"),
    (["--processes", "--kill-process", "a_1"], "--kill-process expects NAME:T"),
    (["--processes", "--process-timeout", "0"], "must be positive"),
    (["--processes", "nodes"], "invalid choice: 'nodes'"),
    (["--insecure-transport"], "--insecure-transport need --processes"),
    (["--zenoh-config", "z.json5"], "--zenoh-config need --processes"),
    (["--processes", "--zenoh-config", "no-such.json5"], "--zenoh-config no-such.json5: no such file"),
])
def test_process_options_are_checked_before_the_run(capsys, args, says):
    from easpec.harness.cli import main

    with pytest.raises(SystemExit) as exc:
        main([GENERATED, *WORLD, "-b", "pb_eol_eih", *args])
    assert exc.value.code == 2 and says in capsys.readouterr().err


def test_an_unknown_process_name_is_an_error_naming_the_processes(tmp_path, capsys):
    from easpec.harness.cli import main

    code = main([GENERATED, *WORLD, "-b", "pb_eol_eih", "--processes", "--kill-process", "a_9:1", "--duration", "0.1",
                 "--settle", "0", "--out", str(tmp_path), "--quiet"])
    assert code == 1 and "no process a_9 in this run (its processes: a_1)" in capsys.readouterr().err


def test_a_process_that_cannot_start_is_a_clear_error_with_its_stderr():
    from easpec.harness.processes import ProcessError

    with pytest.raises(ProcessError) as exc:
        run_experiment(a_1, RunOptions("pb_eol_eih", world=PAPER_WORLD, duration_s=0.1, settle_s=0.0, processes=ProcessOptions(
            str(ROOT / "no-such.spec"), startup_s=60)))
    text = str(exc.value)
    assert "process a_1 exited with status 1 before it was ready" in text and "no-such.spec" in text


def test_a_run_over_plain_tcp_gives_the_single_process_trace_bit_for_bit_and_warns(single_run):
    """Over plain TCP on loopback (--insecure-transport) the camera images cross in fragments
    that fit the link's batches: no process lost, the single-process trace bit for bit; the
    processes' entry of metrics.json says the link is plain, and warns."""
    split = run_experiment(a_1, RunOptions(
        "pb_eol_eih", world=PAPER_WORLD, duration_s=1.0, settle_s=0.2, record=("c_1.^E_O P_c",),
        processes=ProcessOptions(GENERATED, mode="receptors", listen=(free_endpoint(),), insecure=True)))
    p = split.metrics["processes"]
    assert p["endpoints"][0].startswith("tcp/127.0.0.1:") and not p["lost"], p["lost"]
    assert not _traces_equal(single_run.trace, split.trace)
    assert p["transport"]["plain"] == p["endpoints"] and not p["transport"]["tls"]
    assert len(p["warnings"]) == 1 and "--insecure-transport" in p["warnings"][0]


# ---- the transport: TLS with mutual authentication, access control ------------------------
def _spy_credentials(monkeypatch, copy) -> list[tuple]:
    """The credentials the run makes: (folder, mode of the folder, {file: mode}) as made, and a
    copy of the files in ``copy`` (the run removes its own once every process has joined)."""
    import shutil

    from easpec.harness import processes

    made = []
    make = processes.RunCredentials.__init__

    def spy(self, *args, **kwargs):
        make(self, *args, **kwargs)
        made.append((self.folder, self.folder.stat().st_mode & 0o777,
                     {f.name: f.stat().st_mode & 0o777 for f in self.folder.iterdir()}))
        shutil.copytree(self.folder, copy)
    monkeypatch.setattr(processes.RunCredentials, "__init__", spy)
    return made


def test_a_run_over_tls_gives_the_single_process_trace_and_its_credentials_are_private_and_removed(
        single_run, monkeypatch, tmp_path):
    """--zenoh-listen tcp/127.0.0.1:PORT is taken as tls/: TLS with mutual authentication, on
    certificates made for the run (a CA whose key is never written, one for the world and one for
    each process, short-lived, owner-only, removed once every process has joined and the run's
    folder at its end); the trace is the single-process one bit for bit."""
    from cryptography import x509

    made = _spy_credentials(monkeypatch, tmp_path / "copy")
    split = run_experiment(a_1, RunOptions(
        "pb_eol_eih", world=PAPER_WORLD, duration_s=1.0, settle_s=0.2, record=("c_1.^E_O P_c",),
        processes=ProcessOptions(GENERATED, mode="receptors", listen=(free_endpoint(),), timeout_s=10.0)))
    p = split.metrics["processes"]
    assert p["endpoints"][0].startswith("tls/127.0.0.1:") and not p["lost"], p["lost"]
    assert not _traces_equal(single_run.trace, split.trace)
    t = p["transport"]
    assert t["protocols"] == ["tls"] and t["tls"] and t["mutual_authentication"] is True and not t["plain"]
    assert t["credentials"].startswith("made for this run") and t["access_control"].startswith("per process")
    assert p["warnings"] == [] and split.metrics["warnings"] == [] and p["rejected_messages"] == 0
    assert len(made) == 1
    folder, mode, files = made[0]
    assert mode == 0o700 and set(files.values()) == {0o600}
    assert set(files) == {"ca.pem", "world.key", "world.pem"} | {f"{n}.{e}" for n in ("a_1", "a_1-r_1_2")
                                                                 for e in ("key", "pem", "json5")}
    world = x509.load_pem_x509_certificate((tmp_path / "copy" / "world.pem").read_bytes())
    assert (world.not_valid_after_utc - world.not_valid_before_utc).total_seconds() <= 3600 + 300
    process = x509.load_pem_x509_certificate((tmp_path / "copy" / "a_1.pem").read_bytes())
    assert process.subject.rfc4514_string() == "CN=a_1"
    assert not folder.exists() and not folder.parent.exists()  # (the run's private folder, gone at its end)


class _Intruders:
    """Peers that try the run's TLS endpoint while it runs (an observer of the run: opened once
    every process has joined): one holding a certificate of another authority, named like a
    process of the run; one over plain TCP; and one holding the genuine certificate of process
    a_1 (copied before the run removed it), which access control limits to a_1's own keys. Each
    subscribes and publishes forged results; what reaches whom is counted."""

    def __init__(self, key: str, endpoint: str, foreign: RunCredentials, copy) -> None:
        self.key, self.endpoint, self.foreign, self.copy = key, endpoint, foreign, copy
        self.published = False
        self.peers: dict[str, int] = {}
        self.sessions: dict = {}

    def start(self, scheduler, world) -> None:
        f = self.foreign
        tls_foreign = {"root_ca_certificate": f.ca, "enable_mtls": True,
                       "connect_private_key": str(f.folder / "a_1-r_1_2.key"),
                       "connect_certificate": str(f.folder / "a_1-r_1_2.pem")}
        tls_a_1 = {"root_ca_certificate": str(self.copy / "ca.pem"), "enable_mtls": True,
                   "connect_private_key": str(self.copy / "a_1.key"), "connect_certificate": str(self.copy / "a_1.pem")}
        plain = self.endpoint.replace("tls/", "tcp/")
        self.sessions = {"foreign": zenoh.open(zenoh_config([], [self.endpoint], tls=tls_foreign)),
                         "plain": zenoh.open(zenoh_config([], [plain])),
                         "a_1": zenoh.open(zenoh_config([], [self.endpoint], tls=tls_a_1))}
        ring = zenoh.handlers.RingChannel
        self.subscribers = {(name, what): s.declare_subscriber(f"{self.key}/{what}", ring(16))
                            for name, s in self.sessions.items()
                            for what in ("**", "a_1/steps", "a_1-r_1_2/steps")}
        self.publishers = {(name, what): s.declare_publisher(f"{self.key}/{what}/results")
                           for name, s in self.sessions.items() for what in ("a_1", "a_1-r_1_2")}
        deadline = time.monotonic() + 10  # a_1's holder joins (it has the world's subscription to a_1's results)
        while time.monotonic() < deadline and not (self.publishers["a_1", "a_1"].matching_status.matching
                                                   and self.publishers["a_1", "a_1-r_1_2"] is not None):
            time.sleep(0.02)
        self._count_peers()

    def _count_peers(self) -> None:
        for name, s in self.sessions.items():
            self.peers[name] = max(self.peers.get(name, 0), len(list(s.info.peers_zid())))

    def sample(self, scheduler, world, row) -> None:
        if not self.published and world.time >= 0.3:
            self.published = True
            for (name, _), p in self.publishers.items():
                for _ in range(3):
                    p.put(f"forged by {name}".encode())
            self._count_peers()

    def finish(self, scheduler, world) -> None:
        self._count_peers()
        self.received = {}
        for (name, what), sub in self.subscribers.items():
            n = 0
            while (sample := sub.try_recv()) is not None:
                n += sample.payload.to_bytes() != f"forged by {name}".encode()  # (its own, delivered locally)
            self.received[name, what] = n

    def close(self) -> None:
        for s in self.sessions.values():
            s.close()


def test_a_peer_without_the_run_s_certificate_gets_nothing_and_a_process_s_reaches_only_its_keys(
        single_run, monkeypatch, tmp_path):
    """A peer with a certificate of another authority (named like a process of the run) and one
    over plain TCP cannot connect: they receive nothing and what they publish reaches no one.
    One with a_1's own certificate joins, but access control limits it to a_1's keys: it hears
    a_1's steps, not r_{1,2}'s; its forged results for a_1 reach the world (and are rejected by
    their seals, counted), those for r_{1,2} do not. The run completes with the single-process
    trace, bit for bit."""
    copy = tmp_path / "copy"
    foreign = RunCredentials(tmp_path / "foreign", ["a_1-r_1_2"])  # another authority's
    _spy_credentials(monkeypatch, copy)
    endpoint = free_endpoint().replace("tcp/", "tls/")
    key = f"easpec/tls{os.getpid()}"
    intruders = _Intruders(key, endpoint, foreign, copy)
    try:
        split = run_experiment(a_1, RunOptions(
            "pb_eol_eih", world=PAPER_WORLD, duration_s=1.0, settle_s=0.2, record=("c_1.^E_O P_c",),
            processes=ProcessOptions(GENERATED, mode="receptors", key=key, listen=(endpoint,), timeout_s=10.0)),
            observers=[intruders])
    finally:
        intruders.close()
    assert intruders.published
    assert intruders.peers == {"foreign": 0, "plain": 0, "a_1": 1}
    got = intruders.received
    assert all(n == 0 for (name, _), n in got.items() if name != "a_1"), got
    assert got["a_1", "a_1/steps"] > 0 and got["a_1", "a_1-r_1_2/steps"] == 0, got
    p = split.metrics["processes"]
    assert p["rejected_messages"] == 3 and not p["lost"]  # a_1's holder's forged results for a_1, no more
    assert not _traces_equal(single_run.trace, split.trace)


def test_transport_that_authenticates_no_one_is_refused_unless_insecure(tmp_path):
    from easpec.harness.processes import ProcessCluster, ProcessError, secure_endpoints

    assert secure_endpoints(("tcp/127.0.0.1:7447", "tls/[::1]:7447")) == ("tls/127.0.0.1:7447", "tls/[::1]:7447")
    assert secure_endpoints(("tcp/127.0.0.1:7447",), insecure=True) == ("tcp/127.0.0.1:7447",)
    for ep in ("udp/127.0.0.1:7447", "ws/127.0.0.1:7447", f"unixsock-stream/{tmp_path}/s"):
        with pytest.raises(ProcessError, match="authenticates no one"):
            ProcessCluster(ProcessOptions(GENERATED, listen=(ep,)), a_1.AGENT)
    with pytest.raises(ProcessError, match="started by hand: its TLS link to the run needs certificates of yours, "
                                           "which it holds too: give --zenoh-config FILE"):
        ProcessCluster(ProcessOptions(GENERATED, remote=("a_1-r_1_2",), secret_file=str(tmp_path / "s")), a_1.AGENT)
    plain = tmp_path / "plain.json5"
    plain.write_text("{}")
    with pytest.raises(ProcessError, match="no transport.link.tls.root_ca_certificate"):
        ProcessCluster(ProcessOptions(GENERATED, listen=("tls/127.0.0.1:7447",), zenoh_config=str(plain)), a_1.AGENT)
    out = subprocess.run([sys.executable, "-m", "easpec.harness.agent_process", GENERATED, *WORLD, "--name", "a_1",
                          "--zenoh-key", "k", "--zenoh-connect", "tcp/127.0.0.1:7447"], capture_output=True, text=True,
                         env={**os.environ, PROCESS_KEY_ENV: KEY.hex()}, timeout=120)
    assert out.returncode == 2 and "tls/127.0.0.1:7447: a TLS link needs this process's certificates" in out.stderr


def test_insecure_transport_warns_in_the_console_and_in_metrics(tmp_path, capsys):
    from easpec.harness.cli import main

    endpoint = free_endpoint()
    code = main([GENERATED, *WORLD, "-b", "pb_eol_eih", "--processes", "--zenoh-listen", endpoint, "--insecure-transport",
                 "--duration", "0.3", "--settle", "0.1", "--process-timeout", "10", "--out", str(tmp_path),
                 "--no-plot", "--quiet"])
    assert code == 0
    assert "spec-run: warning: --insecure-transport: tcp/ endpoints stay plain TCP" in capsys.readouterr().err
    p = json.loads((tmp_path / "metrics.json").read_text())["processes"]
    assert p["endpoints"] == [endpoint] and p["transport"]["plain"] == [endpoint] and not p["transport"]["tls"]
    assert len(p["warnings"]) == 1 and p["warnings"][0].startswith(f"--insecure-transport: {endpoint} authenticate")


def _recipe(folder, endpoint: str, key: str) -> tuple[str, str]:
    """docs/processes.md's recipe for two machines ("Running agents on other machines"), as it is
    written there, on this machine: its openssl commands run in ``folder`` (with 127.0.0.1 for the
    world's address), its world.json5 and agent.json5 written there (their paths, endpoint and key
    prefix this test's). The configuration files' paths."""
    import re

    text = (ROOT / "docs" / "processes.md").read_text()
    section = text[text.index("## Running agents on other machines"):]
    blocks = re.findall(r"```(sh|json5)\n(.*?)```", section, re.S)
    commands = next(body for kind, body in blocks if kind == "sh" and "openssl req -x509" in body)
    subprocess.run(["bash", "-e", "-c", commands.replace("IP:192.168.1.5", "IP:127.0.0.1")], cwd=folder, check=True,
                   capture_output=True)
    paths = []
    for name in ("world.json5", "agent.json5"):
        body = next(body for kind, body in blocks if kind == "json5" and f"// {name}" in body)
        body = body.replace("/home/lab/tls/", f"{folder}/").replace("tls/192.168.1.5:7447", endpoint)
        path = folder / name
        path.write_text(body.replace("easpec/lab", key))
        paths.append(str(path))
    return paths[0], paths[1]


@pytest.mark.skipif(not os.path.exists("/usr/bin/openssl") and not os.path.exists("/bin/openssl"),
                    reason="no openssl command")
def test_the_two_machine_recipe_over_tls_with_the_user_s_certificates(single_run, tmp_path):
    """docs/processes.md's recipe, as written there, on one machine: certificates made with its
    openssl commands, the world with --zenoh-config world.json5 (its listening endpoint, its
    certificates, an access control by their names) waiting for a_1-r_1_2, a spec-agent started
    by hand with --zenoh-config agent.json5: the single-process trace bit for bit, over TLS with
    mutual authentication."""
    folder = tmp_path / "tls"
    folder.mkdir(mode=0o700)
    endpoint = free_endpoint().replace("tcp/", "tls/")
    key = f"easpec/lab{os.getpid()}"
    world_config, agent_config = _recipe(folder, endpoint, key)
    secret = tmp_path / "run.secret"
    from easpec.harness.processes import load_or_make_secret
    load_or_make_secret(secret)
    agent = subprocess.Popen([sys.executable, "-m", "easpec.harness.agent_process", GENERATED, *WORLD, "--name", "a_1-r_1_2",
                              "--zenoh-key", key, "--zenoh-connect", endpoint, "--zenoh-config", agent_config,
                              "--run-secret-file", str(secret)], stderr=subprocess.PIPE)
    try:
        split = run_experiment(a_1, RunOptions(
            "pb_eol_eih", world=PAPER_WORLD, duration_s=1.0, settle_s=0.2, record=("c_1.^E_O P_c",),
            processes=ProcessOptions(GENERATED, mode="receptors", key=key, remote=("a_1-r_1_2",),
                                     secret_file=str(secret), zenoh_config=world_config, timeout_s=10.0)))
        assert agent.wait(timeout=30) == 0, agent.stderr.read().decode()
    finally:
        if agent.poll() is None:
            agent.kill()
        agent.wait()
    p = split.metrics["processes"]
    assert p["endpoints"] == [endpoint] and not p["lost"] and p["rejected_messages"] == 0
    t = p["transport"]
    assert t["tls"] and t["mutual_authentication"] is True and t["credentials"] == f"--zenoh-config {world_config}"
    assert t["access_control"] == f"the access_control of {world_config}" and p["warnings"] == []
    assert [q["spawned"] for q in p["processes"]] == [True, False]
    assert not _traces_equal(single_run.trace, split.trace)


def test_opaque_values_cross_processes_only_where_the_wire_format_carries_them():
    """A segmentation (the vision library's opaque Segments) is carried; a kinematic model stays."""
    from easpec.runtime.values import Segments

    assert transferable(vt.OpaqueType("easpec.runtime.values:Segments"))
    assert transferable(vt.OptionalType(vt.OpaqueType("easpec.runtime.values:Segments")))
    assert not transferable(vt.OpaqueType("easpec.runtime.ops.kinematics:KinematicModel"))
    assert wire.CARRIED_OPAQUE == {f"{Segments.__module__}:{Segments.__qualname__}"}


def test_target_cpp_in_processes_computes_the_c_steps_there_and_gives_the_one_process_trace(tmp_path):
    """spec-run --target cpp --processes: each spawned spec-agent computes its elements' C++ steps
    (built once, by the world process, and loaded from the cache), the receptors' in Python; the
    trace is the one-process --target cpp run's, bit for bit, and the Python run's."""
    native = pytest.importorskip("easpec.native")
    if not native.available():
        pytest.skip(f"the native toolchain is missing here: {native.why_unavailable()}")
    from easpec.harness.native import build_native

    steps = build_native(ROOT / "spec" / "a1.spec")
    a1 = str(ROOT / "spec" / "a1.spec")
    from easpec.harness.loader import load_agent_module
    module = load_agent_module(a1, None)
    options = dict(duration_s=0.6, settle_s=0.1, world=PAPER_WORLD)
    here = run_experiment(module, RunOptions("pb_eol_eih", **options, native=steps))
    split = run_experiment(module, RunOptions("pb_eol_eih", **options, native=steps,
                                              processes=ProcessOptions(a1, target="cpp")))
    python = run_experiment(module, RunOptions("pb_eol_eih", **options))
    assert not _traces_equal(here.trace, split.trace) and not _traces_equal(python.trace, split.trace)
    (p,) = split.metrics["processes"]["processes"]
    reported = p["reported"]
    # c_1 and e_{1,1} every 2 ms in C++, r_{1,2} (OpenCV) every 40 ms in Python
    assert 0 < reported["steps_in_cpp"] < reported["steps"], reported
    assert reported["steps"] - reported["steps_in_cpp"] <= reported["steps"] // 20, reported


def test_spec_agent_target_cpp_of_a_generated_module_says_it_needs_the_spec(capsys):
    from easpec.harness.agent_process import main

    code = main([GENERATED, *WORLD, "--name", "a_1", "--zenoh-key", "easpec/test", "--target", "cpp"])
    err = capsys.readouterr().err
    assert code == 1 and "no .spec file here" in err, err
