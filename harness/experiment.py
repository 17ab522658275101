"""One closed-loop experiment (the paper's Section 6, for any spec and world): the agent's
generated module, run by the runtime scheduler against a MuJoCo world in simulated time, with the
error measured from the world's ground truth as its world file says (follower, target, and the
desired offset read from a spec memory field), never from the controller's own estimates."""
from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field
from types import ModuleType
from typing import Any, Callable, Iterator, Mapping, Protocol, Sequence

import numpy as np

from easpec.runtime import se3
from easpec.runtime.scheduler import Scheduler, StepRecord
from easpec.runtime.world.description import WorldDescription, WorldError, load_world
from easpec.runtime.world.scene import SceneOptions, World

from .binding import Binding, BindingError, bind, check_calibration, memory_field
from .monitor import InvariantMonitor, InvariantViolation


@dataclass(frozen=True)
class RunOptions:
    behaviour: str
    duration_s: float = 20.0
    settle_s: float = 2.0
    amplitude_m: float | None = None  # machine parameters; None keeps the world file's
    frequency_hz: float | None = None
    image_width: int | None = None  # None keeps the world file's
    image_height: int | None = None
    debug: bool = False
    record: tuple[str, ...] = ()  # "element.buffer-or-memory" names to log
    sample_period_s: float = 0.01  # trace row spacing
    video_frames: bool = False
    #: initial memory overrides, element slot -> field slot -> value (see binding.parse_settings)
    memory: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    #: None: the world.toml beside the module's spec (load_agent_module's LOADED_FROM; no world is built in)
    world: WorldDescription | None = None
    #: in a system of agents, the behaviours of the other control subsystems (agent or element -> name)
    behaviours: Mapping[str, str] = field(default_factory=dict)
    monitor: bool = True  # check the spec's invariants at every step (metrics["invariants"])
    strict: bool = False  # stop at the first violation of an invariant (RunResult.violation)
    #: run the agents' virtual elements in separate OS processes (harness/processes.py)
    processes: Any = None  # a ProcessOptions, or None: one process
    realtime: bool = False  # pace simulated time to the wall clock (never faster than it)
    #: render the cameras in a child process, pipelined (the same images; see
    #: runtime/world/render_process.py): None decides -- on for runs of at least
    #: RENDER_PROCESS_MIN_S simulated seconds (its start-up costs a fraction of a second), where
    #: a second core is free to run it (the world checks)
    render_process: bool | None = None
    #: the world's metric table the run reports (None: the behaviour's own, else [metrics.default];
    #: "none": no error figures)
    metric: str | None = None
    #: the steps computed in C++ in place of the generated Python ones (harness/native.py's
    #: build_native; None: all in Python)
    native: Any = None


#: the shortest run (simulated seconds) for which RunOptions.render_process=None starts a render process
RENDER_PROCESS_MIN_S = 5.0


def render_process_wanted(duration_s: float, asked: bool | None = None) -> bool:
    """Whether a run of ``duration_s`` simulated seconds asks its world for a render process: as
    ``asked`` (RunOptions.render_process), else for runs of at least RENDER_PROCESS_MIN_S (the
    world starts it only where a second core is free)."""
    return duration_s >= RENDER_PROCESS_MIN_S if asked is None else asked


@dataclass
class RunResult:
    metrics: dict
    trace: dict[str, np.ndarray]
    video: list[np.ndarray] = field(default_factory=list)
    interrupted: bool = False
    camera_frames: dict[str, np.ndarray] = field(default_factory=dict)  # last image of each camera
    violation: str | None = None  # with RunOptions.strict: the invariant that stopped the run, and where


class Observer(Protocol):
    """Watches a run without changing it (e.g. a recording for a viewer): ``start`` once the
    scheduler exists (it may add scheduler hooks), ``sample`` after every trace row (``row``:
    time, the [truth] quantities, desired, approach, ... of that sample), ``finish`` after the last."""

    def start(self, scheduler: Scheduler, world: World) -> None: ...
    def sample(self, scheduler: Scheduler, world: World, row: Mapping[str, Any]) -> None: ...
    def finish(self, scheduler: Scheduler, world: World) -> None: ...


