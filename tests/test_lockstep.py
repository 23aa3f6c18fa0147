"""Workers in step (sitl_sim.process.lockstep): a worker ahead of the slowest waits for it, so the
vehicles of different workers share one fleet time."""

from __future__ import annotations

import multiprocessing as mp

from sitl_sim.process.lockstep import SLACK_TICKS, Lockstep, create


def test_a_worker_ahead_of_the_slowest_waits_and_one_alone_never_does() -> None:
    raw = create(mp.get_context("spawn"), 2)
    fast, slow = Lockstep(raw, 0), Lockstep(raw, 1)
    fast.publish(100)
    slow.publish(100 - SLACK_TICKS)
    assert not fast.ahead(100)  # within the slack
    slow.publish(90)
    assert fast.ahead(100) and not slow.ahead(90)
    slow.publish(100)
    assert not fast.ahead(101)
    alone = Lockstep(create(mp.get_context("spawn"), 1), 0)
    alone.publish(5000)
    assert not alone.ahead(5001)
