#!/usr/bin/env python
"""Section 8, the C++ target against the Python target (issue 23; docs/native.md): ``spec-run SPEC
-b BEHAVIOUR --target python`` and ``--target cpp`` run as a user runs them -- a fresh spec-run
process each, its metrics.json and trace.npz read -- in pairs taken turn about (the order swapped
every pair), per behaviour of paper.toml's ``cpp_behaviours``. Per behaviour:

* the real-time factor of each target (medians) and the ratio cpp / python of each pair (median,
  spread; target >= 1.8): a ratio of runs side by side, what the machine's drift moves least;
* whether the two track alike, from ground truth: the RMS errors (equal within 0.05 mm) and the
  largest difference between the two traces (every float array both have: 0.0 when the targets
  agree bit for bit);
* the waits for the render process's frames of each (metrics.json's ``time_split_s.rendering``)
  and the render process's CPU time over the loop's wall time (``render_process_cpu_s``): near 1,
  the software renderer on the second core, not the controller, bounds the loop (the stand-alone
  camera's frames cost ~2x the eye-in-hand camera's; a run of both renders twice the frames).

``python bench/cpp_target.py`` or ``python bench/run.py --only cpp``. Without a C++ toolchain the
section says why and is skipped.
"""
from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import paper  # noqa: E402
from stats import Table, pair_ratios, summary  # noqa: E402

SEC = "8 C++ target"
TARGETS = ("python", "cpp")
#: the ratio issue 23 asks of the C++ target's real-time factor, and how close the RMS errors must be
RATIO_TARGET = 1.8
RMS_TOLERANCE_M = 5e-5


