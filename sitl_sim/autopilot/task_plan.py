"""The autopilot's plan: the flight task the NMPC follows now, the task factories queued
after it, and what to call when the queue runs dry (e.g. the next mission item)."""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from sitl_sim.autopilot.flight_tasks import TaskFactory
from sitl_sim.autopilot.guidance import Hold, Task
from sitl_sim.dynamics.plant import FloatArray


class TaskPlan:
    """One task now, factories after it, then a callback with the simulated time."""

    def __init__(self) -> None:
        self.task: Task | None = None
        self._queue: deque[TaskFactory] = deque()
        self._on_done: Callable[[float], None] | None = None

    def run(
        self,
        t: float,
        start_m: FloatArray,
        factories: list[TaskFactory],
        then: Callable[[float], None] | None,
    ) -> None:
        """Replace the plan by a sequence of tasks from ``start_m``; ``then`` when all done."""
        self._queue = deque(factories)
        self._on_done = then
        self.task = None
        self.next(t, start_m)

    def next(self, t: float, start_m: FloatArray) -> None:
        """The current task is done: make the next one from ``start_m``, or call ``then``."""
        if self._queue:
            self.task = self._queue.popleft()(start_m, t)
            return
        done, self._on_done = self._on_done, None
        if done is not None:
            done(t)

    def replace(self, task: Task | None) -> None:
        """Follow ``task`` (None: nothing) and forget the queue and its callback."""
        self._queue.clear()
        self._on_done = None
        self.task = task

    def hold_at_target(self, fallback_m: FloatArray) -> None:
        """Hold at the current task's target (no task: at ``fallback_m``), queue forgotten."""
        target = self.task.target_m if self.task is not None else fallback_m
        self.replace(Hold(target))

    def start_point(self, t: float, fallback_m: FloatArray) -> FloatArray:
        """Where a new task starts: the current task's point at ``t``, else ``fallback_m``."""
        return self.task.position_at(t) if self.task is not None else fallback_m.copy()
