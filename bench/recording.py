"""Real inputs recorded once from a short closed-loop run, and plain-Python test doubles that
replay them to the runtime Scheduler (no physics, no rendering).

``record(module, behaviour, ...)`` runs the agent against its MuJoCo world for a fraction of a
second and keeps (a) every reading of every device its real effectors and receptors are bound to
(encoder vectors, camera frames ``{"image", "K"}``) and (b) a snapshot, at the end of the run, of
the input buffers, outputs and memory of every element: the state from which one control step
is computed.
"""
from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

import numpy as np


class _Recorder:
    def __init__(self, device, sink: list) -> None:
        self._device = device
        self._sink = sink
        if hasattr(device, "write"):
            self.write = device.write

    def read(self):
        value = self._device.read()
        self._sink.append(value)
        return value


@dataclass
class Snapshot:
    """One element's state at the end of the recording (the shape of a scheduler's element view)."""

    inputs: dict[str, Any]
    outputs: dict[str, Any]
    memory: dict[str, Any]
    input_times: dict[str, int]  # when each input's value was produced


@dataclass
class Recording:
    behaviour: str
    duration_s: float
    image_size: tuple[int, int]
    readings: dict[str, list] = field(default_factory=dict)  # device name -> readings in order
    elements: dict[str, Snapshot] = field(default_factory=dict)  # element slot -> its state at the end
    time_us: int = 0


def record(module: ModuleType, behaviour: str, duration_s: float = 0.5,
           image_size: tuple[int, int] = (320, 240), world=None) -> Recording:
    """Run the closed loop (harness.run_experiment, in ``world``: a world description, None the
    world.toml beside the module's spec) for ``duration_s`` simulated seconds and record what the devices gave, through the
    harness's hook for wrapping devices (the one fault injection uses)."""
    from easpec.harness.experiment import RunOptions, run_experiment

    rec = Recording(behaviour, duration_s, tuple(image_size))
    kept: list = []

    def recorders(world_sim, devices: dict) -> dict:
        rec.readings.update({name: [] for name in devices})
        return {name: _Recorder(d, rec.readings[name]) for name, d in devices.items()}

    run_experiment(module, RunOptions(behaviour=behaviour, duration_s=duration_s, image_width=image_size[0],
                                      image_height=image_size[1], world=world, monitor=False),
                   faults=recorders, on_scheduler=kept.append)
    (sched,) = kept
    rec.time_us = sched.time_us
    for slot, st in sched.elements.items():
        rec.elements[slot] = Snapshot(dict(st.inputs), dict(st.outputs), dict(st.memory),
                                      {b: t for b in st.inputs if (t := st.input_time_us(b)) is not None})
    return rec


def restore(scheduler, rec: Recording, slot: str, fresh_values: bool = False) -> None:
    """Put element ``slot`` of ``scheduler`` back to its recorded state. ``fresh_values``: its
    inputs and the memory its functions write as new objects (equal values), as a closed loop
    gives them at each step, so that what the runtime keeps for the same objects (the last
    results of operators, poses of read-only joints) helps no more than it would there; the memory
    no function writes stays the same objects, as in a loop."""
    snap = rec.elements[slot]
    inputs, memory = snap.inputs, snap.memory
    if fresh_values:
        written = {f for info in scheduler.elements[slot].instance.definition.functions.values() for f in info.memory}
        inputs = {k: fresh(v) for k, v in inputs.items()}
        memory = {k: fresh(v) if k in written else v for k, v in memory.items()}
    scheduler.load_snapshot(slot, inputs, memory, snap.input_times)


def fresh(value):
    """An equal value of new objects (arrays copied, records and tuples rebuilt)."""
    from easpec.runtime.values import Record

    if isinstance(value, np.ndarray):
        return value.copy()
    if isinstance(value, Record):
        return Record({k: fresh(v) for k, v in value.items()})
    if isinstance(value, tuple):
        return tuple(fresh(v) for v in value)
    return value


class ReplayDevice:
    """A device double: ``read`` returns the recorded readings in turn (cyclically), ``write``
    keeps the last command. Plain Python: no physics, no rendering."""

    def __init__(self, readings: list) -> None:
        self._readings = list(readings)  # none recorded: the device was idle (never read)
        self._i = 0
        self.last_command = None
        self.writes = 0

    def read(self):
        if not self._readings:
            raise RuntimeError("this device gave no readings in the recording, so it has none to replay")
        value = self._readings[self._i]
        self._i = (self._i + 1) % len(self._readings)
        return value

    def write(self, value) -> None:
        self.last_command = value
        self.writes += 1


def replay_devices(rec: Recording, names: dict[str, str] | None = None) -> dict[str, ReplayDevice]:
    """Doubles for the devices of a recording; ``names`` maps recorded name -> name to provide
    (for the synthetic agents a_j, whose devices carry the agent's number)."""
    names = names or {d: d for d in rec.readings}
    return {names[d]: ReplayDevice(rec.readings[d]) for d in rec.readings}


def same_value(a, b, tol: float = 0.0) -> bool:
    """Deep equality of buffer values (arrays within ``tol``), for checking the hand-written step."""
    if a is None or b is None:
        return a is None and b is None
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        a, b = np.asarray(a), np.asarray(b)
        return a.shape == b.shape and bool(np.all(np.abs(a.astype(float) - b.astype(float)) <= tol))
    if isinstance(a, dict):
        return set(a) == set(b) and all(same_value(a[k], b[k], tol) for k in a)
    return a == b
