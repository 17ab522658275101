"""``spec-run --rerun FILE.rrd``: a run recorded for the Rerun viewer, on the simulated-time
timeline, under entity paths in the spec's own symbols (``a_1/c_1/^r_x c_{1,2}``,
``a_1/R_{1,2}/image``, ``world/truth/ball``). An observer of :func:`run_experiment`: it reads the
scheduler through its read-only element views and hooks (``add_after_transport``,
``wrap_steps``) and the world through its public ground truth; it changes nothing in the run.

Frames. The recording's space is frame 0 (the world frame, z up). Ground truth is in frame 0. A
position or pose buffer of a control subsystem (``P[...]``/``T[...]``) is drawn in 3-D only where
its frame is known: typed in frame 0, or in the frame of a camera. A camera's frame is the one
the world file's [[calibration]] ties to it (an entry ``cameras.NAME.pose...`` checks a spec field
T[... <- F] against camera NAME's pose: F is that camera's optical frame); a value in F that a
virtual receptor computed from that camera's images is put into frame 0 with the camera's
ground-truth pose at the instant the image was taken. Any other frame is not invented: its
coordinates are logged as numbers under ``BUFFER/in FRAME``.

Rerun (``rerun-sdk``) is an optional extra, imported only when a recording is made."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from easpec.runtime import se3
from easpec.runtime import value_types as rtypes
from easpec.runtime.agent import AgentDefinition
from easpec.runtime.world.description import WorldDescription

from .binding import BindingError, memory_field
from .experiment import _flatten, resolve_record
from .extras import MissingExtra, install_hint

TIMELINE = "sim_time"  # simulated seconds
_AXIS_LENGTH = 0.05  # m, the drawn x/y/z axes of a pose
_AXIS_COLOURS = [(230, 40, 40), (40, 190, 40), (40, 90, 230)]
_KEEP = 256  # image times remembered per camera (an estimate refers to a recent image)


class RerunUnavailable(MissingExtra):
    """The Rerun SDK is not installed; the message says how to install it."""


def require_rerun():
    """The ``rerun`` module, or RerunUnavailable with the install command (checked before a run)."""
    try:
        import rerun
    except ImportError:
        raise RerunUnavailable("--rerun needs the Rerun SDK (rerun-sdk), which is not installed; install it with "
                               f"{install_hint('rerun')} (about 650 MB with pyarrow)") from None
    return rerun


def _base(t: rtypes.RuntimeType) -> rtypes.RuntimeType:
    return t.inner if isinstance(t, rtypes.OptionalType) else t


class _Columns:
    """Series buffered per entity and sent as columns (``send_columns``): one ``log`` call costs
    about 0.3 ms, a hundred rows sent as columns about the same. Sent every simulated second and
    at the end of the run; an entity's colours and radii are logged once, as static."""

    def __init__(self, rr, stream) -> None:
        self.rr, self.stream = rr, stream
        self.rows: dict[tuple[str, str], tuple[list, list]] = {}  # (path, kind) -> (times, values)
        self.styled: set[str] = set()

    def add(self, path: str, kind: str, t: float, value: np.ndarray, style: Callable[[], tuple] | None = None) -> None:
        """``kind``: "scalars" (a vector of any length), "point" (3,) or "pose" (4, 4); ``style()``
        gives the entity's static colours and radii (called once: building archetypes is slow)."""
        if style is not None and path not in self.styled:
            self.styled.add(path)
            for archetype in style():
                self.stream.log(path, archetype, static=True)
        times, values = self.rows.setdefault((path, kind), ([], []))
        times.append(t)
        values.append(np.asarray(value, dtype=np.float64))

    def flush(self) -> None:
        rr = self.rr
        for (path, kind), (times, values) in self.rows.items():
            if not times:
                continue
            index = [rr.TimeColumn(TIMELINE, duration=np.asarray(times))]
            if kind == "scalars":
                columns = rr.Scalars.columns(scalars=np.concatenate(values)).partition([len(v) for v in values])
            elif kind == "point":
                columns = rr.Points3D.columns(positions=np.stack(values))
            else:
                poses = np.stack(values)
                origins = np.repeat(poses[:, :3, 3], 3, axis=0)
                vectors = (np.transpose(poses[:, :3, :3], (0, 2, 1)) * _AXIS_LENGTH).reshape(-1, 3)
                columns = [*rr.Points3D.columns(positions=poses[:, :3, 3]),
                           *rr.Arrows3D.columns(origins=origins, vectors=vectors).partition([3] * len(poses))]
            self.stream.send_columns(path, indexes=index, columns=columns)
            times.clear()
            values.clear()


