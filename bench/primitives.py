#!/usr/bin/env python
"""Timings of the runtime's primitives, measured (never asserted in tests):

    python bench/primitives.py [--reps N] [--out FILE]

- SO(3)/SE(3) (runtime/se3.py): rotation angle, logarithm, exponential, rigid inverse;
- inverse kinematics of every known kinematic model, from the middle of its joint limits to
  poses 2 mm / 2 mrad away (target: median < 0.6 ms; ~0.13 ms on the development machine);
- rendering one camera image of the paper's scene at 320x240 (target: < 25 ms; ~2 ms with EGL).

Each figure is the median of N repetitions (with quartiles); the table goes to stdout, the figures
to --out as JSON. On a shared machine the load average matters: it is recorded too.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:
    sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402
import paper  # noqa: E402

#: what the removed wall-clock asserts of the tests required, now targets of this bench
TARGETS_S = {"inverse_kinematics": 0.6e-3, "render_frame": 25e-3}


def _median_s(fn: Callable[[], object], reps: int) -> dict:
    fn()  # warm-up
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    q1, median, q3 = statistics.quantiles(times, n=4) if reps > 1 else (times[0],) * 3
    return {"median_s": median, "q1_s": q1, "q3_s": q3, "n": reps}


def bench_se3(reps: int) -> dict[str, dict]:
    from easpec.runtime import se3

    rng = np.random.default_rng(0)
    R = se3.exp3(rng.normal(size=3))
    T = se3.pose(R, rng.normal(size=3))
    w = rng.normal(size=3)
    return {
        "se3.rotation_angle": _median_s(lambda: se3.rotation_angle(R), reps),
        "se3.log3": _median_s(lambda: se3.log3(R), reps),
        "se3.exp3": _median_s(lambda: se3.exp3(w), reps),
        "se3.inverse": _median_s(lambda: se3.inverse(T), reps),
    }


def _solver(ik, model, targets: list, q0: np.ndarray) -> Callable[[], object]:
    """One inverse kinematics per call, to the next target (the warm-up call included)."""
    it = iter(targets * 2)
    return lambda: ik(model, next(it), q0)


def bench_inverse_kinematics(reps: int) -> dict[str, dict]:
    from easpec.runtime import se3
    from easpec.runtime.ops import kinematics as kin

    world = paper.load().world()  # the paper's world (beside its spec): its [kinematics] models
    for name, k in world.kinematics.items():
        kin.register_kinematic_model(name, world.mjcf, k.root, k.joints, k.frame)
    out = {}
    rng = np.random.default_rng(4)
    for name in world.kinematics:  # the paper world's, whatever else this process registered
        model = kin.load_kinematic_model(name)
        q0 = (model.lower + model.upper) / 2
        T0 = kin.forward_kinematics(model, q0)
        targets = [T0 @ se3.pose(se3.exp3(rng.normal(size=3) * 0.002), rng.normal(size=3) * 0.002)
                   for _ in range(reps)]
        out[f"inverse_kinematics[{name}]"] = _median_s(_solver(kin.inverse_kinematics, model, targets, q0), reps)
    return out


def bench_render(reps: int, width: int = 320, height: int = 240) -> dict[str, dict]:
    import mujoco

    m = mujoco.MjModel.from_xml_path(str(paper.load().world().mjcf))
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    renderer = mujoco.Renderer(m, height, width)
    cams = list(range(m.ncam))
    k = iter(range(10**9))

    def frame():
        renderer.update_scene(d, camera=cams[next(k) % len(cams)])
        return renderer.render()

    try:
        return {"render_frame": _median_s(frame, reps)}
    finally:
        renderer.close()


def run(reps: int = 300) -> dict:
    figures = {**bench_se3(reps * 10), **bench_inverse_kinematics(reps), **bench_render(max(reps // 10, 2))}
    targets = {}
    for key, fig in figures.items():
        base = key.split("[")[0]
        if base in TARGETS_S:
            targets[key] = {"target_s": TARGETS_S[base], "met": fig["median_s"] < TARGETS_S[base]}
    return {"figures": figures, "targets": targets, "load_average": list(os.getloadavg())}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter,
                                allow_abbrev=False)
    p.add_argument("--reps", type=int, default=300, help="repetitions per figure (se3: 10x, render: 1/10)")
    p.add_argument("--out", help="write the figures as JSON")
    args = p.parse_args(argv)
    results = run(args.reps)
    for key, fig in results["figures"].items():
        target = results["targets"].get(key)
        note = "" if target is None else f"  target < {target['target_s'] * 1e3:g} ms: {'met' if target['met'] else 'MISSED'}"
        print(f"{key:36s} {fig['median_s'] * 1e6:10.2f} us  (q1 {fig['q1_s'] * 1e6:.2f}, q3 {fig['q3_s'] * 1e6:.2f}){note}")
    print(f"load average {results['load_average']}")
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump(results, f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
