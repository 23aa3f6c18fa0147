"""Workers in step: no worker's simulated time runs ahead of the slowest worker's.

Each worker paces its own clock against the wall. Under load one worker can fall behind
(its clock then re-anchors and drops simulated time), and its vehicles would live seconds
in the past of the others': schedules made for one fleet time would slip between vehicles
of different workers, which no real fleet does. The Supervisor shares one array of every
worker's tick (:func:`create`); a worker that is more than ``SLACK_TICKS`` ahead of the
slowest waits for it (answering packets meanwhile), so the whole fleet runs at the pace of
its slowest worker. A worker that stops ticking (stuck, dying) is waited for at most
``MAX_WAIT_S`` per tick; the Supervisor stops the simulator when a worker dies.
"""

from __future__ import annotations

import time
from typing import Any

SLACK_TICKS = 2
"""How many ticks a worker may run ahead of the slowest one."""
MAX_WAIT_S = 1.0
"""Longest wall time a worker waits for the others on one tick, s."""
STALL_S = 1.0
"""A worker whose tick has not moved for this long (stopped, stuck) is not waited for until
it moves again: the others' vehicles fly and talk on, s."""


def create(ctx: Any, n_workers: int) -> Any:
    """The shared array of every worker's tick (a lock-free RawArray of int64)."""
    return ctx.RawArray("q", max(1, n_workers))


class Lockstep:
    """One worker's view of the shared ticks."""

    def __init__(self, raw: Any, worker_id: int) -> None:
        self._raw = raw
        self._id = worker_id
        self._seen = [int(v) for v in raw]
        self._moved_s = [time.monotonic()] * len(raw)

    def publish(self, tick: int) -> None:
        """This worker has reached ``tick``."""
        self._raw[self._id] = tick

    def ahead(self, tick: int) -> bool:
        """True while a worker at ``tick`` is more than SLACK_TICKS ahead of the slowest
        worker that still ticks (one stalled for STALL_S is not waited for)."""
        now = time.monotonic()
        live = []
        for i, value in enumerate(self._raw):
            if value != self._seen[i]:
                self._seen[i], self._moved_s[i] = int(value), now
            if i == self._id or now - self._moved_s[i] <= STALL_S:
                live.append(int(value))
        return tick > min(live) + SLACK_TICKS
