"""gcs.run.signals and gcs.link.heartbeat in-process: SIGTERM / SIGHUP become the KeyboardInterrupt
of Ctrl-C once, the previous handlers come back, and the heartbeat thread keeps beating
while the main thread is busy (the real-process tests: test_fly_signals.py)."""

from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from gcs.link.heartbeat import gcs_heartbeats
from gcs.run.signals import Terminated, call_on_terminate, terminate_as_interrupt


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP])
def test_first_signal_interrupts_later_ones_are_ignored(sig: signal.Signals) -> None:
    before = {s: signal.getsignal(s) for s in (signal.SIGTERM, signal.SIGHUP)}
    with terminate_as_interrupt() as received:
        with pytest.raises(KeyboardInterrupt) as caught:
            os.kill(os.getpid(), sig)
            time.sleep(5.0)  # interrupted at once
        assert isinstance(caught.value, Terminated) and caught.value.signum == sig
        os.kill(os.getpid(), sig)  # a second one (a closed terminal sends SIGHUP twice)
        os.kill(os.getpid(), signal.SIGTERM)
        assert received == [sig, sig, signal.SIGTERM]
    assert {s: signal.getsignal(s) for s in before} == before


def test_call_on_terminate_calls_back() -> None:
    got: list[int] = []
    with call_on_terminate(got.append):
        os.kill(os.getpid(), signal.SIGTERM)
    assert got == [signal.SIGTERM]


class _Link:
    def __init__(self) -> None:
        self.sent = threading.Semaphore(0)

    def send_gcs_heartbeats(self) -> None:
        self.sent.release()


def test_heartbeats_go_on_while_the_main_thread_blocks() -> None:
    link: _Link | None = None
    with gcs_heartbeats(lambda: link, period_s=0.01):
        link = _Link()
        for _ in range(3):  # three beats while this thread only waits
            assert link.sent.acquire(timeout=10.0)
