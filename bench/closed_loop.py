#!/usr/bin/env python
"""Section 4, the closed loop: the paper's behaviours against the simulated world for some
simulated seconds through harness.run_experiment: real-time factor, the time split (physics,
rendering, vision, controller, runtime overhead, logging), peak RSS and trace size
(footprint.py). The runs happen in a child process (this file run as a script) pinned to one
core, so that the peak RSS is its own; in-process for the smoke configuration."""
from __future__ import annotations

import gc
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import footprint
import paper
from stats import Table, summary

SEC = "4 closed loop"


def _vision_timer(total: dict):
    """A step wrapper timing the virtual receptors' functions (vision) into ``total["s"]``."""
    def timed_fn(fn):
        def wrapper(*a, **kw):
            t0 = time.perf_counter()
            try:
                return fn(*a, **kw)
            finally:
                total["s"] += time.perf_counter() - t0
        return wrapper
    return lambda element, name, fn: timed_fn(fn) if element.kind == "virtual_receptor" else fn


def closed_loop(duration_s: float, reps: int, behaviours: tuple, trace_lengths: tuple,
                profile_dir: str | None = None) -> dict:
    """The closed-loop runs (in the child process, or in-process for the smoke config)."""
    from easpec.harness.experiment import RunOptions, run_experiment
    from easpec.harness.loader import load_agent_module

    vision = {"s": 0.0}
    wrapper = _vision_timer(vision)

    def time_vision(scheduler) -> None:
        """The harness times all element functions as "controller": time the virtual receptors'
        (vision) separately, inside that."""
        scheduler.wrap_steps(wrapper)
    the_paper = paper.load()
    module = load_agent_module(the_paper.spec)  # the paper's agent alone (the world's scripted conveyor)
    world = the_paper.world()
    runs: dict[str, list] = {b: [] for b in behaviours}
    for rep in range(reps):
        for b in (behaviours if rep % 2 == 0 else behaviours[::-1]):
            gc.collect()
            reset = footprint.reset_peak_rss()
            vision["s"] = 0.0
            result = run_experiment(module, RunOptions(behaviour=b, duration_s=duration_s, world=world),
                                    on_scheduler=time_vision)
            hwm = footprint.vm_hwm_kb()
            m = result.metrics
            # The harness's split: "controller" = all element functions (vision included), the
            # rest measured; refined here: vision apart, the runtime overhead (scheduler, Records,
            # freezing, the timers) = wall - the rest.
            raw_split = dict(m["time_split_s"])
            split = {"physics": raw_split.get("physics", 0.0),
                     "rendering": raw_split.get("rendering", 0.0),
                     "vision": vision["s"],
                     "controller": raw_split.get("controller", 0.0) - vision["s"],
                     "logging": raw_split.get("logging", 0.0)}
            split["runtime_overhead"] = max(0.0, m["wall_s"] - sum(split.values()))
            runs[b].append({"realtime_factor": m["realtime_factor"], "wall_s": m["wall_s"],
                            "duration_s": m["duration_s"], "time_split_s": {k: round(v, 4) for k, v in split.items()},
                            "harness_time_split_s": raw_split,
                            "peak_rss_kb": hwm, "peak_rss_is_this_run": reset,
                            "rms_error_m": m["rms_error_m"],
                            "trace_bytes": {f"{t:g}": footprint.trace_bytes(result.trace, t) for t in trace_lengths},
                            "control_steps": m["control_steps"], "frames": m["frames"]})
    if profile_dir:  # one more run of each behaviour under the profiler, outside the statistics
        _profile(module, world, behaviours, min(duration_s, 10.0), Path(profile_dir))
    return runs


def _profile(module, world, behaviours: tuple, duration_s: float, out: Path) -> None:
    from easpec.harness.experiment import RunOptions, run_experiment

    try:
        from pyinstrument import Profiler
    except ImportError:
        return
    for b in behaviours:
        profiler = Profiler(interval=0.001)
        profiler.start()
        run_experiment(module, RunOptions(behaviour=b, duration_s=duration_s, world=world))
        profiler.stop()
        out.mkdir(parents=True, exist_ok=True)
        (out / f"profile_loop_{b}.txt").write_text(profiler.output_text(unicode=False, color=False))


def bench_closed_loop(cfg, table: Table, pin: bool, profile_dir: str | None) -> dict:
    behaviours = paper.load().closed_loop_behaviours[:cfg.loop_behaviours_max]
    args = {"duration_s": cfg.loop_duration_s, "reps": cfg.loop_reps, "behaviours": list(behaviours),
            "trace_lengths": list(cfg.trace_lengths_s), "profile_dir": profile_dir}
    cores = None
    if cfg.loop_in_process:
        runs = closed_loop(**args)
    else:
        proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), json.dumps(args),
                               *(["--pin"] if pin else [])], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"closed-loop child failed:\n{proc.stderr[-4000:]}")
        payload = json.loads(proc.stdout.strip().splitlines()[-1])
        runs, cores = payload["runs"], payload["cores"]
    res: dict = {"duration_s": cfg.loop_duration_s, "reps": cfg.loop_reps, "cores": cores,
                 "in_process": cfg.loop_in_process, "behaviours": {}}
    where = f"{cores} core(s)" if cores else "in-process"
    for b, rs in runs.items():
        rtf = summary([r["realtime_factor"] for r in rs])
        split = {k: summary([r["time_split_s"].get(k, 0.0) for r in rs])
                 for k in sorted({k for r in rs for k in r["time_split_s"]})}
        foot = footprint.summarise(rs)
        res["behaviours"][b] = {"realtime_factor": rtf, "wall_s": summary([r["wall_s"] for r in rs]),
                                "time_split_s": split, **foot,
                                "rms_error_m": summary([r["rms_error_m"] for r in rs if r["rms_error_m"] is not None]),
                                "runs": rs}
        table.add(SEC, f"{b} {cfg.loop_duration_s:g} s simulated, real-time factor ({where})",
                  f"{rtf['median']:.2f}x", f"{rtf['q1']:.2f}-{rtf['q3']:.2f} | {rtf['min']:.2f}-{rtf['max']:.2f}",
                  ">= 10x", rtf["median"] >= 10)
        total = sum(split[k]["median"] for k in split)
        for k in ("physics", "rendering", "vision", "controller", "runtime_overhead", "logging"):
            if k in split:
                table.add(SEC, f"{b} time: {k}", f"{split[k]['median']:.3f} s",
                          f"{100 * split[k]['median'] / total:.1f} % of wall" if total else "")
        footprint.add_rows(table, SEC, b, foot)
    return res


def _child(argv: list[str]) -> None:
    """The closed-loop runs in this process: ``closed_loop.py ARGS_JSON [--pin]``; prints JSON."""
    cores = len(os.sched_getaffinity(0))
    if "--pin" in argv:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # before any library starts threads
        cores = 1
    args = json.loads(argv[0])
    runs = closed_loop(args["duration_s"], args["reps"], tuple(args["behaviours"]), tuple(args["trace_lengths"]),
                       args.get("profile_dir"))
    print(json.dumps({"runs": runs, "cores": cores}))


if __name__ == "__main__":
    os.environ.setdefault("MUJOCO_GL", "egl")
    _child(sys.argv[1:])