class _Timer:
    """Wall-clock time per part of the loop. Its wrappers are called thousands of times per
    simulated second: each costs two clock reads and a dict update, no more. The elements' steps
    are timed by the scheduler (:meth:`Scheduler.time_steps`), the waits for frames rendered in
    the render process by the world: :meth:`split` joins them."""

    def __init__(self) -> None:
        self.totals: dict[str, float] = {}
        self.symbols: dict[str, str] = {}  # element slot -> symbol
        self._steps_from: dict[str, float] = {}  # the scheduler's step times when the loop began
        self._render_wait_from = 0.0
        self._render_cpu_from: float | None = None

    def start(self, scheduler: Scheduler, world: World) -> None:
        """The split covers what follows, not building the scheduler and priming the devices."""
        self.totals.clear()
        self.symbols = {v.slot: v.symbol for v in scheduler.elements.values()}
        self._steps_from = dict(scheduler.step_seconds or {})
        self._render_wait_from = world.render_wait_s
        self._render_cpu_from = world.render_process_cpu_s

    def by_element(self, scheduler: Scheduler) -> dict[str, float]:
        """The controller's part per element (symbol): which of a spec's elements the time goes to."""
        return {self.symbols[slot]: t - self._steps_from.get(slot, 0.0)
                for slot, t in (scheduler.step_seconds or {}).items() if t > self._steps_from.get(slot, 0.0)}

    def render_cpu(self, world: World) -> float | None:
        """The render process's CPU time over the loop (its start-up not counted): near the loop's
        wall time, the renderer on its core is what bounds the run, not the loop."""
        now = world.render_process_cpu_s
        return None if now is None or self._render_cpu_from is None else round(now - self._render_cpu_from, 3)

    def split(self, scheduler: Scheduler, world: World) -> dict[str, float]:
        """Seconds per part: "controller" is what the elements' steps computed, "rendering"
        the cameras' reads and the waits for their frames, the rest as the wrappers timed it."""
        totals = dict(self.totals)
        totals["controller"] = sum(self.by_element(scheduler).values())
        totals["rendering"] = totals.get("rendering", 0.0) + world.render_wait_s - self._render_wait_from
        return {k: v for k, v in totals.items() if v > 0.0}

    def wrap(self, key: str, fn: Callable) -> Callable:
        totals, clock = self.totals, time.perf_counter

        def timed(*a, **kw):
            t0 = clock()
            try:
                return fn(*a, **kw)
            finally:
                totals[key] = totals.get(key, 0.0) + clock() - t0
        return timed


class _TimedDevice:
    def __init__(self, device, timer: _Timer, key: str) -> None:
        totals, clock, read = timer.totals, time.perf_counter, device.read

        def timed_read():
            t0 = clock()
            try:
                return read()
            finally:
                totals[key] = totals.get(key, 0.0) + clock() - t0
        self.read = timed_read
        if hasattr(device, "write"):
            write = device.write

            def timed_write(value):
                t0 = clock()
                try:
                    return write(value)
                finally:
                    totals[key] = totals.get(key, 0.0) + clock() - t0
            self.write = timed_write


def resolve_record(agent, name: str) -> tuple[str, str, str]:
    """``c_1.^r_x c_{1,1}`` (a buffer), ``c_1.^0_E T_p`` (a memory field) or ``c_1.^E_O P_c``
    (a value a function names), by the symbols of the spec -> (element slot,
    'output'|'memory'|'input'|'named', slot or symbol)."""
    element, _, item = name.partition(".")
    try:
        inst = agent.element(element.strip())
    except KeyError:
        raise KeyError(f"the agent {agent.name} has no element {element.strip()!r} (it has: "
                       f"{', '.join(e.symbol for e in agent.elements)})") from None
    item = item.strip()
    for slot, symbol in inst.buffers.items():
        if item in (slot, symbol):
            kind = "input" if slot in inst.definition.inputs else "output"
            return inst.slot, kind, slot
    try:
        ref = memory_field(agent, name, "--record")
    except BindingError:
        named = [v for f in inst.definition.functions.values() for v in f.values]
        if item in named:
            return inst.slot, "named", item
        raise KeyError(f"{inst.symbol} has no buffer, memory field or named value {item!r} (buffers: "
                       f"{', '.join(inst.buffers.values())}; memory: "
                       f"{', '.join(inst.memory_symbols.get(k, k) for k in inst.definition.memory)}; "
                       f"values its functions name: {', '.join(dict.fromkeys(named)) or 'none'})") from None
    return inst.slot, "memory", ref.field


