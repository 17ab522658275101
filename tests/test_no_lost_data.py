"""No lost data (issue "Robustness"): spec-run's outputs are written atomically and checkpointed,
so a run stopped by SIGINT/SIGTERM leaves complete, readable outputs of the steps so far, and a
run killed by SIGKILL leaves no trace.npz, the previous one, or a complete one of the steps
checkpointed so far -- never a corrupt file."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import ROOT

from easpec.harness.experiment import RunOptions, run_experiment
from easpec.harness.loader import load_agent_module
from easpec.harness.outputs import atomic_write_bytes, read_trace, write_trace

ENV = {**os.environ, "MUJOCO_GL": "egl", "PYTHONUNBUFFERED": "1"}


def assert_consistent(trace: dict) -> int:
    """Every column as long as "time", time strictly increasing at the trace's 10 ms spacing."""
    t = trace["time"]
    assert t.ndim == 1 and len(t) > 0
    for k, v in trace.items():
        assert len(v) == len(t), f"column {k} has {len(v)} rows, time has {len(t)}"
        if k in ("ball", "gripper", "desired", "approach"):
            assert v.shape == (len(t), 3) and np.isfinite(v).all(), k
    dt = np.diff(t)
    assert (dt > 0).all()
    np.testing.assert_allclose(dt, 0.01, atol=1e-6)
    np.testing.assert_allclose(t[0], 0.01, atol=1e-6)
    return len(t)


