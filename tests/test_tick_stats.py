"""A worker's tick durations stay in a fixed-size ring: flat memory on long runs."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_sim.errors import SimError
from sitl_sim.process.tick_stats import TickTimes


def test_the_ring_keeps_the_newest_ticks_only() -> None:
    ticks = TickTimes(window=100)
    assert ticks.summary() == (0.0, 0.0)
    for k in range(250):
        ticks.add(float(k))
    kept = ticks.recent()
    assert ticks.count == 250 and kept.size == 100
    assert sorted(kept.tolist()) == [float(k) for k in range(150, 250)]
    median, p99 = ticks.summary()
    assert median == pytest.approx(float(np.median(np.arange(150, 250))))
    assert 247.0 < p99 <= 249.0


def test_a_ring_needs_room() -> None:
    with pytest.raises(SimError):
        TickTimes(window=0)