def spec_run(spec: Path, behaviour: str, target: str, duration_s: float, out: Path) -> dict:
    """One run as a user runs it; its metrics, and its trace's float arrays. RuntimeError with
    spec-run's last words when it fails."""
    settle = min(2.0, duration_s / 2)
    command = [sys.executable, "-m", "easpec.harness.cli", str(spec), "-b", behaviour, "--duration", f"{duration_s:g}",
               "--settle", f"{settle:g}", "--target", target, "--out", str(out), "--no-plot", "--quiet"]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.run(command, capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        raise RuntimeError(f"spec-run --target {target} -b {behaviour} failed (exit {proc.returncode}):\n"
                           f"{proc.stderr.strip()[-2000:]}")
    metrics = json.loads((out / "metrics.json").read_text(encoding="utf-8"))
    with np.load(out / "trace.npz") as z:
        trace = {k: z[k] for k in z.files if z[k].dtype.kind == "f"}
    return {"metrics": metrics, "trace": trace}


def _largest_difference(a: dict, b: dict) -> float:
    """The largest absolute difference between two traces' float arrays of the same key and shape
    (NaN where both are NaN counts as equal); inf when their keys or shapes differ."""
    if a.keys() != b.keys():
        return float("inf")
    worst = 0.0
    for k in a:
        x, y = a[k], b[k]
        if x.shape != y.shape:
            return float("inf")
        both = np.isnan(x) & np.isnan(y)
        if np.any(np.isnan(x) != np.isnan(y)):
            return float("inf")
        if x.size and not both.all():
            worst = max(worst, float(np.max(np.abs(np.where(both, 0.0, x - y)))))
    return worst


def _figures(metrics: dict) -> dict:
    return {k: metrics.get(k) for k in ("realtime_factor", "wall_s", "rms_error_m", "max_error_m", "control_steps",
                                        "frames", "time_split_s", "render_process_cpu_s", "controller_by_element_s")}


def pairs(spec: Path, behaviours: tuple[str, ...], duration_s: float, reps: int) -> dict:
    """``reps`` pairs of runs per behaviour, the targets' order swapped each pair, the behaviours
    taken in turn: per behaviour, each target's runs and the largest trace difference of each pair."""
    runs: dict = {b: {"python": [], "cpp": [], "trace_difference_m": []} for b in behaviours}
    with tempfile.TemporaryDirectory(prefix="easpec-bench-cpp-") as tmp:
        for rep in range(reps):
            for b in behaviours:
                got = {}
                for target in (TARGETS if rep % 2 == 0 else TARGETS[::-1]):
                    got[target] = spec_run(spec, b, target, duration_s, Path(tmp) / f"{b}-{target}")
                    runs[b][target].append(_figures(got[target]["metrics"]))
                runs[b]["trace_difference_m"].append(_largest_difference(got["python"]["trace"], got["cpp"]["trace"]))
    return runs


def bench_cpp_target(cfg, table: Table) -> dict:
    from easpec import native

    the_paper = paper.load()
    if not native.available():
        why = native.why_unavailable().splitlines()[0]
        table.add(SEC, f"skipped: the C++ target cannot be built here ({why})", "")
        return {"skipped": why}
    behaviours = the_paper.cpp_behaviours[:cfg.cpp_behaviours_max]
    runs = pairs(the_paper.spec, behaviours, cfg.cpp_duration_s, cfg.cpp_reps)
    res: dict = {"spec": str(the_paper.spec.relative_to(paper.ROOT)), "duration_s": cfg.cpp_duration_s,
                 "reps": cfg.cpp_reps, "cores": len(os.sched_getaffinity(0)), "behaviours": {}}
    for b, r in runs.items():
        res["behaviours"][b] = _one_behaviour(b, r, table)
    return res


def _one_behaviour(b: str, r: dict, table: Table) -> dict:
    rtf = {t: [x["realtime_factor"] for x in r[t]] for t in TARGETS}
    ratio = pair_ratios(rtf["cpp"], rtf["python"])
    rms = {t: [x["rms_error_m"] for x in r[t]] for t in TARGETS}
    measured = all(v is not None for t in TARGETS for v in rms[t])
    rms_apart = max((abs(p - c) for p, c in zip(rms["python"], rms["cpp"])), default=0.0) if measured else None
    waits = {t: summary([x["time_split_s"].get("rendering", 0.0) for x in r[t]]) for t in TARGETS}
    busy = {t: summary([x["render_process_cpu_s"] / x["wall_s"] for x in r[t] if x.get("render_process_cpu_s")])
            for t in TARGETS}
    out = {"realtime_factor": {t: summary(rtf[t]) for t in TARGETS}, "ratio": ratio,
           "rms_error_m": {t: statistics.median(rms[t]) if measured else None for t in TARGETS},
           "rms_apart_m": rms_apart, "trace_difference_m": max(r["trace_difference_m"]),
           "render_wait_s": waits, "renderer_busy": busy, "runs": {t: r[t] for t in TARGETS}}
    py, cpp = out["realtime_factor"]["python"], out["realtime_factor"]["cpp"]
    table.add(SEC, f"{b}: real-time factor, python / cpp (medians)", f"{py['median']:.2f}x / {cpp['median']:.2f}x",
              f"{py['min']:.2f}-{py['max']:.2f} / {cpp['min']:.2f}-{cpp['max']:.2f}")
    table.add(SEC, f"{b}: cpp / python, per pair", f"{ratio['median']:.2f}",
              f"{ratio['q1']:.2f}-{ratio['q3']:.2f} | {ratio['min']:.2f}-{ratio['max']:.2f}",
              f">= {RATIO_TARGET}", ratio["median"] >= RATIO_TARGET)
    if measured:
        table.add(SEC, f"{b}: RMS error from ground truth, python / cpp",
                  f"{1e3 * out['rms_error_m']['python']:.3f} / {1e3 * out['rms_error_m']['cpp']:.3f} mm",
                  f"largest trace difference {out['trace_difference_m']:.1e} m",
                  f"within {1e3 * RMS_TOLERANCE_M:g} mm", rms_apart <= RMS_TOLERANCE_M)
    table.add(SEC, f"{b}: waits for rendered frames, python / cpp (medians)",
              f"{waits['python']['median']:.2f} / {waits['cpp']['median']:.2f} s", "")
    if busy["python"].get("n") and busy["cpp"].get("n"):
        table.add(SEC, f"{b}: render process's CPU / the loop's wall time, python / cpp (medians)",
                  f"{busy['python']['median']:.2f} / {busy['cpp']['median']:.2f}", "near 1: the renderer bounds the loop")
    return out


def main(argv: list[str] | None = None) -> int:
    import run

    return run.main(["--only", "cpp", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    raise SystemExit(main())