def _flatten(value) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A recorded value as numbers (NaN for none), and the images it holds, by field."""
    if value is None:
        return np.array([np.nan]), {}
    if isinstance(value, Mapping):
        numbers, images = [], {}
        for k, v in value.items():
            if isinstance(v, np.ndarray) and v.dtype == np.uint8:
                images[k] = v
            else:
                numbers.append(_flatten(v)[0])
        return (np.concatenate(numbers) if numbers else np.zeros(0)), images
    if isinstance(value, np.ndarray) and value.dtype == np.uint8 and value.ndim >= 2:
        return np.zeros(0), {"": value}
    try:
        return np.asarray(value, dtype=np.float64).ravel(), {}
    except (TypeError, ValueError):
        return np.array([np.nan]), {}


class _Recorder:
    """--record: one row of numbers per sample for each name; images (camera frames) once per
    new value, with the simulated time it was produced."""

    def __init__(self, agent, names: tuple[str, ...]) -> None:
        self.names = names
        self.where = [resolve_record(agent, r) for r in names]
        self.rows: dict[str, list] = {r: [] for r in names}
        self.images: dict[str, list] = {}
        self.image_times: dict[str, list] = {}
        self._last: dict[str, int | None] = {}

    def sample(self, scheduler: Scheduler) -> None:
        for r, (el, kind, slot) in zip(self.names, self.where):
            view = scheduler.elements[el]
            src = {"input": view.inputs, "output": view.outputs, "memory": view.memory,
                   "named": view.named_values}[kind]
            value = src.get(slot)
            numbers, images = _flatten(value)
            self.rows[r].append(numbers)
            stamp = {"input": view.input_time_us, "output": view.output_time_us}.get(kind, lambda s: None)(slot)
            if images and stamp != self._last.get(r):
                self._last[r] = stamp
                for k, img in images.items():
                    key = f"{r}/{k}" if k else r
                    self.images.setdefault(key, []).append(np.asarray(img))
                    self.image_times.setdefault(key, []).append(-1.0 if stamp is None else stamp * 1e-6)

    def columns(self, n: int) -> dict[str, np.ndarray]:
        out = {}
        for r, vals in self.rows.items():
            vals = vals[:n]
            width = max((len(v) for v in vals), default=1)
            if width:
                out["record/" + r] = np.array([np.pad(v, (0, width - len(v)), constant_values=np.nan)
                                               for v in vals]) if vals else np.zeros((0, width))
        for key, imgs in self.images.items():
            out["image/" + key] = np.stack(imgs)
            out["image_time/" + key] = np.asarray(self.image_times[key])
        return out


def world_of(module: ModuleType) -> WorldDescription:
    """The world beside the spec ``module`` was loaded from (its ``LOADED_FROM``, see
    :func:`~easpec.harness.loader.load_agent_module`); WorldError when there is none."""
    from .loader import find_world, no_world_message

    origin = getattr(module, "LOADED_FROM", None)
    path = find_world(origin, None) if origin is not None else None
    if path is None:
        raise WorldError(no_world_message(origin if origin is not None else module.__name__, "run_experiment",
                                          "give one as RunOptions(world=load_world(FILE))"))
    return load_world(path)


def run_experiment(module: ModuleType, options: RunOptions,
                   progress: Callable[[float, float, float], None] | None = None,
                   stop: Callable[[], bool] | None = None,
                   checkpoint: Callable[[dict], None] | None = None,
                   checkpoint_every_s: float = 2.0,
                   faults: Any = None,
                   checkpoint_metrics: Callable[[dict], Any] | None = None,
                   on_scheduler: Callable[[Scheduler], None] | None = None,
                   observers: Sequence[Observer] = ()) -> RunResult:
    """Run one behaviour. ``checkpoint(trace)`` is called every ``checkpoint_every_s`` simulated
    seconds with the trace so far (so a killed run leaves a complete trace of the flushed steps),
    then ``checkpoint_metrics(metrics)`` with the metrics of those steps (``"status": "running"``).
    ``faults(world, devices)`` may wrap the devices to inject faults; if it also has
    ``attach(scheduler, world)``, ``advance(world, t)`` and ``summary()`` (a
    :class:`easpec.harness.faults.FaultPlan` has), they are called once the scheduler exists,
    before the world moves to each event time t (seconds), and for metrics["faults"].
    ``on_scheduler(scheduler)`` is called once the scheduler exists (instrumentation); each of
    ``observers`` is started then, given every sample, and finished after the last (:class:`Observer`)."""
    agent = module.AGENT
    description = options.world if options.world is not None else world_of(module)
    binding = bind(agent, description, options.behaviour, options.metric)
    timer = _Timer()
    world = World(SceneOptions(amplitude_m=options.amplitude_m, frequency_hz=options.frequency_hz,
                               image_width=options.image_width, image_height=options.image_height,
                               command_period=dict(binding.command_periods),
                               bound_devices=frozenset(e.device for e in agent.elements if e.device),
                               render_process=render_process_wanted(options.duration_s, options.render_process)),
                  description)
    cluster = None
    try:
        if options.processes is not None:
            from .processes import ProcessCluster

            cluster = ProcessCluster(options.processes, agent, description.path)
        hooks = _Hooks(progress, stop, checkpoint, checkpoint_every_s, faults, checkpoint_metrics, on_scheduler,
                       observers)
        run = _Run(module, options, binding, world, timer, hooks, cluster)
        run.timer.start(run.scheduler, world)
        with _vision_on_one_thread(world.renders_in_child):
            return run.loop()
    finally:
        if cluster is not None:
            cluster.close()
        world.close()


@contextlib.contextmanager
def _vision_on_one_thread(when: bool) -> Iterator[None]:
    """OpenCV on one thread while the cameras render in a child on the other core: its workers
    do not make a step on 320x240 images faster, and take the renderer's core (a run of both
    cameras then waits ~0.2 s more for its frames)."""
    if not when:
        yield
        return
    import cv2

    before = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(before)


@dataclass
class _Hooks:
    """What the caller of :func:`run_experiment` gives a run besides its options."""

    progress: Callable[[float, float, float], None] | None = None
    stop: Callable[[], bool] | None = None
    checkpoint: Callable[[dict], None] | None = None
    checkpoint_every_s: float = 2.0
    faults: Any = None
    checkpoint_metrics: Callable[[dict], Any] | None = None
    on_scheduler: Callable[[Scheduler], None] | None = None
    observers: Sequence[Observer] = ()


class _CommittedSteps:
    """What a run learns from the steps committed at each instant, looked at once the instant is
    transported (so that the hooks before it, the steps sent ahead to other processes, go first
    and compute while it looks): the invariants checked, each camera's last reading, the frames
    each running virtual receptor got and lost, the video's frames."""

    def __init__(self, run: "_Run") -> None:
        self.run = run
        self.pending: list[StepRecord] = []
        self.monitor: InvariantMonitor | None = None
        self.cameras = {e.slot: e.symbol for e in run.agent.elements if e.definition.kind == "real_receptor"}
        self.last_reading: dict[str, Mapping] = {}  # camera symbol -> the last reading it delivered
        #: running virtual receptor -> frames, lost, lost after the settle time
        self.counted: dict[str, dict[str, Any]] = {}
        self.film: str | None = None  # the element whose outputs are the video's frames
        self.video: list[np.ndarray] = []
        self.settle_us = int(run.options.settle_s * 1e6)
        self._looked: frozenset[str] | None = None

    def watched(self) -> frozenset[str]:
        """The elements whose commit records it looks at (the others need build none)."""
        return (self.monitor.elements if self.monitor is not None else frozenset()) | self.looked

    def after_instant(self, _scheduler) -> None:
        pending = self.pending
        if not pending:
            return
        monitor = self.monitor
        if monitor is not None:  # its cost is the time split's "monitors"
            totals = self.run.timer.totals
            t0 = time.perf_counter()
            for rec in pending:
                monitor.committed(rec)
            totals["monitors"] = totals.get("monitors", 0.0) + time.perf_counter() - t0
        looked = self.looked
        for rec in pending:
            if rec.element in looked:
                self.observe(rec)
        pending.clear()

    @property
    def looked(self) -> frozenset[str]:
        """The elements whose records :meth:`observe` looks at (besides the monitor's)."""
        found = self._looked
        if found is None:
            found = self._looked = frozenset(self.cameras) | frozenset(self.counted) | \
                frozenset({self.film} if self.film else ())
        return found

    def observe(self, rec: StepRecord) -> None:
        """A camera's reading, a running virtual receptor's frame, a frame of the video."""
        if rec.element in self.cameras:
            reading = next(iter(rec.outputs.values()), None)
            if isinstance(reading, Mapping):  # its image is looked at after the run (it may be rendering)
                self.last_reading[self.cameras[rec.element]] = reading
        frames = self.counted.get(rec.element)
        if frames is not None:
            frames["count"] += 1
            settled = rec.time_us >= self.settle_us
            if settled:
                frames["count_after_settle"] += 1
            if next(iter(rec.outputs.values()), None) is None:
                frames["lost"] += 1
                if settled:
                    frames["lost_after_settle"] += 1
        if self.run.options.video_frames and rec.element == self.film:
            self._film(next(iter(rec.outputs.values()), None))

    def _film(self, frame) -> None:
        if frame is not None:
            self.video.append(np.asarray(frame["image"]))
        elif self.video:  # a dropped frame: the video shows the last one again, keeping its timing
            self.video.append(self.video[-1])

    def lost_total(self) -> int:
        return sum(f["lost"] for f in self.counted.values())


