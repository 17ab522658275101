"""The closed loop of the paper's behaviour (paper.toml's ``behaviour``) written by hand: the floor
of a Python implementation of the same work on this machine, against which the generated loop's
real-time factor is read.

What it does per simulated second is what the generated agent a_1 does: the same MuJoCo world and
devices (the arm's drive read and written at the control period, the camera read at its period and
rendered in the render process on the second core), the physics at its timestep, the hand-written
step of c_1 and e_{1,1} (``handwritten.control_step``: the same ops, so the same inverse
kinematics, bounds and workspace limit) at every control period, and the hand-written vision
chain (``handwritten.aggregate``) on each frame. What it leaves out is everything the language
and its runtime add: no scheduler, no buffers or records, no freezing, no monitors, no fallbacks
counted, no trace kept (the error is accumulated as it goes), no timing split. The values move
between the parts with the spec's one-instant delays (a step's outputs are read at the next
instant; a frame taken at one camera tick is aggregated at the next, and its target reaches c_1
at the control step after that), so the loop tracks the ball as the generated one does; its error
is measured from MuJoCo's ground truth as spec-run measures it (the world's [metrics] for the
behaviour: the follower's distance from the target minus the desired offset, after the settle
time). The conveyor is the world's scripted machine (a_1 alone, as ``spec-run spec/a1.spec``):
a_2's steps, about 2 % of the generated loop's time, are not done here.

``python bench/handwritten_loop.py [--duration S]`` prints one run's figures as JSON.
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import json
import math
import resource
import sys
import time
from pathlib import Path
from types import SimpleNamespace

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import handwritten  # noqa: E402
import paper  # noqa: E402


def run(duration_s: float = 20.0, settle_s: float = 2.0, sample_period_s: float = 0.01) -> dict:
    """One closed-loop run of ``duration_s`` simulated seconds; its wall-clock real-time factor,
    CPU times and ground-truth error."""
    import numpy as np

    from easpec.harness.binding import bind
    from easpec.harness.experiment import render_process_wanted
    from easpec.harness.loader import load_agent_module
    from easpec.runtime.world.scene import SceneOptions, World

    the_paper = paper.load()
    module = load_agent_module(the_paper.spec)
    agent = module.AGENT
    description = the_paper.world()
    binding = bind(agent, description, the_paper.behaviour)
    metric = binding.metric
    if metric is None or metric.kind != "tracking":
        raise SystemExit(f"{description.path}: [metrics.{the_paper.behaviour}] must measure tracking for this loop")
    inputs = the_paper.handwritten_fields(agent, "inputs")
    control = the_paper.handwritten_fields(agent, "outputs")["increment"].element
    effector = inputs["encoders"].element
    receptor = inputs["frame"].element
    period_us = agent.element(control).period_us
    if agent.element(effector).period_us != period_us:
        raise SystemExit(f"the hand-written loop steps {agent.element(control).symbol} and "
                         f"{agent.element(effector).symbol} together: their periods must agree")
    camera_period_us = agent.element(receptor).period_us
    arm_slot = paper.link_into(agent, effector)[1]
    camera_slot = paper.link_into(agent, receptor)[1]
    arm_device, camera_device = agent.element(arm_slot).device, agent.element(camera_slot).device
    # the world first: it registers the kinematic models the memory's initialisers load
    world = World(SceneOptions(command_period=dict(binding.command_periods),
                               bound_devices=frozenset({arm_device, camera_device}),
                               render_process=render_process_wanted(duration_s)),  # as spec-run decides
                  description)
    try:
        memory = agent.initial_memory()
        states = {slot: SimpleNamespace(memory=fields, inputs={}, outputs={}) for slot, fields in memory.items()}
        p = handwritten.Params.from_fields({k: ref.read(states) for k, ref in
                                            the_paper.handwritten_fields(agent, "params").items()}, period_us * 1e-6)
        offset = (np.asarray(memory[binding.offset.element][binding.offset.field])[:3, 3] if binding.offset
                  else np.zeros(3))
        arm, camera = world.device(arm_device), world.device(camera_device)
        joints = inputs["joints"].read(states)
        previous = inputs["previous_increment"].read(states)
        increment = pose = commanded = target = frame = None
        errors: list[float] = []
        settle_us, sample_us = int(settle_s * 1e6), int(sample_period_s * 1e6)
        end_us = int(round(duration_s * 1e6))
        frames = lost = steps = 0
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        wall0, cpu0 = time.perf_counter(), time.process_time()
        t_us = 0
        while t_us < end_us:
            if t_us % camera_period_us == 0:  # r_{1,2} aggregates the frame of the last tick; R_{1,2} takes one
                seen = None if frame is None else handwritten.aggregate(p, frame)
                if frame is not None:
                    frames += 1
                    lost += seen is None and t_us >= settle_us
                frame = camera.read()
                next_target = seen
            else:
                next_target = target
            out = handwritten.control_step(p, arm.read(), increment, joints, pose, commanded, target, previous)
            arm.write(out["command"])
            joints, previous = out["joints"], out["previous_increment"]
            increment, pose, commanded, target = out["increment"], out["pose"], out["commanded"], next_target
            steps += 1
            t_us += period_us
            world.advance_to(t_us * 1e-6)
            if t_us % sample_us == 0 and t_us >= settle_us:
                follower = world.pose(metric.follower)
                desired = world.point(metric.target) - follower[:3, :3] @ offset
                errors.append(float(np.linalg.norm(follower[:3, 3] - desired)))
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    finally:
        world.close()
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the render process, exited with the world
    simulated = end_us * 1e-6
    finite = bool(errors) and all(math.isfinite(e) for e in errors)
    return {"behaviour": the_paper.behaviour, "spec": str(the_paper.spec.relative_to(paper.ROOT)),
            "duration_s": round(simulated, 6), "wall_s": wall, "realtime_factor": simulated / wall, "cpu_s": cpu,
            "render_process_cpu_s": (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime),
            "control_steps": steps, "frames": frames, "target_lost_frames": int(lost),
            "rms_error_m": float(np.sqrt(np.mean(np.square(errors)))) if finite else None,
            "max_error_m": max(errors) if finite else None, "cores": len(os.sched_getaffinity(0))}


def main(argv: list[str] | None = None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                 allow_abbrev=False)
    ap.add_argument("--duration", type=float, default=20.0, metavar="S", help="simulated seconds (default 20)")
    args = ap.parse_args(argv)
    if args.duration <= 2.0:
        ap.error(f"--duration {args.duration:g} must be longer than the 2 s settle time")
    print(json.dumps(run(args.duration)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
