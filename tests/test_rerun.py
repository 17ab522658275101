"""spec-run --rerun: a short PB-EOL-EIH run recorded for the Rerun viewer, read back with
Rerun's own tools (``rerun rrd verify`` and its chunk reader): the entities are named in the
spec's symbols, their row counts follow the clocks (images at the camera's 25 Hz, ground truth
per sample), the controller's camera-frame estimate lands on the ball in frame 0, behaviour
and fault events are there; and without the SDK the option fails before the run."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import defaultdict

import numpy as np
import pytest
from conftest import ROOT

from easpec.harness.cli import main

try:
    import rerun as rr
except ImportError:  # the optional extra: pip install -e '.[rerun]'
    rr = None
try:
    from rerun.chunk import RrdReader  # the reader of recent SDKs (0.46); the recording works from 0.23
except ImportError:
    RrdReader = None

needs_rerun = pytest.mark.skipif(
    RrdReader is None, reason="rerun-sdk is not installed (pip install -e '.[rerun]')" if rr is None else
    f"rerun-sdk {rr.__version__} has no rerun.chunk.RrdReader to read the recording back (a newer one has)")

DURATION, SAMPLE = 2.5, 0.01
BURST = "burst:1-1.4"
NOISE = "noise:1:2-"  # 1 grey level from t = 2 s to the end of the run


def entity(*parts: str) -> str:
    """An entity path as Rerun stores it: the spec's symbols escaped part by part."""
    return "/" + "/".join(rr.escape_entity_path_part(p) for p in parts)


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """One run -> (metrics, {entity: [(time s, {component: value})...]}, the file)."""
    os.environ["RERUN_ANALYTICS"] = "0"  # nothing goes to the network (the file sink needs none)
    tmp = tmp_path_factory.mktemp("rerun")
    path = tmp / "run.rrd"
    cwd = os.getcwd()
    os.chdir(ROOT)
    try:
        code = main(["spec/", "-b", "pb_eol_eih", "--duration", str(DURATION), "--settle", "1", "--quiet",
                     "--no-plot", "--out", str(tmp / "out"), "--rerun", str(path), "--fault", BURST, "--fault", NOISE,
                     "--record", "c_1.k", "--record", "e_{1,1}.^E_x e_{1,1}", "--record", "c_1.^E_O P_c"])
    finally:
        os.chdir(cwd)
    assert code == 0
    return json.loads((tmp / "out" / "metrics.json").read_text()), read_rows(path), path


def read_rows(path) -> dict[str, list]:
    """{entity: [(time s or None if static, {component: value})...]} with Rerun's chunk reader."""
    rows: dict[str, list] = defaultdict(list)
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [n for n in batch.schema.names if ":" in n]
        times = batch.column("sim_time").cast("int64").to_pylist() if "sim_time" in batch.schema.names \
            else [None] * batch.num_rows
        columns = {n: batch.column(n).to_pylist() for n in names}
        for i, t in enumerate(times):
            rows[chunk.entity_path].append((None if t is None else t * 1e-9,
                                            {n: v[i] for n, v in columns.items() if v[i] is not None}))
    for r in rows.values():
        r.sort(key=lambda row: -1.0 if row[0] is None else row[0])
    return rows


def with_component(rows, component: str) -> list:
    return [(t, c[component]) for t, c in rows if component in c]