class _Pacing:
    """--realtime: simulated time never runs ahead of the wall clock; what the pacing did."""

    def __init__(self) -> None:
        self.events = self.late = 0
        self.max_lag_s = self.slept_s = 0.0
        self.wall0 = time.perf_counter()

    def wait_for(self, t_us: int) -> None:
        ahead = t_us * 1e-6 - (time.perf_counter() - self.wall0)
        self.events += 1
        if ahead > 0:
            time.sleep(ahead)
            self.slept_s += ahead
        elif ahead < -1e-3:
            self.late += 1
            self.max_lag_s = max(self.max_lag_s, -ahead)

    def summary(self) -> dict:
        return {"paced": True, "events": self.events, "late_events": self.late,
                "max_lag_ms": round(self.max_lag_s * 1e3, 3), "idle_s": round(self.slept_s, 3)}


class _Run:
    """One run of a behaviour, built step by step: the devices (timed, wrapped by the faults),
    the scheduler and what watches it, then the loop of samples, then the metrics."""

    def __init__(self, module, options: RunOptions, binding: Binding, world: World, timer: _Timer,
                 hooks: _Hooks, cluster) -> None:
        self.module, self.agent, self.options, self.binding = module, module.AGENT, options, binding
        self.world, self.timer, self.hooks, self.cluster = world, timer, hooks, cluster
        self._check_machine_options()
        self.steps = _CommittedSteps(self)
        self.pacing = _Pacing() if options.realtime else None
        truth = binding.world.truth
        self.columns = list(truth) + ["time", "desired", "approach", "fallbacks", "stale_inputs", "non_finite",
                                      "target_lost_frames"]
        self.rows: dict[str, list] = {k: [] for k in self.columns}
        self.recorder = _Recorder(self.agent, options.record)
        self.move_world = getattr(hooks.faults, "advance", None)
        self.native_invariants: list[str] = []  # element.behaviour whose invariants the C++ steps check
        self.scheduler = self._scheduler()
        # the control subsystems running the run's behaviour (in a system, not the other agents')
        self.controls = [v for v in self.scheduler.elements.values() if v.kind == "control_subsystem"
                         and self.scheduler.behaviours.get(v.slot, options.behaviour) == options.behaviour]

    def _check_machine_options(self) -> None:
        for option, value, parameter in (("--amplitude", self.options.amplitude_m, "amplitude"),
                                         ("--frequency", self.options.frequency_hz, "frequency")):
            if value is not None and not any(parameter in m.parameters for m in self.world.machines.values()):
                raise BindingError(f"{option}: no scripted machine of {self.binding.world.path} has a {parameter} in "
                                   f"this run (a machine whose joint the spec's real effector drives does not run); "
                                   f"set the spec's memory with --set ELEMENT.FIELD=VALUE")

    def _devices(self) -> dict[str, Any]:
        world, faults = self.world, self.hooks.faults
        devices: dict[str, Any] = {name: _TimedDevice(world.device(name), self.timer,
                                                      "physics" if name in world.drives else "rendering")
                                   for name in world.device_names}
        if faults is not None:
            devices = faults(world, devices)
            if hasattr(faults, "advance"):
                faults.advance(world, 0.0)  # a fault from t = 0 acts on the first readings too
        return devices

    def _scheduler(self) -> Scheduler:
        """The scheduler, and, in this order, what watches it: the other processes, the committed
        steps, the inputs and time of every step, the monitors, the faults, the caller's."""
        options, steps = self.options, self.steps
        devices = self._devices()
        memory = self.agent.initial_memory()
        for el, fields in options.memory.items():
            memory.setdefault(el, {}).update(fields)
        check_calibration(self.world, self.agent, memory)
        scheduler = Scheduler(self.agent, options.behaviour, devices, debug=options.debug,
                              on_commit=steps.pending.append, memory=options.memory, behaviours=options.behaviours)
        self._count_frames(scheduler)
        attached = None
        if options.native is not None:  # the C++ steps in place of the Python ones
            from .native import attach

            attached = attach(scheduler, options.native)
        if self.cluster is not None:  # before the wrappers below, so that they wrap the remote steps
            self.cluster.start(scheduler, options.memory)
        scheduler.add_after_transport(steps.after_instant)
        scheduler.time_steps()  # the generated controller's time apart from the runtime's
        if self.pacing is None and self.cluster is None and self.move_world is None:
            scheduler.advance_world_at_devices_only()  # nothing else looks at the world between
        if options.monitor:  # it checks each step from its commit record
            steps.monitor = InvariantMonitor(scheduler, options.strict)
            if attached is not None:  # the C++ steps check their invariants as the monitor would
                named = frozenset(el for el, kind, _ in self.recorder.where if kind == "named")
                self.native_invariants = attached.check_invariants(scheduler, steps.monitor, named)
        scheduler.record_commits_of(steps.watched())
        faults = self.hooks.faults
        if faults is not None and hasattr(faults, "attach"):
            faults.attach(scheduler, self.world)
        if self.hooks.on_scheduler is not None:
            self.hooks.on_scheduler(scheduler)
        for observer in self.hooks.observers:
            observer.start(scheduler, self.world)
        for el, kind, _ in self.recorder.where:
            if kind == "named":
                scheduler.observe_named_values(el)
        return scheduler

    def _count_frames(self, scheduler: Scheduler) -> None:
        """The running virtual receptors' frames are counted; the video films the camera feeding
        the first (or the first running camera)."""
        views = scheduler.elements.values()
        receptors = [v.slot for v in views if v.kind == "virtual_receptor" and not v.idle]
        feeding = {ln.consumer: ln.producer for ln in self.agent.links if ln.consumer in receptors}
        symbols = {e.slot: e.symbol for e in self.agent.elements}
        self.steps.counted.update({r: {"camera": symbols.get(feeding.get(r, ""), None), "count": 0, "lost": 0,
                                       "count_after_settle": 0, "lost_after_settle": 0} for r in receptors})
        self.steps.film = feeding.get(receptors[0]) if receptors else next(
            (v.slot for v in views if v.kind == "real_receptor" and not v.idle), None)
        metric = self.binding.metric
        if metric is not None and metric.kind == "tracking" and not receptors and not _fed_by_another_agent(scheduler):
            raise BindingError(f"{self.binding.world.path}: [metrics.{metric.behaviour}] measures how the "
                               f"{metric.follower} tracks the {metric.target}, but behaviour {self.options.behaviour} "
                               f"reads no virtual receptor, nor anything another agent sends"
                               + (f" (the world's default metric: --metric none, or a [metrics.{self.options.behaviour}] "
                                  f"table of its own)" if metric.behaviour != self.options.behaviour else ""))

    # ---- the loop ----
    def advance(self, t_us: int) -> None:
        """The world to the next event's time (paced to the wall clock with --realtime)."""
        if self.pacing is not None:
            self.pacing.wait_for(t_us)
        if self.cluster is not None:
            self.cluster.advance(t_us * 1e-6)
        t0 = time.perf_counter()
        if self.move_world is not None:
            self.move_world(self.world, t_us * 1e-6)
        self.world.advance_to(t_us * 1e-6)
        totals = self.timer.totals
        totals["physics"] = totals.get("physics", 0.0) + time.perf_counter() - t0

    def sample(self) -> None:
        """One trace row, from the world's ground truth and the elements' state now."""
        world, scheduler, rows = self.world, self.scheduler, self.rows
        t0 = time.perf_counter()
        truth = self.binding.world.truth
        values = {name: _truth_value(world, t) for name, t in truth.items()}
        desired, approach = _desired(world, scheduler, self.binding)
        rows["time"].append(world.time)
        for name in truth:
            rows[name].append(values[name])
        rows["desired"].append(desired)
        rows["approach"].append(approach)
        rows["fallbacks"].append(sum(scheduler.fallbacks.values()))
        rows["stale_inputs"].append(scheduler.stale_reads)
        rows["non_finite"].append(sum(scheduler.non_finite_by_input.values()))
        rows["target_lost_frames"].append(self.steps.lost_total())
        self.recorder.sample(scheduler)
        if self.hooks.observers:
            row = {name: v[-1] for name, v in rows.items()}
            for observer in self.hooks.observers:
                observer.sample(scheduler, world, row)
        totals = self.timer.totals
        totals["logging"] = totals.get("logging", 0.0) + time.perf_counter() - t0

    def _report(self, k: int, wall0: float) -> None:
        """Every checkpoint_every_s the trace and metrics so far; every simulated second, progress."""
        hooks, period = self.hooks, self.options.sample_period_s
        if hooks.checkpoint is not None and k % max(1, int(round(hooks.checkpoint_every_s / period))) == 0:
            flushed = self.trace()
            hooks.checkpoint(flushed)
            if hooks.checkpoint_metrics is not None:
                hooks.checkpoint_metrics(self.collect(flushed, time.perf_counter() - wall0, "running"))
        if hooks.progress is not None and k % max(1, int(round(1.0 / period))) == 0:
            err = float("nan")
            metric = self.binding.metric
            if metric is not None:
                err = float(np.linalg.norm(np.asarray(self.rows[metric.follower][-1]) - self.rows["desired"][-1]))
            hooks.progress(self.world.time, self.options.duration_s, err)

    def loop(self) -> RunResult:
        options, hooks = self.options, self.hooks
        n_samples = int(round(options.duration_s / options.sample_period_s))
        wall0 = time.perf_counter()
        if self.pacing is not None:
            self.pacing.wall0 = wall0
        interrupted = False
        violation: str | None = None
        try:
            for k in range(1, n_samples + 1):
                if hooks.stop is not None and hooks.stop():
                    interrupted = True
                    break
                self.scheduler.run_until(int(round(k * options.sample_period_s * 1e6)), self.advance)
                self.sample()
                self._report(k, wall0)
                if self.scheduler.ended is not None:  # a task's final state: the run is over
                    break
        except KeyboardInterrupt:
            interrupted = True
        except InvariantViolation as exc:  # --strict: the run stops at the step that broke it
            violation = exc.report
        for observer in hooks.observers:
            observer.finish(self.scheduler, self.world)
        wall = time.perf_counter() - wall0
        return self._result(wall, interrupted, violation)

    # ---- what it gives ----
    def trace(self) -> dict:
        return _trace(self.rows, self.recorder)

    def collect(self, trace: dict, wall: float, status: str) -> dict:
        scheduler = self.scheduler
        control_steps = sum(v.step for v in self.controls)
        metrics = _metrics(self.options, self.binding, self.world, trace, wall, control_steps, self.steps.counted,
                           self.timer.split(scheduler, self.world), status == "interrupted", scheduler.transitions)
        metrics["render_process_cpu_s"] = self.timer.render_cpu(self.world)
        metrics["controller_by_element_s"] = {k: round(v, 4) for k, v in sorted(
            self.timer.by_element(scheduler).items(), key=lambda kv: -kv[1])}
        metrics["status"] = status
        ended = scheduler.ended
        metrics["task_ended"] = None if ended is None else {
            "element": scheduler.elements[ended.element].symbol, "final_state": ended.target, "from": ended.source,
            "time_s": round(ended.time_us * 1e-6, 6), "where": ended.where}
        metrics["fallbacks"] = dict(sorted(scheduler.fallbacks.items()))
        metrics["stale_inputs"] = scheduler.stale_reads
        metrics["stale_inputs_by_buffer"] = {
            _buffer_name(scheduler, el, slot): n for (el, slot), n in sorted(scheduler.stale_by_input.items())}
        metrics["non_finite_inputs"] = dict(sorted(
            (_buffer_name(scheduler, el, slot), n) for (el, slot), n in scheduler.non_finite_by_input.items()))
        metrics["invariants"] = self.steps.monitor.summary() if self.steps.monitor is not None else None
        # how the instants ran: compiled (runtime/instants.py), or interpreted element by element, and why
        metrics["schedule"] = {"compiled_instants": scheduler.interpreted is None,
                               "interpreted_because": scheduler.interpreted}
        metrics["native"] = None if self.options.native is None else \
            {**self.options.native.summary(), "invariants_checked": self.native_invariants}
        faults = self.hooks.faults
        if faults is not None and hasattr(faults, "summary"):
            metrics["faults"] = faults.summary()
        if self.cluster is not None:
            metrics["processes"] = self.cluster.summary()
        if self.pacing is not None:
            metrics["realtime"] = self.pacing.summary()
        metrics["warnings"] = self.warnings(metrics)
        return metrics

    def warnings(self, metrics: Mapping[str, Any]) -> list[str]:
        """What makes the run's figures or options mean less than they seem: said in
        metrics.json and by spec-run, never silent."""
        found = []
        if self.binding.metric is None:
            found.append(f"no metric: {self.binding.world.path} has no [metrics.{self.options.behaviour}] nor "
                         f"[metrics.default]{' (--metric none)' if self.options.metric else ''}, so the run "
                         f"reports no error figures")
        if metrics["frames"] and metrics["target_lost_frames"] == metrics["frames"]:
            found.append(f"no running receptor saw a target in any of its {metrics['frames']} frames: the error "
                         f"figures measure an arm that never tracked what the world's metric names")
        for key, entry in (metrics.get("invariants") or {}).items():
            if entry["checked"] == 0:
                found.append(f"invariant {key} ({entry['where']}) was never required: its assumption never held, "
                             f"so '0 violated' says nothing of it")
        idle = self.scheduler.idle
        symbol = {e.slot: e.symbol for e in self.agent.elements}
        found += [f"--set of {symbol[el]}: it does not run under {self.options.behaviour} (idle)"
                  for el in self.options.memory if el in idle]
        found += [f"--record {name}: {symbol[el]} does not run under {self.options.behaviour} (idle)"
                  for name, (el, _, _) in zip(self.recorder.names, self.recorder.where) if el in idle]
        if self.options.video_frames and self.steps.film is None:
            found.append("--video: no camera runs under this behaviour: no frame to film")
        found += (metrics.get("processes") or {}).get("warnings", [])  # (an insecure transport, say)
        for lost in (metrics.get("processes") or {}).get("lost", ()):
            found.append(f"process {lost['process']} ({', '.join(lost['elements'])}) was lost at {lost['time_s']:.3f} s: "
                         f"{lost['reason']}; its elements did not step after that")
        faults = getattr(self.hooks.faults, "faults", ())
        found += [f"--fault {f.text}: its window starts at {f.t0:g} s, after the run's end "
                  f"({self.options.duration_s:g} s)" for f in faults if f.t0 >= self.options.duration_s]
        return found

    def _result(self, wall: float, interrupted: bool, violation: str | None) -> RunResult:
        if self.cluster is not None:
            self.cluster.finish()  # each process reports its counts and ends
        camera_frames = {name: np.asarray(image) for name, image in
                         ((name, _image_of(r)) for name, r in self.steps.last_reading.items())
                         if isinstance(image, np.ndarray)}
        trace = self.trace()
        status = "interrupted" if interrupted else "invariant violated" if violation else \
            "task ended" if self.scheduler.ended is not None else "completed"
        metrics = self.collect(trace, wall, status)
        metric = self.binding.metric
        if metric is not None and metric.kind == "waypoints":
            metrics["final_position_error_m"], metrics["final_rotation_error_rad"] = \
                _final_pose_error(self.scheduler, self.binding, self.world.pose(metric.follower))
        return RunResult(metrics, trace, self.steps.video, interrupted, camera_frames, violation)