def start_run(out: Path, duration: float = 30.0) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "easpec.harness.cli", str(ROOT / "spec"), "-b", "pb_eol_sac",
           "--duration", str(duration), "--out", str(out), "--fault", "drop:0.1"]
    return subprocess.Popen(cmd, env=ENV, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def wait_for(path: Path, proc: subprocess.Popen, timeout: float = 90.0) -> None:
    t0 = time.monotonic()
    while not path.exists():
        if proc.poll() is not None:
            pytest.fail(f"spec-run ended early (exit {proc.returncode}): {proc.stderr.read().decode()[-2000:]}")
        if time.monotonic() - t0 > timeout:
            proc.kill()
            pytest.fail(f"no {path.name} after {timeout} s")
        time.sleep(0.02)


def leftovers(out: Path) -> list[str]:
    return sorted(p.name for p in out.iterdir() if p.name.endswith(".tmp"))


# ---------------------------------------------------------------------------------------------
# spec-run stopped from outside
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("sig,status", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_a_signal_mid_run_leaves_complete_outputs_of_the_steps_so_far(tmp_path, sig, status):
    """The first signal stops the run at the next sample; a second one, sent while the outputs are
    being written (users press Ctrl-C twice), must not cut the writing short."""
    out = tmp_path / "out"
    proc = start_run(out)
    wait_for(out / "trace.npz", proc)  # the first checkpoint (2 s simulated)
    time.sleep(0.3)
    proc.send_signal(sig)
    time.sleep(0.3)
    if proc.poll() is None:
        proc.send_signal(sig)  # while writing metrics.json / tracking.png / cameras.png
    _, err = proc.communicate(timeout=90)
    assert proc.returncode == status, err.decode()[-2000:]
    assert "Traceback" not in err.decode()
    trace = read_trace(out / "trace.npz")
    n = assert_consistent(trace)
    m = json.loads((out / "metrics.json").read_text())
    assert m["interrupted"] is True and m["status"] == "interrupted"
    assert m["duration_s"] == pytest.approx(trace["time"][-1], abs=1e-6)
    assert 2.0 <= m["duration_s"] < 30.0
    assert m["control_steps"] == pytest.approx(m["duration_s"] / 0.002, abs=2)
    assert m["faults"]["injected"]["drop:0.1"] > 0 and m["faults"]["motor_commands"]["non_finite"] == 0
    assert trace["target_lost_frames"][-1] >= 1  # the dropped frames are in the trace too
    import matplotlib.image as mpimg

    for png in ("tracking.png", "cameras.png"):
        image = mpimg.imread(out / png)
        assert image.ndim == 3 and image.shape[0] > 100, png
    assert leftovers(out) == []
    assert n == round(m["duration_s"] / 0.01)


def test_sigkill_mid_run_leaves_a_complete_trace_of_the_checkpointed_steps(tmp_path):
    out = tmp_path / "out"
    proc = start_run(out)
    wait_for(out / "trace.npz", proc)
    first = (out / "trace.npz").stat().st_mtime_ns
    # kill just after the second checkpoint starts being written: the moment most likely to
    # catch a half-written file if writes were not atomic
    t0 = time.monotonic()
    while (out / "trace.npz").stat().st_mtime_ns == first and time.monotonic() - t0 < 60:
        time.sleep(0.002)
    proc.send_signal(signal.SIGKILL)
    proc.communicate(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    trace = read_trace(out / "trace.npz")
    n = assert_consistent(trace)
    assert n % 200 == 0  # whole checkpoints (every 2 s = 200 rows), nothing half-written
    # metrics.json is checkpointed after the trace: the same or the previous checkpoint
    m = json.loads((out / "metrics.json").read_text())
    assert m["status"] == "running" and m["interrupted"] is False
    assert m["duration_s"] in (pytest.approx(trace["time"][-1], abs=1e-6), pytest.approx(trace["time"][-1] - 2, abs=1e-6))


def test_killing_a_writer_at_any_moment_never_leaves_a_corrupt_file(tmp_path):
    """A process rewriting trace.npz (growing, as checkpoints do) as fast as it can, SIGKILLed at
    random moments: what is left is always a complete trace (or none yet)."""
    script = textwrap.dedent("""
        import sys, numpy as np
        from pathlib import Path
        from easpec.harness.outputs import write_trace
        path = Path(sys.argv[1])
        print("ready", flush=True)
        for n in range(200, 10**9, 200):
            t = np.arange(1, n + 1) * 0.01
            write_trace(path, {"time": t, "gripper": np.tile(t[:, None], 3), "ball": np.ones((n, 3)),
                               "record/c_1.k": np.arange(n)[:, None] * 1.0})
    """)
    rng = np.random.default_rng(0)
    path = tmp_path / "trace.npz"
    survived = 0
    for _ in range(12):
        proc = subprocess.Popen([sys.executable, "-c", script, str(path)], env=ENV, stdout=subprocess.PIPE)
        assert proc.stdout.readline().strip() == b"ready"
        time.sleep(float(rng.uniform(0.02, 0.4)))
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        if path.exists():
            trace = read_trace(path)
            n = len(trace["time"])
            assert n % 200 == 0 and all(len(v) == n for v in trace.values())
            np.testing.assert_array_equal(trace["gripper"][:, 0], trace["time"])
            np.testing.assert_array_equal(trace["record/c_1.k"][:, 0], np.arange(n))
            survived += 1
    assert survived >= 6


# ---------------------------------------------------------------------------------------------
# the pieces, in process
# ---------------------------------------------------------------------------------------------
def test_a_failed_write_keeps_the_previous_file_and_leaves_no_temporary(tmp_path, monkeypatch):
    path = tmp_path / "metrics.json"
    atomic_write_bytes(path, b'{"old": true}')

    def full_disk(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "fsync", full_disk)
    with pytest.raises(OSError):
        atomic_write_bytes(path, b'{"new": ' + b"1" * 10_000 + b"}")
    monkeypatch.undo()
    assert path.read_bytes() == b'{"old": true}'
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


def test_outputs_are_readable_as_the_umask_allows(tmp_path):
    """mkstemp creates 0600 files; the outputs get the mode a plain open() would give them."""
    old = os.umask(0o022)
    try:
        write_trace(tmp_path / "trace.npz", {"time": np.arange(3.0)})
    finally:
        os.umask(old)
    assert (tmp_path / "trace.npz").stat().st_mode & 0o777 == 0o644


@pytest.fixture(scope="module")
def a1():
    return load_agent_module(ROOT / "spec")


def test_checkpoints_are_prefixes_of_the_final_trace(a1):
    """Every checkpoint is a consistent trace and the final trace begins with it, unchanged: nothing
    flushed is lost or rewritten; the checkpoint metrics describe exactly the flushed steps."""
    traces, metrics = [], []
    result = run_experiment(a1, RunOptions("pb_eol_eih", duration_s=3.2), checkpoint=traces.append,
                            checkpoint_every_s=1.0, checkpoint_metrics=metrics.append)
    assert len(traces) == len(metrics) == 3
    final = result.trace
    assert_consistent(final)
    for k, (trace, m) in enumerate(zip(traces, metrics), 1):
        n = assert_consistent(trace)
        assert n == 100 * k
        for key, column in trace.items():
            np.testing.assert_array_equal(final[key][:n], column, err_msg=key)
        assert m["status"] == "running" and m["duration_s"] == pytest.approx(k * 1.0)
    assert result.metrics["status"] == "completed" and result.metrics["interrupted"] is False


def test_an_interrupt_without_spec_run_still_gives_a_consistent_trace(a1):
    """Outside spec-run (no signal handler), Ctrl-C raises KeyboardInterrupt wherever the run is:
    here inside a camera read. The trace is cut to whole rows and the metrics say interrupted."""
    from easpec.harness.faults import FaultPlan

    class CtrlC:
        def __call__(self, world, devices):
            camera = devices["R_1_1"]

            class Device:
                def read(self):
                    if world.time > 1.0:
                        raise KeyboardInterrupt
                    return camera.read()
            return {**devices, "R_1_1": Device()}

    result = run_experiment(a1, RunOptions("pb_eol_sac", duration_s=5.0), faults=CtrlC())
    assert result.interrupted and result.metrics["status"] == "interrupted"
    n = assert_consistent(result.trace)
    assert 95 <= n <= 105

    class CtrlCMidRow:  # ... or between two columns of a trace row
        def __call__(self, world, devices):
            scalar = world.scalar

            def position(name):
                if world.time > 1.0:
                    raise KeyboardInterrupt
                return scalar(name)
            world.scalar = position
            return devices

    result = run_experiment(a1, RunOptions("pb_eol_sac", duration_s=5.0), faults=CtrlCMidRow())
    assert result.interrupted and assert_consistent(result.trace) in (99, 100)  # the row cut at 1.0 s: dropped
    # a stop requested between samples ends at a whole sample too
    calls = {"n": 0}

    def stop():
        calls["n"] += 1
        return calls["n"] > 57

    result = run_experiment(a1, RunOptions("pb_eol_sac", duration_s=5.0), stop=stop,
                            faults=FaultPlan(["burst:0.2-0.3"]))
    assert result.interrupted and assert_consistent(result.trace) == 57
    assert result.metrics["faults"]["injected"]["burst:0.2-0.3"] == 3


def _no_space(path, data):
    raise OSError(28, "No space left on device")


@pytest.mark.parametrize("fails", ["plot", "trace"])
def test_a_full_disk_is_an_error_naming_the_file_not_a_traceback(tmp_path, monkeypatch, capfd, fails):
    """A disk that fills after the figures (the plots) or before them (the trace, at a checkpoint or
    at the end): spec-run says which file it could not write and why, exits 1, leaves no .tmp; what
    was written before stays whole."""
    from easpec.harness import outputs, plot
    from easpec.harness.cli import main

    monkeypatch.setattr(plot if fails == "plot" else outputs, "atomic_write_bytes", _no_space)
    out = tmp_path / "out"
    status = main([str(ROOT / "spec" / "a1.spec"), "-b", "position", "--duration", "0.2", "--settle", "0.1", "--out", str(out), "--quiet"])
    err = capfd.readouterr().err
    name = "tracking.png" if fails == "plot" else "trace.npz"
    assert status == 1 and f"cannot write {out / name}: No space left on device" in err, err
    assert "Traceback" not in err
    assert not list(out.glob(".*.tmp")) if out.exists() else True
    if fails == "plot":  # the figures were written whole before the plots failed
        assert json.loads((out / "metrics.json").read_text())["status"] == "completed"
        assert len(read_trace(out / "trace.npz")["time"]) == 20
