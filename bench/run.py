#!/usr/bin/env python
"""Benchmarks of easpec: compiler, generated control step vs hand-written, vision, closed loop
(with its memory and trace footprint), runtime scaling, agents in separate processes, the C++ target
against the Python one.  One command:

    python bench/run.py            # full run (several minutes), writes bench/results.json
    python bench/run.py --quick    # smoke-sized, < 60 s (what CI runs)

Every figure is the median over repeated runs in this process (the closed loop: in one child
process pinned to one core, so that its peak RSS is its own), with the quartiles and min/max.
Comparisons (generated / hand-written, growth with the number of agents, ...) are ratios of
medians measured side by side in the same run, their repetitions interleaved.
Options: --out FILE, --no-pin (closed loop on all cores), --profile DIR (pyinstrument profiles
of the control step and of a closed-loop run, if pyinstrument is installed), --only SECTION
(--section realtime: the real-time factor as spec-run gets it, on every core, with CPU times;
--section cpp: spec-run --target python and cpp side by side, per behaviour).

One module per section (compiler_times, control_step, vision_step, closed_loop + footprint,
scaling, realtime, processes, cpp_target), statistics and the table in stats; what is particular to the paper's agent is in
paper.toml (read by paper.py). This file is the driver.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import tempfile
import time
from dataclasses import asdict, dataclass
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import closed_loop
import compiler_times
import control_step
import cpp_target
import numpy as np
import paper
import processes
import realtime
import recording
import scaling
import vision_step
from stats import Table

SECTIONS = ("compiler", "step", "vision", "closed_loop", "scaling", "realtime", "processes", "cpp")


@dataclass(frozen=True)
class Config:
    name: str
    compile_reps: int = 7
    compile_reps_large: int = 2  # for specs of more than 10 agents (1000: parse + check, ~1.5 min each)
    agent_counts: tuple = (1, 10, 100, 1000)
    cli_runs: int = 5
    cli_agent_counts: tuple = (1, 10, 100)  # 1000 files: 1000 compiles, ~2 min a run
    cli_runs_large: int = 2  # for systems of more than 10 agents
    record_s: float = 0.5
    step_reps: int = 400
    vision_reps: int = 200
    vision_sizes: tuple = ((320, 240), (640, 480))
    loop_duration_s: float = 20.0
    loop_reps: int = 3
    loop_behaviours_max: int | None = None  # the first of paper.toml's closed-loop behaviours (None: all)
    trace_lengths_s: tuple = (5.0, 10.0, 20.0)
    loop_in_process: bool = False
    scaling_counts: tuple = (1, 10, 100)
    scaling_windows: int = 2  # 40 ms windows of simulated time per repetition
    scaling_reps: int = 5
    scaling_variants: tuple = ("separate", "merged", "merged_staggered")
    processes_duration_s: float = 20.0
    processes_reps: int = 3
    processes_realtime_s: float = 10.0
    processes_realtime_reps: int = 1
    cpp_duration_s: float = 20.0
    cpp_reps: int = 3
    cpp_behaviours_max: int | None = None  # the first of paper.toml's cpp_behaviours (None: all)


CONFIGS = {
    "full": Config("full"),
    "quick": Config("quick", compile_reps=3, agent_counts=(1, 10), cli_runs=2, cli_agent_counts=(),
                    record_s=0.3, step_reps=100, vision_reps=40, loop_duration_s=1.0, loop_reps=1,
                    trace_lengths_s=(0.5, 1.0), scaling_counts=(1, 10), scaling_windows=1, scaling_reps=3,
                    processes_duration_s=2.0, processes_reps=1, processes_realtime_s=2.0,
                    cpp_duration_s=1.0, cpp_reps=1, cpp_behaviours_max=2),
    # the smallest configuration: what tests/test_bench_smoke.py runs, in-process
    "smoke": Config("smoke", compile_reps=2, agent_counts=(1, 2), cli_runs=1, cli_agent_counts=(),
                    record_s=0.1, step_reps=5, vision_reps=3, vision_sizes=((320, 240),),
                    loop_duration_s=0.2, loop_reps=1, loop_behaviours_max=1,
                    trace_lengths_s=(0.1, 0.2), loop_in_process=True, scaling_counts=(1, 2),
                    scaling_windows=1, scaling_reps=2, scaling_variants=("separate", "merged"),
                    processes_duration_s=0.2, processes_reps=1, processes_realtime_reps=0,
                    cpp_duration_s=0.3, cpp_reps=1, cpp_behaviours_max=1),
}


def _versions() -> dict:
    import cv2
    import mujoco
    import pinocchio

    return {"python": platform.python_version(), "numpy": np.__version__, "opencv": cv2.__version__,
            "mujoco": mujoco.__version__, "pinocchio": pinocchio.__version__,
            "machine": platform.machine(), "cpus": os.cpu_count(), "cores_allowed": len(os.sched_getaffinity(0)),
            "opencv_threads": cv2.getNumThreads()}


def run(config: Config, out: Path | None, pin: bool = True, profile_dir: Path | None = None,
        sections: tuple = SECTIONS, echo: bool = True) -> dict:
    from easpec.harness.loader import load_agent_module

    t_start = time.perf_counter()
    table = Table()
    the_paper = paper.load()
    results: dict = {"config": asdict(config), "versions": _versions(),
                     "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "load_average_at_start": os.getloadavg()}

    def say(msg: str) -> None:
        if echo:
            print(f"[{time.perf_counter() - t_start:6.1f} s] {msg}", file=sys.stderr, flush=True)

    with tempfile.TemporaryDirectory(prefix="easpec-bench-") as tmp:
        if "compiler" in sections:
            say("1 compiler")
            results["compiler"] = compiler_times.bench_compiler(config, table, Path(tmp))
        module = rec = None
        if {"step", "vision", "scaling", "realtime"} & set(sections):
            say(f"recording {config.record_s:g} s of closed loop ({the_paper.behaviour})")
            module = load_agent_module(the_paper.spec)  # the paper's agent alone
            rec = recording.record(module, the_paper.behaviour, config.record_s, (320, 240), the_paper.world())
        if "step" in sections:
            say("2 control step")
            results["step"] = control_step.bench_step(config, module, rec, table)
            if profile_dir is not None:
                control_step.profile_step(module, rec, profile_dir)
        if "vision" in sections:
            say("3 vision")
            recs = {tuple(size): rec if tuple(size) == rec.image_size else
                    recording.record(module, the_paper.behaviour, config.record_s, tuple(size), the_paper.world())
                    for size in config.vision_sizes}
            results["vision"] = vision_step.bench_vision(config, module, recs, table)
        if "closed_loop" in sections:
            say(f"4 closed loop ({config.loop_reps} x {config.loop_duration_s:g} s per behaviour)")
            results["closed_loop"] = closed_loop.bench_closed_loop(config, table, pin,
                                                                   str(profile_dir) if profile_dir else None)
        if "scaling" in sections:
            say("5 runtime scaling")
            results["scaling"] = scaling.bench_scaling(config, rec, table)
        if "realtime" in sections:
            say(f"6 real time ({config.loop_reps} x {config.loop_duration_s:g} s per behaviour, all cores, "
                "a fresh process each)")
            results["realtime"] = realtime.bench_realtime(config, module, rec, table)
        if "processes" in sections:
            say(f"7 processes ({config.processes_reps} x {config.processes_duration_s:g} s, one process and "
                "separate ones)")
            results["processes"] = processes.bench_processes(config, table)
        if "cpp" in sections:
            say(f"8 C++ target ({config.cpp_reps} pair(s) x {config.cpp_duration_s:g} s per behaviour, "
                "--target python and cpp, a spec-run process each)")
            results["cpp"] = cpp_target.bench_cpp_target(config, table)
    results["table"] = table.render()
    results["targets"] = table.targets()
    results["bench_wall_s"] = time.perf_counter() - t_start
    results["load_average_at_end"] = os.getloadavg()
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=1, default=_json_default) + "\n", encoding="utf-8")
    if echo:
        print(results["table"])
        print(f"\n{config.name} benchmark: {results['bench_wall_s']:.1f} s" + (f"; wrote {out}" if out else ""))
    return results


def _json_default(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                allow_abbrev=False)
    p.add_argument("--quick", action="store_true", help="smoke-sized run (< 60 s)")
    p.add_argument("--config", choices=sorted(CONFIGS), help="full (default), quick or smoke")
    p.add_argument("--out", default=str(HERE / "results.json"), help="results file (default bench/results.json)")
    p.add_argument("--no-pin", action="store_true", help="closed loop on all cores instead of one")
    p.add_argument("--profile", metavar="DIR", help="write pyinstrument profiles of the step and the closed loop")
    p.add_argument("--only", "--section", action="append", choices=SECTIONS, dest="only",
                   help="run only these sections (repeatable); --section realtime: the real-time factor on "
                        "every core with the CPU time per simulated second and per-part minima (bench/realtime.py)")
    args = p.parse_args(argv)
    config = CONFIGS[args.config or ("quick" if args.quick else "full")]
    run(config, Path(args.out), pin=not args.no_pin, profile_dir=Path(args.profile) if args.profile else None,
        sections=tuple(args.only) if args.only else SECTIONS)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