def _fed_by_another_agent(scheduler: Scheduler) -> bool:
    """Whether a running control subsystem reads what another agent of the system sends (its
    transmission buffers): a behaviour may track a target it gets that way, with no camera."""
    agent = scheduler.agent
    if not agent.members:
        return False
    owner = {e.slot: m.name for m in agent.members for e in m.elements}
    plan = scheduler.plan
    for e in plan.running:
        if e.kind != "control_subsystem":
            continue
        reads = set(scheduler.elements[e.slot].step_plan.reads)
        for (consumer, buffer), links in plan.links_into.items():
            if consumer == e.slot and buffer in reads and any(owner[ln.producer] != owner[e.slot] for ln in links):
                return True
    return False


def _image_of(reading: Mapping) -> Any:
    """A camera reading's image; None for a frame of a render process that ended before it was
    collected (an interrupted run: the outputs are still written, without that picture)."""
    try:
        return reading.get("image")
    except RuntimeError:
        return None


def _truth_value(world: World, t) -> Any:
    if t.shape == "scalar":
        return world.scalar(t.name)
    return world.point(t.name) if t.shape == "point" else world.pose(t.name)[:3, 3]


def _buffer_name(scheduler: Scheduler, element: str, slot: str) -> str:
    inst = scheduler.elements[element].instance
    return f"{inst.symbol}.{inst.buffers.get(slot, slot)}"