@needs_rerun
def test_rerun_verifies_the_file(recording):
    _, _, path = recording
    done = subprocess.run([sys.executable, "-m", "rerun", "rrd", "verify", str(path)], capture_output=True,
                          text=True, env={**os.environ, "RERUN_ANALYTICS": "0"}, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr


@needs_rerun
def test_images_at_the_cameras_rate_only_for_the_active_camera(recording):
    metrics, rows, _ = recording
    images = with_component(rows[entity("a_1", "R_{1,2}", "image")], "Image:buffer")
    dropped = metrics["faults"]["injected"][BURST]
    frames = int(DURATION / 0.04) + 1  # 25 Hz from t = 0
    assert dropped == 10 and len(images) == frames - dropped
    times = np.array([t for t, _ in images])
    assert not np.any((times >= 1.0 - 1e-9) & (times < 1.4 - 1e-9))  # the burst: no image
    assert np.allclose(np.diff(times)[np.diff(times) < 0.05], 0.04)
    assert with_component(rows[entity("a_1", "R_{1,2}", "image")], "Pinhole:image_from_camera")
    assert len(with_component(rows[entity("a_1", "R_{1,2}")], "Transform3D:translation")) == frames
    assert entity("a_1", "R_{1,1}", "image") not in rows  # the SAC camera is idle under pb_eol_eih


@needs_rerun
def test_ground_truth_desired_machines_and_records_per_sample(recording):
    _, rows, _ = recording
    n = int(round(DURATION / SAMPLE))
    for name, component in [(("world", "truth", "ball"), "Points3D:positions"),
                            (("world", "truth", "gripper"), "Arrows3D:vectors"),
                            (("world", "truth", "conveyor"), "Scalars:scalars"),
                            (("world", "metric", "desired"), "Points3D:positions"),
                            (("a_1", "c_1", "k"), "Scalars:scalars"),
                            (("a_1", "e_{1,1}", "^E_x e_{1,1}"), "Scalars:scalars"),
                            (("a_1", "c_1", "^E_O P_c"), "Scalars:scalars")]:  # a value f_{1,3} names
        assert len(with_component(rows[entity(*name)], component)) == n, name
    encoders = with_component(rows[entity("a_1", "e_{1,1}", "^E_x e_{1,1}")], "Scalars:scalars")
    assert all(len(v) == 6 for _, v in encoders)
    named = with_component(rows[entity("a_1", "c_1", "^E_O P_c")], "Scalars:scalars")
    assert len(named[-1][1]) == 3 and 0.2 < named[-1][1][2] < 0.3  # the ball ~0.25 m ahead of the gripper
    # spec/ has the conveyor agent a_2: no scripted machine runs, and the conveyor follows a_2's law
    assert entity("world", "machines", "conveyor") not in rows
    conveyor = with_component(rows[entity("world", "truth", "conveyor")], "Scalars:scalars")
    t, x = np.array([t for t, _ in conveyor]), np.array([v[0] for _, v in conveyor])
    assert np.allclose(x, 0.1 * (1 - np.cos(2 * np.pi * 0.1 * t)), atol=2e-3)  # x(t) in c_2's memory


@needs_rerun
def test_the_estimates_are_drawn_in_frame_0_only_where_their_frame_is_known(recording):
    """^r_x c_{1,2} is P[C <- O_c] from the eye-in-hand camera: put into frame 0 through that
    camera's ground-truth pose when the image was taken, it lies on the true ball; the pose
    ^e_x c_{1,1} (frame 0) lies on the gripper; the increment T[E_p <- E_{d'}] is not drawn."""
    _, rows, _ = recording
    ball = with_component(rows[entity("world", "truth", "ball")], "Points3D:positions")
    estimates = with_component(rows[entity("a_1", "c_1", "^r_x c_{1,2}")], "Points3D:positions")
    assert len(estimates) >= 40
    truth_t = np.array([t for t, _ in ball])
    errors = []
    for t, p in estimates:
        i = max(0, int(np.searchsorted(truth_t, t + 1e-9)) - 1)  # the truth sample at or before t
        errors.append(np.linalg.norm(np.array(p[0]) - np.array(ball[i][1][0])))
    assert max(errors) < 0.01, max(errors)  # measured: 1.3-3 mm
    gripper = with_component(rows[entity("world", "truth", "gripper")], "Points3D:positions")
    pose = with_component(rows[entity("a_1", "c_1", "^e_x c_{1,1}")], "Points3D:positions")
    assert len(pose) == len(gripper)
    assert max(np.linalg.norm(np.array(a[0]) - np.array(b[0])) for (_, a), (_, b) in zip(pose, gripper)) < 0.01
    increment = rows[entity("a_1", "c_1", "^e_y c_{1,1}")]
    assert not with_component(increment, "Points3D:positions")
    assert len(with_component(rows[entity("a_1", "c_1", "^e_y c_{1,1}", "in E_p")], "Scalars:scalars")) > 0


@needs_rerun
def test_behaviour_and_fault_events(recording):
    metrics, rows, _ = recording
    behaviour = with_component(rows[entity("a_1", "c_1", "behaviour")], "TextLog:text")
    assert behaviour == [(0.0, ["behaviour pb_eol_eih"])]
    events = with_component(rows[entity("faults")], "TextLog:text")
    n = metrics["faults"]["injected"][BURST]
    noisy = metrics["faults"]["injected"][NOISE]
    assert noisy == int(round((DURATION - 2.0) / 0.04)) + 1  # the frames taken from t = 2 s on (2.00 ... 2.48)
    assert events == [(pytest.approx(1.0), [f"fault {BURST} starts (1-1.4 s)"]),
                      (pytest.approx(1.4), [f"fault {BURST} ends: {n} injections"]),
                      (pytest.approx(2.0), [f"fault {NOISE} starts (2 s to the end)"]),
                      (pytest.approx(DURATION), [f"run ended with fault {NOISE} active: {noisy} injections"])]
    counts = with_component(rows[entity("faults", BURST, "injected")], "Scalars:scalars")
    assert counts[-1][1] == [n]


def test_without_the_sdk_the_option_fails_before_the_run(tmp_path, in_root, monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun -> ImportError
    code = main(["spec/", "-b", "pb_eol_eih", "--duration", "1", "--settle", "0.5", "--out", str(tmp_path / "out"),
                 "--rerun", str(tmp_path / "run.rrd")])
    err = capsys.readouterr().err
    # a missing extra, as every one: exit 1, and how to install it where this easpec is (a checkout here)
    assert code == 1 and "pip install -e '" in err and "[rerun]'" in err and "Traceback" not in err, err
    assert not (tmp_path / "out").exists() and not (tmp_path / "run.rrd").exists()


@needs_rerun
def test_a_camera_frame_the_world_does_not_calibrate_is_not_invented(tmp_path):
    """Without the world's [[calibration]] entries nothing says which camera pose the spec's C_H is:
    the estimate P[C_H <- O_c] is then plotted in C_H, never drawn in frame 0."""
    from dataclasses import replace

    from conftest import PAPER_WORLD

    from easpec.generated import a_1
    from easpec.harness.experiment import RunOptions, run_experiment
    from easpec.harness.recording_rerun import RerunRecording

    os.environ["RERUN_ANALYTICS"] = "0"
    world = replace(PAPER_WORLD, calibration=())
    recording = RerunRecording(tmp_path / "run.rrd", a_1.AGENT, world)
    try:
        run_experiment(a_1, RunOptions("pb_eol_eih", duration_s=0.5, settle_s=0.1, world=world), observers=[recording])
    finally:
        recording.close()
    rows = read_rows(tmp_path / "run.rrd")
    assert not with_component(rows[entity("a_1", "c_1", "^r_x c_{1,2}")], "Points3D:positions")
    assert len(with_component(rows[entity("a_1", "c_1", "^r_x c_{1,2}", "in C_H")], "Scalars:scalars")) >= 10
    assert len(with_component(rows[entity("a_1", "c_1", "^e_x c_{1,1}")], "Points3D:positions")) == 50
