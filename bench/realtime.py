#!/usr/bin/env python
"""Section 6, real time: the closed loop as spec-run runs it, on every core the machine gives (the
cameras rendered in the render process on a second core), each repetition in a fresh process.

Per behaviour of paper.toml's closed_loop_behaviours, the median over the repetitions of

* the wall-clock real-time factor (target >= 10 on 2 cores; meaningless on a loaded machine),
* CPU time per simulated second: of the simulating process (process_time over the run) and of
  the render process (its rusage, once it has exited) -- what a loaded machine does not inflate
  much, and what bounds the real-time factor on an idle one: max(simulating, rendering) when the
  two overlap,
* the harness's split of the loop's wall time into parts (physics, rendering, controller with
  vision inside, logging, runtime overhead = the rest), per simulated second,

the same for the loop written by hand (handwritten_loop.py: paper.toml's behaviour of the paper's
agent alone, no scheduler, records, monitors or trace) and for the generated loop of that agent
alone, in the same rotation -- the floor of a Python implementation of the same work, and how far
the generated loop is from it -- and, per part, microbenchmarks: the minimum over many repetitions
of one call (robust to other processes; the control steps' calls taken turn about), times the
calls per simulated second. ``python bench/realtime.py [--reps N]
[--duration S] [--out FILE]`` or ``python bench/run.py --only realtime``.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import handwritten_loop  # noqa: E402
import paper  # noqa: E402
from stats import Table, summary  # noqa: E402

SEC = "6 real time"


def _one_run(behaviour: str, duration_s: float, render_process: bool | None, alone: bool = False,
             native: bool = False) -> dict:
    """One closed-loop run in this process (the child's work): of the spec folder (every agent,
    as ``spec-run spec/``) or, ``alone``, of the paper's spec file alone (as the loop by hand);
    ``native``: with the steps the C++ target covers computed in C++ (``spec-run --native``)."""
    import resource

    from easpec.harness.experiment import RunOptions, run_experiment
    from easpec.harness.loader import load_agent_module

    the_paper = paper.load()
    module = load_agent_module(the_paper.spec if alone else the_paper.spec_folder)
    world = the_paper.world()
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    c0 = time.process_time()
    extra: dict = {} if render_process is None else {"render_process": render_process}
    if native:
        from easpec.harness.native import build_native

        extra["native"] = build_native(the_paper.spec if alone else the_paper.spec_folder)
    result = run_experiment(module, RunOptions(behaviour=behaviour, duration_s=duration_s, world=world, **extra))
    cpu = time.process_time() - c0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the render process, exited with the world
    m = result.metrics
    return {"realtime_factor": m["realtime_factor"], "wall_s": m["wall_s"], "duration_s": m["duration_s"],
            "cpu_s": cpu, "render_process_cpu_s": (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime),
            "time_split_s": m["time_split_s"], "rms_error_m": m["rms_error_m"], "max_error_m": m["max_error_m"],
            "cores": len(os.sched_getaffinity(0))}


#: the keys of the hand-written loop's runs (handwritten_loop.py) and of the generated loop of the
#: same agent alone, among the behaviours'
BY_HAND = "by hand"
ALONE = "generated, alone"
#: the generated loop of the spec folder with the C++ steps (spec-run --native), paper.toml's behaviour
NATIVE = "generated, --native"


def _hand_run(duration_s: float) -> dict:
    return handwritten_loop.run(duration_s, settle_s=min(2.0, 0.5 * duration_s))


def closed_loop_runs(behaviours: tuple, duration_s: float, reps: int, render_process: bool | None = None,
                     by_hand: bool = False) -> dict:
    """``reps`` runs of each behaviour (and, ``by_hand``, of the hand-written loop and of the
    generated one of the same agent alone, keys :data:`BY_HAND`, :data:`ALONE`), each in a fresh
    process, interleaved."""
    order = tuple(behaviours) + ((BY_HAND, ALONE, NATIVE) if by_hand else ())
    runs: dict[str, list] = {b: [] for b in order}
    for rep in range(reps):
        for b in (order if rep % 2 == 0 else order[::-1]):
            args = json.dumps({"behaviour": b, "duration_s": duration_s, "render_process": render_process})
            proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", args],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                raise RuntimeError(f"real-time child failed:\n{proc.stderr[-4000:]}")
            runs[b].append(json.loads(proc.stdout.strip().splitlines()[-1]))
    return runs


# ---- microbenchmarks: min of single calls ---------------------------------------------------------
def tmin(fn, reps: int, prepare=None) -> float:
    """The shortest of ``reps`` single calls of ``fn`` (s), each after ``prepare()`` (untimed)."""
    clock = time.perf_counter_ns
    best = 1 << 62
    for _ in range(reps):
        if prepare is not None:
            prepare()
        t0 = clock()
        fn()
        t1 = clock()
        best = min(best, t1 - t0)
    return best * 1e-9


def tmin_interleaved(calls: dict, reps: int) -> dict:
    """:func:`tmin` of several (fn, prepare) at once, their single calls taken turn about, so that
    every minimum is taken over the same stretch of the machine's time (one after the other, a
    busier minute for one than for the other moved their ratio from 1.0 to 1.8)."""
    clock = time.perf_counter_ns
    best = {k: 1 << 62 for k in calls}
    order = list(calls.items())
    for rep in range(reps):
        for name, (fn, prepare) in (order if rep % 2 == 0 else order[::-1]):
            prepare()
            t0 = clock()
            fn()
            t1 = clock()
            if t1 - t0 < best[name]:
                best[name] = t1 - t0
    return {k: v * 1e-9 for k, v in best.items()}


def microbenchmarks(module, rec, reps: int) -> dict:
    """Per part: the shortest call (s) and the calls per simulated second of the recorded behaviour."""
    import control_step

    from easpec.runtime.world.scene import World

    out: dict = {}
    gen, hand = control_step.GeneratedStep(module, rec, False), control_step.HandStep(module, rec, False)
    stub = control_step.StubbedStep(module, rec)
    sched = gen.sched
    period = max(sched.elements[s].instance.period_us for s in gen.slots) * 1e-6
    steps = tmin_interleaved({"control step, generated (Scheduler.tick)": (gen.run, gen.prepare),
                              "control step, hand-written": (hand.run, hand.prepare),
                              "of which the runtime alone (stub functions)": (stub.run, stub.prepare)}, reps)
    out.update({k: (t, 1.0 / period) for k, t in steps.items()})
    world = World(recording_scene_options(rec), paper.load().world())
    try:
        drives = list(world.drives.values())
        step_s = world.timestep
        out["physics: World.step"] = (tmin(world.step, reps), 1.0 / step_s)
        for d in drives:
            cmd = d.read()
            out[f"physics: {d.name} read + write"] = (tmin(lambda d=d, cmd=cmd: d.write(d.read()), reps), 1.0 / period)
        active = [v.instance.device for v in sched.elements.values()
                  if v.kind == "real_receptor" and not v.idle]
        for name in active:
            cam = world.device(name)
            fps = 1e6 / next(v.instance.period_us for v in sched.elements.values() if v.instance.device == name)
            out[f"rendering: {name} frame {cam.width}x{cam.height} in-process"] = (
                tmin(lambda cam=cam: cam.read()["image"], max(20, reps // 50)), fps)
    finally:
        world.close()
    return out


def recording_scene_options(rec):
    from easpec.runtime.world.scene import SceneOptions

    return SceneOptions(image_width=rec.image_size[0], image_height=rec.image_size[1])


def bench_realtime(cfg, module, rec, table: Table) -> dict:
    behaviours = tuple(paper.load().closed_loop_behaviours[:cfg.loop_behaviours_max])
    res: dict = {"duration_s": cfg.loop_duration_s, "reps": cfg.loop_reps, "behaviours": {}}
    if cfg.loop_in_process:  # the smoke configuration: one short run here, no child processes
        runs = {b: [_one_run(b, cfg.loop_duration_s, None)] for b in behaviours}
        runs[BY_HAND] = [_hand_run(cfg.loop_duration_s)]
        runs[ALONE] = [_one_run(paper.load().behaviour, cfg.loop_duration_s, None, alone=True)]
        runs[NATIVE] = [_one_run(paper.load().behaviour, cfg.loop_duration_s, None, native=True)]
    else:
        runs = closed_loop_runs(behaviours, cfg.loop_duration_s, cfg.loop_reps, by_hand=True)
    hand_runs, alone_runs = runs.pop(BY_HAND), runs.pop(ALONE)
    native_runs = runs.pop(NATIVE)
    for b, rs in runs.items():
        sim = [r["duration_s"] for r in rs]
        rtf = summary([r["realtime_factor"] for r in rs])
        cpu = summary([1e3 * r["cpu_s"] / s for r, s in zip(rs, sim)])
        rcpu = summary([1e3 * r["render_process_cpu_s"] / s for r, s in zip(rs, sim)])
        parts = sorted({k for r in rs for k in r["time_split_s"]})
        split = {k: summary([1e3 * r["time_split_s"].get(k, 0.0) / s for r, s in zip(rs, sim)]) for k in parts}
        res["behaviours"][b] = {"realtime_factor": rtf, "cpu_ms_per_s": cpu, "render_process_cpu_ms_per_s": rcpu,
                                "wall_split_ms_per_s": split, "runs": rs}
        where = f"{rs[0]['cores']} core(s)"
        table.add(SEC, f"{b} {cfg.loop_duration_s:g} s simulated, real-time factor ({where}, wall)",
                  f"{rtf['median']:.2f}x", f"{rtf['q1']:.2f}-{rtf['q3']:.2f} | {rtf['min']:.2f}-{rtf['max']:.2f}",
                  ">= 10x", rtf["median"] >= 10)
        table.add(SEC, f"{b} CPU per simulated second: simulating process", f"{cpu['median']:.0f} ms",
                  f"{cpu['min']:.0f}-{cpu['max']:.0f}")
        table.add(SEC, f"{b} CPU per simulated second: render process", f"{rcpu['median']:.0f} ms",
                  f"{rcpu['min']:.0f}-{rcpu['max']:.0f}")
        bound = max(cpu["median"], rcpu["median"])
        table.add(SEC, f"{b} real-time factor the CPU times allow (1000 / max of the two)",
                  f"{1000.0 / bound:.1f}x" if bound else "-", "")
        for k in parts:
            table.add(SEC, f"{b} wall per simulated second: {k}", f"{split[k]['median']:.1f} ms",
                      f"{split[k]['min']:.1f}-{split[k]['max']:.1f}")
    _table_by_hand(res, hand_runs, alone_runs, table)
    _table_native(res, native_runs, table)
    if rec is not None:
        micro = microbenchmarks(module, rec, cfg.step_reps * 5)
        res["microbenchmarks"] = {k: {"min_s": t, "per_simulated_s": n, "ms_per_simulated_s": 1e3 * t * n}
                                  for k, (t, n) in micro.items()}
        for k, (t, n) in micro.items():
            table.add(SEC, f"min {k}", f"{t * 1e6:.1f} us", f"x {n:g}/s = {1e3 * t * n:.1f} ms per simulated s")
        g, h = micro["control step, generated (Scheduler.tick)"][0], micro["control step, hand-written"][0]
        res["step_ratio_of_minima"] = g / h
        table.add(SEC, "control step generated / hand-written (ratio of minima)", f"{g / h:.2f}", "", "<= 1.1",
                  g / h <= 1.1)
    return res


def _table_native(res: dict, rs: list[dict], table: Table) -> None:
    """The spec folder's loop with the C++ steps (spec-run --native), as its Python twin is given."""
    b = paper.load().behaviour
    rtf = summary([r["realtime_factor"] for r in rs])
    cpu = summary([1e3 * r["cpu_s"] / r["duration_s"] for r in rs])
    res["native"] = {"behaviour": b, "realtime_factor": rtf, "cpu_ms_per_s": cpu, "runs": rs}
    table.add(SEC, f"{b} --native (the C++ target's steps), real-time factor", f"{rtf['median']:.2f}x",
              f"{rtf['q1']:.2f}-{rtf['q3']:.2f} | {rtf['min']:.2f}-{rtf['max']:.2f}", ">= 10x", rtf["median"] >= 10)
    table.add(SEC, f"{b} --native: CPU per simulated second, simulating process", f"{cpu['median']:.0f} ms", "")