def _trace(rows: dict[str, list], recorder: _Recorder) -> dict[str, np.ndarray]:
    # every column as long as the shortest: a run interrupted while a row was being appended
    # (KeyboardInterrupt outside spec-run) still gives a consistent trace
    n = min([len(v) for v in rows.values()] + [len(v) for v in recorder.rows.values()], default=0)
    trace = {k: np.asarray(v[:n], dtype=np.float64) for k, v in rows.items()}
    trace.update(recorder.columns(n))
    return trace


def _field(scheduler: Scheduler, ref) -> Any:
    return scheduler.elements[ref.element].memory.get(ref.field)


def _desired(world: World, scheduler: Scheduler, binding: Binding) -> tuple[np.ndarray, np.ndarray]:
    """Where the follower should be now, from the ground truth and the spec's desired offset
    (tracking: target - R_follower t_offset, the target's place in the follower's frame being
    ^E_O T_d), or the current waypoint; and the follower's approach axis (its z) in frame 0."""
    m = binding.metric
    if m is None:
        return np.full(3, np.nan), np.full(3, np.nan)
    follower = world.pose(m.follower)
    if m.kind == "tracking" and m.target is not None:
        target = world.point(m.target)
        offset = _field(scheduler, binding.offset) if binding.offset is not None else None
        t_off = np.zeros(3) if binding.offset is None else (np.asarray(offset)[:3, 3] if offset is not None else None)
        desired = target - follower[:3, :3] @ t_off if t_off is not None else np.full(3, np.nan)
    else:
        traj, k = _field(scheduler, binding.trajectory), _field(scheduler, binding.index)
        desired = np.asarray(traj[min(int(k), len(traj) - 1)])[:3, 3] if traj else np.full(3, np.nan)
    return desired, follower[:3, 2]


