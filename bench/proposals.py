"""Local experiments for proposed changes to files the benchmarks may not edit (runtime/scheduler.py,
compiler/, templates): each is a subclass or a copy here, measured by bench/run.py side by side
with the real thing and checked to compute the same states.

* ``LeanScheduler`` (proposal for runtime/scheduler.py): the same tick semantics, with
  - transport only along the links of producers that committed at this tick (the others' output
    buffers did not change), through (consumer dict, key, producer dict, key) tuples prepared once
    instead of four dictionary look-ups per link and tick;
  - the next event time kept in a heap of element ticks instead of a scan of all elements, twice
    per tick;
  so that a tick costs what its due elements cost, not what the whole agent (or a system of N
    agents) costs.
"""
from __future__ import annotations

import heapq
from collections import defaultdict

from easpec.runtime.scheduler import Scheduler

_NEVER = 2**62


class LeanScheduler(Scheduler):
    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        order = {slot: i for i, slot in enumerate(self.elements)}
        self._order = order
        self._heap = [(e.next_tick_us, order[slot], slot) for slot, e in self.elements.items()
                      if e.next_tick_us < _NEVER]
        heapq.heapify(self._heap)
        self._out_links: dict[str, list] = defaultdict(list)
        for ln in self.agent.links:
            p, c = self.elements[ln.producer], self.elements[ln.consumer]
            self._out_links[ln.producer].append((c.inputs, c.input_times, ln.consumer_buffer,
                                                 p.outputs, p.output_times, ln.producer_buffer))

    def next_event_us(self) -> int:
        return self._heap[0][0] if self._heap else _NEVER

    def tick(self) -> list[str]:
        heap = self._heap
        now = heap[0][0]
        self.time_us = now
        due_keys = []
        while heap and heap[0][0] == now:
            due_keys.append(heapq.heappop(heap))
        due = [self.elements[slot] for _, _, slot in sorted(due_keys, key=lambda k: k[1])]
        results = [(e, *self._compute(e)) for e in due if e.device is not None or self._ready(e)]
        for e, outputs, memory in results:  # commit together: instant i+1
            self._commit(e, outputs, memory, now)
        for e, _, _ in results:  # transport: only what changed
            for c_in, c_times, c_key, p_out, p_times, p_key in self._out_links.get(e.instance.slot, ()):
                c_in[c_key] = p_out[p_key]
                c_times[c_key] = p_times.get(p_key, -1)
        for e in due:
            e.next_tick_us += e.instance.period_us
            heapq.heappush(heap, (e.next_tick_us, self._order[e.instance.slot], e.instance.slot))
        return [e.instance.slot for e, _, _ in results]


def same_state(a: Scheduler, b: Scheduler) -> bool:
    """Two schedulers of the same agent hold the same buffers, memories and clocks."""
    import numpy as np

    def same(x, y) -> bool:
        if x is None or y is None:
            return x is None and y is None
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            return np.array_equal(np.asarray(x), np.asarray(y))
        if isinstance(x, (tuple, list)) and isinstance(y, (tuple, list)):
            return len(x) == len(y) and all(same(u, v) for u, v in zip(x, y))
        if hasattr(x, "keys") and hasattr(y, "keys"):
            return set(x.keys()) == set(y.keys()) and all(same(x[k], y[k]) for k in x.keys())
        return x == y or type(x).__name__ == "KinematicModel"

    if a.time_us != b.time_us or set(a.elements) != set(b.elements):
        return False
    for slot, ea in a.elements.items():
        eb = b.elements[slot]
        if ea.step != eb.step or ea.next_tick_us != eb.next_tick_us:
            return False
        for d in ("inputs", "outputs", "memory"):
            if not same(getattr(ea, d), getattr(eb, d)):
                return False
    return True