class RerunRecording:
    """One run written to ``path`` (.rrd). Observer protocol of run_experiment: ``start``,
    ``sample``, ``finish``; ``close`` ends the file. ``record`` are the --record names;
    ``faults`` the injected faults (objects with ``text``, ``t0``, ``t1``, ``injected``)."""

    def __init__(self, path: str | Path, agent: AgentDefinition, world: WorldDescription,
                 record: Sequence[str] = (), faults: Iterable[Any] = (), application_id: str = "easpec") -> None:
        rr = require_rerun()
        self.rr = rr
        self.agent = agent
        self.description = world
        self.path = Path(path)
        self.application_id = application_id
        self.stream: Any = None  # rr.RecordingStream, opened when the run starts (a run failing its checks writes none)
        self.records = [resolve_record(agent, name) for name in record]  # (element, kind, slot)
        self.faults = list(faults)
        self._fault_state: dict[int, str] = {}  # fault index -> "started" | "ended"
        self._fault_counts: dict[int, int] = {}
        self._scheduler: Any = None  # the run's Scheduler and World, from start()
        self._world: Any = None
        self._cameras: dict[str, tuple[str, str]] = {}  # real receptor slot -> (output slot, camera device)
        self._last_image: dict[str, int | None] = {}
        self._camera_pose: dict[str, dict[int, np.ndarray]] = {}  # device -> image time (us) -> pose in 0
        self._fed_by_camera: dict[str, tuple[str, str]] = {}  # virtual receptor -> (input slot, device)
        self._image_used: dict[str, dict[int, int]] = {}  # virtual receptor -> output time -> image time
        self._estimates: list[tuple[str, str, str, list[str], tuple]] = []
        self._last_estimate: dict[tuple[str, str], int | None] = {}
        self._time = 0.0
        self._columns: Any = None  # _Columns, from start()
        self._samples = 0
        self._entities: dict[tuple[str, ...], str] = {}  # path parts -> escaped entity path
        self._camera_frame = self._camera_frames()  # camera device -> the spec's name of its frame

    def _camera_frames(self) -> dict[str, str]:
        """Each camera's frame in the spec, from the world's [[calibration]] (see the module doc)."""
        frames = {}
        for c in self.description.calibration:
            parts = c.world.split(".")
            if len(parts) >= 3 and parts[0] == "cameras" and parts[2] in ("pose", "pose_in"):
                try:
                    t = _base(memory_field(self.agent, c.spec, "[[calibration]]").type)
                except BindingError:
                    continue
                if isinstance(t, rtypes.TransformType):
                    frames[parts[1]] = t.frame
        return frames

    # ---- paths in the spec's vocabulary ----
    def _path(self, element: str, item: str | None = None) -> list[str]:
        inst = self.agent.element(element)
        parts = [self.agent.agent_of(element).name, inst.symbol]  # in a system: the agent of the element
        if item is not None:
            parts.append(inst.buffers.get(item) or inst.memory_symbols.get(item, item))
        return parts

    def _at(self, t_s: float) -> None:
        self.stream.set_time(TIMELINE, duration=float(t_s))

    def _entity(self, path: list[str]) -> str:
        key = tuple(path)
        entity = self._entities.get(key)
        if entity is None:
            entity = self._entities[key] = "/".join(self.rr.escape_entity_path_part(p) for p in path)
        return entity

    def _log(self, path: list[str], *items, static: bool = False) -> None:
        self.stream.log(self._entity(path), *items, static=static)

    def _series(self, path: list[str], kind: str, t: float, value, style: Callable[[], tuple] | None = None) -> None:
        self._columns.add(self._entity(path), kind, t, value, style)

    # ---- observer protocol ----
    def start(self, scheduler, world) -> None:
        """Hook into the scheduler (images at their production, which image each estimate came
        from), log the behaviours at t = 0 and the images the cameras were primed with."""
        rr = self.rr
        self._scheduler, self._world = scheduler, world
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.stream = rr.RecordingStream(self.application_id)
        self.stream.save(str(self.path))
        self._columns = _Columns(rr, self.stream)
        self.stream.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # frame 0, z up
        agent = self.agent
        for view in scheduler.elements.values():
            inst = view.instance
            if view.kind == "real_receptor" and not view.idle and inst.device in world.cameras:
                for out in inst.definition.outputs:
                    self._cameras[view.slot] = (out, inst.device)
                    self._last_image[view.slot] = None
                    self._camera_pose[inst.device] = {}
        cameras_of = {slot: dev for slot, (_, dev) in self._cameras.items()}
        for view in scheduler.elements.values():
            if view.kind != "virtual_receptor" or view.idle:
                continue
            feeds = [(ln.consumer_buffer, cameras_of[ln.producer]) for ln in agent.links
                     if ln.consumer == view.slot and ln.producer in cameras_of]
            if len(feeds) == 1:
                self._fed_by_camera[view.slot] = feeds[0]
                self._image_used[view.slot] = {}
        for view in scheduler.elements.values():
            if view.kind == "control_subsystem":
                d = view.instance.definition
                for kind, table in (("input", d.inputs), ("output", d.outputs)):
                    for slot, rtype in table.items():
                        self._plan_estimate(view.slot, kind, slot, rtype)
                if scheduler.behaviour is not None and view.instance.behaviours:
                    self.log_behaviour(0.0, view.slot, scheduler.behaviour)
        numbers = []
        for el, kind, slot in self.records:  # recorded positions and poses are drawn like estimates
            d = scheduler.elements[el].instance.definition
            if kind == "named":  # a value a function names: no declared type, so plotted as numbers
                scheduler.observe_named_values(el)
                numbers.append((el, kind, slot))
                continue
            rtype = {"input": d.inputs, "output": d.outputs, "memory": d.memory}[kind][slot]
            if not self._plan_estimate(el, kind, slot, rtype):
                numbers.append((el, kind, slot))
        self.records = numbers
        scheduler.wrap_steps(self._note_image_used)
        scheduler.add_after_transport(self._log_new_images)
        self._log_new_images(scheduler)  # the first frames, read at instant 0

    def sample(self, scheduler, world, row: Mapping[str, Any]) -> None:
        """One trace row: ground truth, desired position, machines, new estimates, recorded
        buffers and fault windows, at the row's simulated time."""
        rr = self.rr
        t = float(row["time"])
        self._time = t
        self._at(t)
        for name, spec in self.description.truth.items():
            path = ["world", "truth", name]
            if spec.shape == "scalar":
                self._series(path, "scalars", t, [float(row[name])])
            elif spec.shape == "point":
                self._series(path, "point", t, row[name], lambda: (rr.Points3D.from_fields(radii=0.01),))
            else:
                self._series(path, "pose", t, world.pose(name), self._pose_style)
        desired = np.asarray(row.get("desired", np.full(3, np.nan)), dtype=np.float64)
        if np.all(np.isfinite(desired)):
            self._series(["world", "metric", "desired"], "point", t, desired,
                         lambda: (rr.Points3D.from_fields(radii=0.008, colors=[(250, 200, 0)]),))
            metric = self.description.metric_for(scheduler.behaviour)
            if metric is not None and metric.follower in row:
                err = float(np.linalg.norm(np.asarray(row[metric.follower]) - desired))
                self._series(["world", "metric", "error"], "scalars", t, [err])
        for name, machine in world.machines.items():
            self._series(["world", "machines", name], "scalars", t, [machine.position()])
        self._log_estimates(scheduler, t)
        self._log_records(scheduler, t)
        self._log_faults(t)
        self._samples += 1
        if self._samples % 100 == 0:
            self._columns.flush()

    def finish(self, scheduler, world) -> None:
        """The faults whose window had not ended when the run did, with their counts so far."""
        for i, f in enumerate(self.faults):
            if self._fault_state.get(i) == "started":
                self._at(self._time)
                self._log(["faults"], self.rr.TextLog(
                    f"run ended with fault {f.text} active: {f.injected} injections", level="WARN"))

    def close(self) -> None:
        """Write out what was logged and end the file (safe to call when the run never started)."""
        if self.stream is not None:
            self._columns.flush()
            self.stream.flush()
            self.stream.disconnect()
            self.stream = None

    # ---- what a later task feature calls ----
    def log_behaviour(self, t_s: float, element: str, behaviour: str) -> None:
        """A behaviour switch of a control subsystem, as a text event at simulated time t_s."""
        self._at(t_s)
        self._log(self._path(element) + ["behaviour"], self.rr.TextLog(f"behaviour {behaviour}", level="INFO"))

    # ---- images, at their production ----
    def _log_new_images(self, scheduler) -> None:
        rr = self.rr
        for slot, (out, device) in self._cameras.items():
            view = scheduler.elements[slot]
            produced = view.output_time_us(out)
            if produced is None or produced == self._last_image[slot]:
                continue
            self._last_image[slot] = produced
            reading = view.outputs.get(out)
            pose = self._world.cameras[device].pose_cv()  # the world is at the tick's time
            poses = self._camera_pose[device]
            poses[produced] = pose
            if len(poses) > _KEEP:
                del poses[min(poses)]
            self._at(produced * 1e-6)
            self._log(self._path(slot), rr.Transform3D(translation=pose[:3, 3], mat3x3=pose[:3, :3]))
            if isinstance(reading, Mapping) and isinstance(reading.get("image"), np.ndarray):
                image = reading["image"]
                K = reading.get("K")
                items = [rr.Image(image)]
                if isinstance(K, np.ndarray) and K.shape == (3, 3) and np.all(np.isfinite(K)):
                    items.insert(0, rr.Pinhole(image_from_camera=K, resolution=[image.shape[1], image.shape[0]],
                                               image_plane_distance=0.1))
                self._log(self._path(slot) + ["image"], *items)

    def _note_image_used(self, element, function: str, fn):
        """Wrap a camera-fed virtual receptor's step: remember which image (by its production
        time) the output committed at this tick was computed from."""
        fed = self._fed_by_camera.get(element.slot)
        if fed is None:
            return fn
        buffer = fed[0]
        used = self._image_used[element.slot]
        scheduler = self._scheduler

        def step(x, m, ctx):
            image_time = element.input_time_us(buffer)
            if image_time is not None:
                used[scheduler.time_us] = image_time
                if len(used) > _KEEP:
                    del used[min(used)]
            return fn(x, m, ctx)
        return step

    # ---- the controller's estimates ----
    def _plan_estimate(self, element: str, kind: str, slot: str, rtype: rtypes.RuntimeType) -> bool:
        """Where a position/pose buffer or memory field is drawn (see the module doc); False if
        it is neither. The frame of a camera is that of the camera-fed virtual receptor that
        produced the value (the buffer's producer, or the element itself for its outputs)."""
        t = _base(rtype)
        if not isinstance(t, (rtypes.PositionType, rtypes.TransformType)):
            return False
        if any(e[:3] == (element, kind, slot) for e in self._estimates):
            return True
        producer = next((ln.producer for ln in self.agent.links
                         if ln.consumer == element and ln.consumer_buffer == slot), None) if kind == "input" \
            else element if kind == "output" else None
        if t.reference == "0":
            place: tuple = ("frame 0",)
        elif producer in self._fed_by_camera and \
                t.reference == self._camera_frame.get(self._fed_by_camera[producer][1]):
            place = ("camera", producer, self._fed_by_camera[producer][1])
        else:
            place = ("unplaced", t.reference)
        self._estimates.append((element, kind, slot, self._path(element, slot), place))
        return True

    def _pose_style(self) -> tuple:
        return (self.rr.Points3D.from_fields(radii=0.01), self.rr.Arrows3D.from_fields(colors=_AXIS_COLOURS))

    def _log_estimates(self, scheduler, t: float) -> None:
        rr = self.rr
        for el, kind, slot, path, place in self._estimates:
            view = scheduler.elements[el]
            stamp = {"input": view.input_time_us, "output": view.output_time_us}.get(kind, lambda s: None)(slot)
            if kind != "memory" and (stamp is None or stamp < 0 or stamp == self._last_estimate.get((el, slot))):
                continue  # memory has no production time: logged every sample
            self._last_estimate[(el, slot)] = stamp
            value = {"input": view.inputs, "output": view.outputs, "memory": view.memory}[kind].get(slot)
            at = t if stamp is None else stamp * 1e-6  # when the value was produced (it arrived then)
            if place[0] == "unplaced":
                path = path + [f"in {place[1]}"]
            if value is None or not np.all(np.isfinite(value)):
                self._at(at)
                self._log(path, rr.Clear(recursive=False))  # no estimate (none, or a NaN fault)
                self._at(t)
                continue
            value = np.asarray(value, dtype=np.float64)
            if place[0] == "camera":
                image_time = self._image_used[place[1]].get(stamp)
                pose = self._camera_pose[place[2]].get(image_time) if image_time is not None else None
                if pose is None:  # its image is unknown: it cannot be placed
                    continue
                value = pose @ value if value.shape == (4, 4) else pose[:3, :3] @ value + pose[:3, 3]
            if place[0] == "unplaced":
                numbers = value if value.shape == (3,) else np.concatenate([value[:3, 3], se3.log3(value[:3, :3])])
                self._series(path, "scalars", at, numbers)
            elif value.shape == (4, 4):
                self._series(path, "pose", at, value, self._pose_style)
            else:
                self._series(path, "point", at, value, lambda: (rr.Points3D.from_fields(radii=0.012, colors=[(255, 80, 200)]),))

    # ---- --record ----
    def _log_records(self, scheduler, t: float) -> None:
        for el, kind, slot in self.records:
            view = scheduler.elements[el]
            value = {"input": view.inputs, "output": view.outputs, "memory": view.memory,
                     "named": view.named_values}[kind].get(slot)
            numbers, _ = _flatten(value)  # images of recorded buffers are the cameras' (logged above)
            if numbers.size:
                self._series(self._path(el, slot), "scalars", t, numbers)

    # ---- faults ----
    def _log_faults(self, t: float) -> None:
        rr = self.rr
        for i, f in enumerate(self.faults):
            state = self._fault_state.get(i)
            if state is None and t >= f.t0:
                self._fault_state[i] = state = "started"
                self._at(f.t0)
                window = f"{f.t0:g} s to the end" if math.isinf(f.t1) else f"{f.t0:g}-{f.t1:g} s"
                self._log(["faults"], rr.TextLog(f"fault {f.text} starts ({window})", level="WARN"))
            if state == "started" and t >= f.t1:
                self._fault_state[i] = "ended"
                self._at(f.t1)
                self._log(["faults"], rr.TextLog(f"fault {f.text} ends: {f.injected} injections", level="WARN"))
            if f.injected != self._fault_counts.get(i):
                self._fault_counts[i] = f.injected
                self._series(["faults", f.text, "injected"], "scalars", t, [float(f.injected)])