def _final_pose_error(scheduler: Scheduler, binding: Binding, follower: np.ndarray) -> tuple[float, float]:
    """Ground-truth distance of the follower from the last pose of the trajectory in memory."""
    goal = np.asarray(_field(scheduler, binding.trajectory)[-1])
    pos = float(np.linalg.norm(follower[:3, 3] - goal[:3, 3]))
    return pos, se3.rotation_angle(goal[:3, :3].T @ follower[:3, :3])


def _transitions(scheduler_transitions) -> list[dict]:
    """The switches of behaviour of a task: when (the step at which the guard held), from, to, and
    the condition as written with its spec line."""
    return [{"time_s": round(r.time_us * 1e-6, 6), "element": r.element, "from": r.source, "to": r.target,
             "condition": r.condition, "where": r.where} for r in scheduler_transitions]


def _phases(t: np.ndarray, err: np.ndarray, switches: list[dict], settle_s: float) -> list[dict]:
    """A task's run cut at its switches: each phase's behaviour, its time span, and its error
    after the settle time (None where none of it is after the settle time, or no metric)."""
    bounds = [0.0] + [s["time_s"] for s in switches] + [math.inf]
    names = [switches[0]["from"]] + [s["to"] for s in switches]
    phases = []
    for name, t0, t1 in zip(names, bounds, bounds[1:]):
        inside = (t >= max(t0, settle_s)) & (t < t1)
        e = err[inside] if len(err) else err
        ok = bool(len(e)) and bool(np.all(np.isfinite(e)))
        phases.append({"behaviour": name, "from_s": t0, "to_s": None if math.isinf(t1) else t1,
                       "rms_error_m": float(np.sqrt(np.mean(e ** 2))) if ok else None,
                       "max_error_m": float(np.max(e)) if ok else None, "samples": int(len(e))})
    return phases


