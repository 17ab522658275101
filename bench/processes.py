#!/usr/bin/env python
"""Section 6, agents in separate OS processes (spec-run --processes, docs/processes.md): the
paper's behaviour for some simulated seconds in one process and with each agent's virtual
elements in a process of its own (buffers over Zenoh on loopback, lock step), the runs
interleaved: real-time factor of each, the per-message latency measured over Zenoh (half of a
round trip less the remote compute, median and p99), the CPU time spent (this process's for one
process, startup included; the world process's and the agent processes' over the loop, as
metrics.json reports them) and whether the traces are identical bit for bit; then runs paced to the wall clock (--realtime), with the latency measured in that mode.
All processes share the machine's cores (no pinning: the point is using more than one)."""
from __future__ import annotations

import os
import time

import paper
from stats import Table, summary

SEC = "6 processes"


def bench_processes(cfg, table: Table) -> dict:
    from easpec.harness.experiment import RunOptions, run_experiment
    from easpec.harness.loader import load_agent_module
    from easpec.harness.processes import ProcessOptions

    try:
        import zenoh  # noqa: F401
    except ImportError:
        table.add(SEC, "skipped: eclipse-zenoh is not installed (pip install -e '.[processes]')", "")
        return {"skipped": "eclipse-zenoh is not installed"}
    the_paper = paper.load()
    folder = str(the_paper.spec_folder)
    module = load_agent_module(folder)
    world = the_paper.world()
    b = the_paper.behaviour
    runs: dict[str, list] = {"single": [], "processes": [], "realtime": []}
    identical = []
    for rep in range(cfg.processes_reps):
        order = ("single", "processes") if rep % 2 == 0 else ("processes", "single")
        traces = {}
        for variant in order:
            options = RunOptions(behaviour=b, duration_s=cfg.processes_duration_s, world=world,
                                 settle_s=min(2.0, cfg.processes_duration_s / 2),
                                 processes=ProcessOptions(folder) if variant == "processes" else None)
            cpu0 = time.process_time()
            result = run_experiment(module, options)
            cpu = time.process_time() - cpu0  # this process's (the world's), startup included
            traces[variant] = result.trace
            runs[variant].append({**_figures(result.metrics), "this_process_cpu_s": round(cpu, 3)})
        a, s = traces["single"], traces["processes"]
        identical.append(set(a) == set(s) and all(a[k].tobytes() == s[k].tobytes() for k in a))
    for _ in range(cfg.processes_realtime_reps):
        options = RunOptions(behaviour=b, duration_s=cfg.processes_realtime_s, world=world, realtime=True,
                             settle_s=min(2.0, cfg.processes_realtime_s / 2), processes=ProcessOptions(folder))
        runs["realtime"].append(_figures(run_experiment(module, options).metrics))
    res: dict = {"behaviour": b, "duration_s": cfg.processes_duration_s, "reps": cfg.processes_reps,
                 "cores": len(os.sched_getaffinity(0)), "identical_traces": identical, "runs": runs}
    cores = res["cores"]
    for variant in ("single", "processes"):
        rtf = summary([r["realtime_factor"] for r in runs[variant]])
        res[f"{variant}_realtime_factor"] = rtf
        what = "one process" if variant == "single" else "agents in separate processes"
        table.add(SEC, f"{b} {cfg.processes_duration_s:g} s, {what}: real-time factor ({cores} cores)",
                  f"{rtf['median']:.2f}x", f"{rtf['min']:.2f}-{rtf['max']:.2f}",
                  ">= 1x" if variant == "processes" else "", rtf["median"] >= 1 if variant == "processes" else None)
    if runs["processes"]:
        world = summary([r["world_cpu_s"] for r in runs["processes"]])
        procs = summary([r["processes_cpu_s"] for r in runs["processes"]])
        single = summary([r["this_process_cpu_s"] for r in runs["single"]])
        waited = summary([r["waited_s"] for r in runs["processes"]])
        res["cpu_s"] = {"single_process": single, "world": world, "processes": procs, "world_waited": waited}
        table.add(SEC, "CPU s per simulated s: one process (whole run) / world process (loop) + agent processes",
                  f"{single['median'] / cfg.processes_duration_s:.2f} / {world['median'] / cfg.processes_duration_s:.2f}"
                  f" + {procs['median'] / cfg.processes_duration_s:.2f} s",
                  f"world waited {waited['median']:.1f} s of the run")
    for variant in ("processes", "realtime"):
        if not runs[variant]:
            continue
        med = summary([r["latency_median_ms"] for r in runs[variant]])
        p99 = summary([r["latency_p99_ms"] for r in runs[variant]])
        rtt = summary([r["round_trip_median_ms"] for r in runs[variant]])
        res[f"{variant}_latency_ms"] = {"median": med, "p99": p99, "round_trip_median": rtt}
        mode = "lock step" if variant == "processes" else "--realtime"
        table.add(SEC, f"per-message latency over Zenoh ({mode}): median / p99",
                  f"{med['median']:.3f} / {p99['median']:.3f} ms", f"round trip {rtt['median']:.3f} ms")
    if runs["realtime"]:
        late = [r["late_events"] for r in runs["realtime"]]
        table.add(SEC, f"--realtime {cfg.processes_realtime_s:g} s: events later than the wall clock by > 1 ms",
                  f"{max(late)}", f"max lag {max(r['max_lag_ms'] for r in runs['realtime']):.1f} ms")
    table.add(SEC, "trace with --processes identical to one process", f"{sum(identical)} of {len(identical)}",
              "", "all", all(identical))
    return res


def _figures(m: dict) -> dict:
    out = {"realtime_factor": m["realtime_factor"], "wall_s": m["wall_s"], "rms_error_m": m["rms_error_m"]}
    p = m.get("processes")
    if p is not None:
        lat = p["message_latency_ms"] or {"median": float("nan"), "p99": float("nan")}
        rtts = [q["round_trip_ms"]["median"] for q in p["processes"] if q["round_trip_ms"]]
        out.update(latency_median_ms=lat["median"], latency_p99_ms=lat["p99"],
                   round_trip_median_ms=max(rtts) if rtts else float("nan"),
                   world_cpu_s=p.get("world_cpu_s") or float("nan"), processes_cpu_s=p.get("processes_cpu_s", 0.0),
                   waited_s=sum(q.get("waited_s", 0.0) for q in p["processes"]),
                   processes=[{"name": q["name"], "steps": q["steps"], "results_messages": q.get("results_messages"),
                               "round_trip_ms": q["round_trip_ms"], "compute_ms": q["compute_ms"],
                               "cpu_s": (q.get("reported") or {}).get("cpu_s")} for q in p["processes"]],
                   lost=p["lost"])
    if "realtime" in m:
        out.update(late_events=m["realtime"]["late_events"], max_lag_ms=m["realtime"]["max_lag_ms"])
    return out
