"""Section 2, the control step: one tick of the running behaviour's control step (the control
subsystem and the virtual effectors it feeds; with vision, the virtual receptor it reads) through
the generated module and ``Scheduler.tick``, on inputs recorded from a short closed-loop run and
replayed by test doubles; against the same mathematics written by hand (handwritten.py), checked
to compute the same values. Also split: the generated functions alone, the runtime alone."""
from __future__ import annotations

import gc
import sys
from pathlib import Path
from typing import Callable

import handwritten
import paper
import recording
from stats import Table, fmt_ratio, fmt_t, interleaved, pair_ratios, ratio, summary

FAR_US = 1 << 62
SEC = "2 control step"


def _scheduler(module, rec: recording.Recording):
    from easpec.runtime.scheduler import Scheduler

    return Scheduler(module.AGENT, rec.behaviour, recording.replay_devices(rec))


def _records(inputs, memory):
    from easpec.runtime.values import Record

    return Record(dict(inputs)), Record(dict(memory))


class GeneratedStep:
    """One tick of the step's elements through the generated module and Scheduler.tick (compute,
    commit, transport), driven by replaying test doubles; every repetition starts from the
    recorded snapshot (restored outside the timing)."""

    def __init__(self, module, rec: recording.Recording, vision: bool) -> None:
        self.rec = rec
        self.sched = _scheduler(module, rec)
        self.slots = paper.step_elements(self.sched, vision)
        self.now = rec.time_us
        self.sched.set_next_ticks({s: FAR_US if s not in self.slots else self.now for s in self.sched.elements})

    def prepare(self) -> None:
        for slot in self.slots:
            recording.restore(self.sched, self.rec, slot, fresh_values=True)
        self.sched.set_next_ticks({s: self.now for s in self.slots})

    def run(self) -> list[str]:
        return self.sched.tick()

    def written(self, outputs: dict[str, paper.FieldRef]) -> dict:
        """What the tick wrote, by the hand-written step's names (of the elements that ran)."""
        return {name: ref.read(self.sched.elements) for name, ref in outputs.items() if ref.element in self.slots}


def _constant_step(result: tuple) -> Callable:
    return lambda *_: result


class StubbedStep(GeneratedStep):
    """The runtime alone: the same tick with every element function replaced by one returning
    the values the real function computes from the snapshot."""

    def __init__(self, module, rec, vision: bool = False) -> None:
        super().__init__(module, rec, vision)
        self.prepare()

        def stub(element, name, fn):
            if element.slot not in self.slots:
                return fn
            x, m = _records(element.inputs, element.memory)
            return _constant_step(paper.call(fn, x, m, paper.context(element.instance.period_us * 1e-6)))
        self.sched.wrap_steps(stub)


class FunctionsOnly:
    """The generated functions alone, called on Records of the snapshot (no scheduler); the
    inputs and the memory the functions write as new objects at each repetition (GeneratedStep)."""

    def __init__(self, module, rec, vision: bool = False) -> None:
        sched = _scheduler(module, rec)
        slots = paper.step_elements(sched, vision)
        self.steps: list = []
        self.calls: list = []

        def collect(element, name, fn):
            if element.slot in slots:
                snap = rec.elements[element.slot]
                written = {f for info in element.instance.definition.functions.values() for f in info.memory}
                self.steps.append((fn, snap, written, paper.context(element.instance.period_us * 1e-6)))
            return fn
        sched.wrap_steps(collect)
        self.prepare()

    def prepare(self) -> None:
        from easpec.runtime.primitives import freeze

        self.calls = []
        for fn, snap, written, ctx in self.steps:
            memory = {k: freeze(recording.fresh(v)) if k in written else v for k, v in snap.memory.items()}
            x, m = _records({k: freeze(recording.fresh(v)) for k, v in snap.inputs.items()}, memory)
            self.calls.append((fn, x, m, ctx))

    def run(self) -> None:
        for fn, x, m, ctx in self.calls:
            paper.call(fn, x, m, ctx)


class HandStep:
    """bench/handwritten.py on the recorded snapshot, its arguments named in paper.toml."""

    def __init__(self, module, rec: recording.Recording, vision: bool) -> None:
        self.p, self.recorded, self.frame = hand_arguments(paper.load(), module.AGENT, rec)
        self.args = self.recorded
        self.vision = vision
        self.out: dict = {}

    def prepare(self) -> None:
        """Its arguments (the step's inputs and the memory it writes) as new objects, as the
        generated step's are (GeneratedStep.prepare)."""
        self.args = {k: recording.fresh(v) for k, v in self.recorded.items()}

    def run(self) -> None:
        self.out = handwritten.control_step(self.p, **self.args)
        if self.vision:
            self.out["target"] = handwritten.aggregate(self.p, self.frame)


