"""The render process (runtime/world/render_process.py): images rendered in a child process are
bit-identical to those rendered in-process, under the scene changes faults make too; a camera
reading from it is a record whose image arrives when read; a closed loop gives the same trace
either way; the world starts it only where it can help."""
from __future__ import annotations

import os
import pickle
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np
import pytest
from conftest import PAPER_WORLD

from easpec.harness.experiment import RunOptions, run_experiment
from easpec.harness.loader import load_agent_module
from easpec.runtime.primitives import freeze
from easpec.runtime.values import DeferredRecord, Record
from easpec.runtime.world import scene
from easpec.runtime.world.scene import SceneOptions, World

# compiled before anything renders in this process: z3 aborts ("std::get: wrong index for
# variant") when a spec is first proved after an EGL context was created in the same process
MODULE = load_agent_module("spec")

two_cores = pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="the render process needs a second core")


def _wait_ready(world: World) -> None:
    rp = world._render_process
    assert rp is not None
    deadline = time.monotonic() + 60.0
    while not rp.ready:
        assert time.monotonic() < deadline, "the render process did not start"
        time.sleep(0.01)


@two_cores
def test_images_are_bit_identical_to_rendering_in_process():
    local, remote = World(SceneOptions(render_process=False), PAPER_WORLD), World(SceneOptions(render_process=True), PAPER_WORLD)
    try:
        assert local._render_process is None
        _wait_ready(remote)
        geom = next(n for n in local.truth_names() if local._truth[n][0].kind == "geom")
        readings = {id(local): [], id(remote): []}
        for k in range(12):
            for w in (local, remote):
                for _ in range(40):
                    w.step()
                if k == 3:
                    w.set_visible(geom, False)  # what the faults change: visibility, position, a decoy
                if k == 5:
                    w.set_visible(geom, True)
                    w.set_offset(geom, (0.02, -0.01, 0.0))
                if k == 7 and w.description.faults.decoy is not None:
                    w.set_decoy(w.point(geom) + np.array([0.05, 0.0, 0.0]), 0.02)
                readings[id(w)].extend(cam.read() for cam in w.cameras.values())
        pairs = list(zip(readings[id(local)], readings[id(remote)]))
        assert all(isinstance(b, DeferredRecord) for _, b in pairs)
        for a, b in pairs:
            assert not b["image"].flags.writeable and not b["K"].flags.writeable
            np.testing.assert_array_equal(a["image"], b["image"])
            np.testing.assert_array_equal(a["K"], b["K"])
        # the scene changes show in the pictures (so the comparison above compares something)
        assert len({a["image"].tobytes() for a, _ in pairs}) > len(local.cameras) * 3
    finally:
        local.close()
        remote.close()


def test_a_deferred_record_produces_its_fields_once_and_pickles_as_a_record():
    calls = []

    def produce():
        calls.append(1)
        image = np.zeros((2, 2, 3), dtype=np.uint8)
        image.setflags(write=False)
        return {"image": image, "K": 1.0}

    r = DeferredRecord(produce)
    assert freeze(r) is r and not calls  # freezing does not wait for the image
    assert r.K == 1.0 and r["image"].shape == (2, 2, 3) and sorted(r) == ["K", "image"] and len(r) == 2
    assert len(calls) == 1
    copy = pickle.loads(pickle.dumps(r))
    assert type(copy) is Record and copy.K == 1.0
    with pytest.raises(AttributeError):
        r.K = 2.0


def test_the_world_starts_it_only_when_asked_and_with_a_second_core(monkeypatch):
    w = World(SceneOptions(), PAPER_WORLD)
    assert w._render_process is None  # off unless asked
    w.close()
    monkeypatch.setattr(scene.os, "sched_getaffinity", lambda pid: {0})
    w = World(SceneOptions(render_process=True), PAPER_WORLD)
    assert w._render_process is None  # one core: it would not overlap anything
    w.close()