def _table_by_hand(res: dict, rs: list[dict], alone: list[dict], table: Table) -> None:
    """The hand-written loop's figures, and the generated loop of the same agent alone against it."""
    b = rs[0]["behaviour"]
    rtf = summary([r["realtime_factor"] for r in rs])
    cpu = summary([1e3 * r["cpu_s"] / r["duration_s"] for r in rs])
    rcpu = summary([1e3 * r["render_process_cpu_s"] / r["duration_s"] for r in rs])
    gen = summary([r["realtime_factor"] for r in alone])
    gen_cpu = summary([1e3 * r["cpu_s"] / r["duration_s"] for r in alone])
    rms = [r["rms_error_m"] for r in rs]
    res["by_hand"] = {"behaviour": b, "spec": rs[0]["spec"], "realtime_factor": rtf, "cpu_ms_per_s": cpu,
                      "render_process_cpu_ms_per_s": rcpu, "runs": rs,
                      "generated_alone": {"realtime_factor": gen, "cpu_ms_per_s": gen_cpu, "runs": alone},
                      "ratio": rtf["median"] / gen["median"]}
    spec = rs[0]["spec"]
    table.add(SEC, f"{b} by hand ({spec} alone; no scheduler, records, monitors or trace), real-time factor",
              f"{rtf['median']:.2f}x", f"{rtf['q1']:.2f}-{rtf['q3']:.2f} | {rtf['min']:.2f}-{rtf['max']:.2f}")
    table.add(SEC, f"{b} by hand: CPU per simulated second, simulating / render process",
              f"{cpu['median']:.0f} / {rcpu['median']:.0f} ms", "")
    if all(v is not None for v in rms):
        table.add(SEC, f"{b} by hand: RMS error (ground truth)", f"{1e3 * statistics.median(rms):.2f} mm", "")
    table.add(SEC, f"{b} generated, {spec} alone (as spec-run runs it), real-time factor",
              f"{gen['median']:.2f}x", f"{gen['q1']:.2f}-{gen['q3']:.2f} | {gen['min']:.2f}-{gen['max']:.2f}")
    table.add(SEC, f"{b} generated, {spec} alone: CPU per simulated second, simulating process",
              f"{gen_cpu['median']:.0f} ms", "")
    table.add(SEC, f"{b} real-time factor by hand / generated, {spec} alone (medians)",
              f"{res['by_hand']['ratio']:.2f}", "")


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                allow_abbrev=False)
    p.add_argument("--child", metavar="JSON", help=argparse.SUPPRESS)
    args, rest = p.parse_known_args(argv)
    if args.child:
        a = json.loads(args.child)
        if a["behaviour"] == BY_HAND:
            print(json.dumps(_hand_run(a["duration_s"])))
        elif a["behaviour"] == ALONE:
            print(json.dumps(_one_run(paper.load().behaviour, a["duration_s"], a.get("render_process"), alone=True)))
        elif a["behaviour"] == NATIVE:
            print(json.dumps(_one_run(paper.load().behaviour, a["duration_s"], a.get("render_process"), native=True)))
        else:
            print(json.dumps(_one_run(a["behaviour"], a["duration_s"], a.get("render_process"))))
        return 0
    import run

    return run.main(["--only", "realtime", *rest])


if __name__ == "__main__":
    raise SystemExit(main())