def _metrics(options: RunOptions, binding: Binding, world_sim: World, trace: dict, wall: float,
             control_steps: int, counted: dict, timings: Mapping[str, float], interrupted: bool,
             transitions=()) -> dict:
    t = trace["time"]
    m = binding.metric
    if m is not None and len(t):
        err = np.linalg.norm(trace[m.follower] - trace["desired"], axis=1)
    else:
        err = np.zeros(0)
    switches = _transitions(transitions)
    # the whole run after the settle time; a task's phases (one behaviour each) on their own too
    start = options.settle_s
    after = err[t[: len(err)] >= start] if len(err) else err
    simulated = float(t[-1]) if len(t) else 0.0
    split = {k: round(v, 4) for k, v in sorted(timings.items())}
    accounted = sum(timings.values())
    split["runtime_overhead"] = round(max(0.0, wall - accounted), 4)
    finite = bool(len(after)) and bool(np.all(np.isfinite(after)))
    world = binding.world
    return {
        "behaviour": options.behaviour,
        "world": str(world.path),
        "metric": None if m is None else {"table": f"metrics.{m.behaviour}", "kind": m.kind,
                                          "follower": m.follower, "target": m.target,
                                          "offset": m.offset, "trajectory": m.trajectory, "index": m.index},
        "duration_s": round(simulated, 6),
        "settle_s": options.settle_s,
        "transitions": switches,
        "error_from_s": start,
        "error_window": "after the settle time (a task's phases apart in phases)" if switches else
                        "after the settle time",
        **({"phases": _phases(t[: len(err)], err, switches, start)} if switches else {}),
        "rms_error_m": float(np.sqrt(np.mean(after ** 2))) if finite else None,
        "max_error_m": float(np.max(after)) if finite else None,
        "final_error_m": float(err[-1]) if len(err) and np.isfinite(err[-1]) else None,
        "realtime_factor": round(simulated / wall, 3) if wall > 0 else None,
        "wall_s": round(wall, 3),
        "control_steps": int(control_steps),
        # the frames the running virtual receptors got, and those without a target: both over the
        # whole run, and both after the settle time (the window of the error statistics)
        "frames": int(sum(f["count"] for f in counted.values())),
        "target_lost_frames": int(sum(f["lost"] for f in counted.values())),
        "frames_after_settle": int(sum(f["count_after_settle"] for f in counted.values())),
        "target_lost_frames_after_settle": int(sum(f["lost_after_settle"] for f in counted.values())),
        "frames_by_receptor": {r: dict(f) for r, f in counted.items()},
        "machines": {n: dict(mach.parameters) for n, mach in world_sim.machines.items()},
        "image_size": {n: [c.width, c.height] for n, c in world_sim.cameras.items()},
        "time_split_s": split,
        "interrupted": interrupted,
    }