@two_cores
def test_a_closed_loop_gives_the_same_trace_with_and_without_it():
    module = MODULE
    traces, worlds = [], []

    def started(world, devices):  # the faults hook sees the world first: every frame from the child
        if world._render_process is not None:
            _wait_ready(world)
        worlds.append(world)
        return devices
    cpu = []
    for on in (False, True):
        result = run_experiment(module, RunOptions(behaviour="pb_eol_eih", duration_s=1.0, render_process=on,
                                                   record=("r_{1,2}.^R_x r_{1,2,2}",)), faults=started)
        traces.append(result.trace)
        cpu.append(result.metrics["render_process_cpu_s"])
    assert cpu[0] is None and cpu[1] > 0  # the renderer's CPU over the loop: 26 frames rendered there
    assert worlds[0]._render_process is None and worlds[1]._render_process is None  # closed after the run
    assert len(traces[1]["image/r_{1,2}.^R_x r_{1,2,2}/image"]) == 26  # t = 0, 0.04, ..., 1.0
    assert traces[0].keys() == traces[1].keys()
    for k in traces[0]:
        np.testing.assert_array_equal(traces[0][k], traces[1][k], err_msg=k)


def test_the_framebuffer_of_the_largest_image_gives_the_images_of_the_mjcf_s_own():
    """The world sizes the offscreen framebuffer to its largest camera image (cheaper frames);
    the images are bit for bit those rendered with the MJCF's own framebuffer (1280x960)."""
    import mujoco

    from easpec.runtime.world.render_process import make_renderer

    world = World(SceneOptions(image_width=320, image_height=240, render_process=False), PAPER_WORLD)
    try:
        assert (world.model.vis.global_.offwidth, world.model.vis.global_.offheight) == (320, 240)
        reference = mujoco.MjModel.from_xml_path(str(world.description.mjcf))
        reference.vis.quality.offsamples = 0
        assert (reference.vis.global_.offwidth, reference.vis.global_.offheight) == (1280, 960)
        data = mujoco.MjData(reference)
        for step in range(3):
            world.advance_to(0.2 * (step + 1))
            data.qpos[:] = world.data.qpos
            data.mocap_pos[:], data.mocap_quat[:] = world.data.mocap_pos, world.data.mocap_quat
            mujoco.mj_forward(reference, data)
            big = make_renderer(reference, 320, 240)
            for name, camera in world.cameras.items():
                image = np.asarray(camera.read()["image"])
                big.update_scene(data, camera=world.description.cameras[name].camera)
                assert np.array_equal(image, big.render()), name
            big.close()
    finally:
        world.close()


@two_cores
def test_a_world_starts_with_its_render_process_ready_and_takes_a_child_started_ahead():
    """Starting the child is set-up: the world waits for it (its loop then renders nothing itself),
    and a child started ahead (spec-run does, before compiling the spec) is the one it takes."""
    from easpec.runtime.world import render_process

    render_process.start_ahead()
    spare = render_process._spare
    assert spare is not None
    w = World(SceneOptions(render_process=True), PAPER_WORLD)
    try:
        assert render_process._spare is None and w._render_process._proc is spare.proc
        assert w._render_process.ready  # (without waiting)
        assert w.cameras["R_1_1"]._renderer is None
        w.device("R_1_1").read()["image"]
        assert w.cameras["R_1_1"]._renderer is None  # rendered in the child
    finally:
        w.close()


@two_cores
def test_the_result_pipe_holds_the_frames_outstanding():
    """With the system's 64 KiB the child would block in the middle of an image until the parent
    collected it (the parent then waiting for the rest): the pipe is made to hold the frames that
    may be outstanding, as far as the system allows."""
    import fcntl

    from easpec.runtime.world import render_process

    w = World(SceneOptions(render_process=True), PAPER_WORLD)
    try:
        rp = w._render_process
        needed = render_process._MAX_OUTSTANDING * max(c.width * c.height * 3 for c in w.cameras.values())
        with open("/proc/sys/fs/pipe-max-size") as f:
            allowed = int(f.read())
        assert fcntl.fcntl(rp._res, fcntl.F_GETPIPE_SZ) >= min(needed, allowed)
    finally:
        w.close()


def test_the_child_draws_in_its_own_thread_unless_the_user_says_otherwise(monkeypatch):
    from easpec.runtime.world import render_process

    monkeypatch.delenv("LP_NUM_THREADS", raising=False)
    assert render_process._child_environment()["LP_NUM_THREADS"] == "0"
    monkeypatch.setenv("LP_NUM_THREADS", "3")
    assert render_process._child_environment()["LP_NUM_THREADS"] == "3"
