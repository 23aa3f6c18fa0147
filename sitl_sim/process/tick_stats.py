"""Tick durations of a simulator worker, in a fixed-size ring (memory stays flat on long runs)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from sitl_sim.errors import SimError

TICK_WINDOW = 1 << 16
"""Ticks kept: the newest 65 536 (about 55 simulated minutes at 20 Hz)."""


class TickTimes:
    """The durations of the newest ``window`` ticks, milliseconds."""

    def __init__(self, window: int = TICK_WINDOW) -> None:
        if window < 1:
            raise SimError(f"window must be at least 1, got {window}")
        self._ms = np.zeros(window, dtype=np.float64)
        self.count = 0
        """Ticks recorded so far (also those no longer kept)."""

    def add(self, ms: float) -> None:
        """Record one tick's duration."""
        self._ms[self.count % len(self._ms)] = ms
        self.count += 1

    def recent(self) -> NDArray[np.float64]:
        """The durations still kept (a copy; not in time order once the ring wrapped)."""
        return self._ms[: min(self.count, len(self._ms))].copy()

    def summary(self) -> tuple[float, float]:
        """Median and 99th percentile of the kept ticks (0, 0 before any tick)."""
        kept = self.recent()
        if kept.size == 0:
            return 0.0, 0.0
        return float(np.median(kept)), float(np.percentile(kept, 99))