def hand_arguments(p: paper.Paper, agent, rec: recording.Recording) -> tuple[handwritten.Params, dict, dict]:
    """(constants, step arguments, camera frame) of the hand-written step from the recording."""
    params = {k: ref.read(rec.elements) for k, ref in p.handwritten_fields(agent, "params").items()}
    inputs = {k: ref.read(rec.elements) for k, ref in p.handwritten_fields(agent, "inputs").items()}
    control = p.handwritten_fields(agent, "outputs")["increment"].element  # the control subsystem
    period = agent.element(control).period_us * 1e-6
    frame = inputs.pop("frame")
    return handwritten.Params.from_fields(params, period), inputs, frame


def _label(sched, slots: tuple[str, ...]) -> str:
    return " + ".join(sched.elements[s].symbol for s in slots)


def bench_step(cfg, module, rec: recording.Recording, table: Table) -> dict:
    p = paper.load()
    outputs = p.handwritten_fields(module.AGENT, "outputs")
    res: dict = {"recorded_at_s": rec.time_us * 1e-6, "behaviour": rec.behaviour}
    gen, genv = GeneratedStep(module, rec, False), GeneratedStep(module, rec, True)
    hand, handv = HandStep(module, rec, False), HandStep(module, rec, True)
    # the hand-written step must compute what the generated one writes
    checks = {}
    for g, h, key in ((gen, hand, "control_step"), (genv, handv, "control_step+vision")):
        g.prepare()
        ran = g.run()
        h.prepare()
        h.run()
        wrote = g.written(outputs)
        checks[key] = {"elements": list(g.slots), "ran": ran, "compared": sorted(wrote),
                       "outputs_match": all(recording.same_value(wrote[k], h.out[k], 1e-12) for k in wrote)}
    res["checks"] = checks

    gc.collect()
    cpu: dict = {}
    s = interleaved({"generated": gen, "handwritten": hand,
                     "generated+vision": genv, "handwritten+vision": handv,
                     "functions_only": FunctionsOnly(module, rec),
                     "runtime_only": StubbedStep(module, rec)}, cfg.step_reps, cpu=cpu)
    st = {k: summary(v) for k, v in s.items()}
    period_s = max(gen.sched.elements[slot].instance.period_us for slot in gen.slots) * 1e-6
    res["samples"] = st
    res["cpu_samples"] = {k: summary(v) for k, v in cpu.items()}
    res["cpu_ratio"] = pair_ratios(cpu["generated"], cpu["handwritten"])
    res["period_s"] = period_s
    res["cpu_period_fraction"] = res["cpu_samples"]["generated"]["median"] / period_s
    res["ratio"] = pair_ratios(s["generated"], s["handwritten"])
    res["ratio_with_vision"] = pair_ratios(s["generated+vision"], s["handwritten+vision"])
    res["ratio_of_medians"] = {"control_step": ratio(st["generated"], st["handwritten"]),
                               "with_vision": ratio(st["generated+vision"], st["handwritten+vision"])}
    res["period_fraction"] = st["generated"]["median"] / period_s
    step, stepv = _label(gen.sched, gen.slots), _label(genv.sched, genv.slots)
    for k, label in (("generated", f"generated {step} (Scheduler.tick)"),
                     ("handwritten", f"hand-written {step}"),
                     ("generated+vision", f"generated {stepv}"),
                     ("handwritten+vision", f"hand-written {stepv}"),
                     ("functions_only", f"of generated {step}: the functions alone"),
                     ("runtime_only", f"of generated {step}: the runtime alone (stub functions)")):
        v, spread = fmt_t(st[k], "us")
        table.add(SEC, label, v, spread)
    for key, label in (("ratio", "ratio generated / hand-written"),
                       ("ratio_with_vision", "ratio with vision")):
        v, spread = fmt_ratio(res[key])
        table.add(SEC, label, v, spread, "<= 1.5", res[key]["median"] <= 1.5)
    table.add(SEC, f"generated {step} / {period_s * 1e3:g} ms period", f"{100 * res['period_fraction']:.1f} %", "",
              "< 10 %", res["period_fraction"] < 0.10)
    v, spread = fmt_t(res["cpu_samples"]["generated"], "us")
    table.add(SEC, "  the same in CPU time of the thread", v, spread)
    v, spread = fmt_ratio(res["cpu_ratio"])
    table.add(SEC, "  ratio generated / hand-written in CPU time", v, spread)
    same = all(c["outputs_match"] for c in checks.values())
    table.add(SEC, "hand-written computes the same values", str(same), "", "True", same)
    return res


def profile_step(module, rec: recording.Recording, out_dir: Path, reps: int = 2000) -> None:
    """pyinstrument profiles of the generated step, without and with vision."""
    try:
        from pyinstrument import Profiler
    except ImportError:
        print("bench: --profile needs pyinstrument (pip install pyinstrument)", file=sys.stderr)
        return
    out_dir.mkdir(parents=True, exist_ok=True)
    for vision, name in ((False, "profile_step.txt"), (True, "profile_step_vision.txt")):
        g = GeneratedStep(module, rec, vision)
        prof = Profiler(interval=0.0001)
        prof.start()
        for _ in range(reps // 4 if vision else reps):
            g.prepare()
            g.run()
        prof.stop()
        (out_dir / name).write_text(prof.output_text(unicode=False, color=False))
