"""MISSION_START is not idempotent on PX4 (a repeat goes back to item 0): when its ACK is
lost, gcs.link does not send it again once a heartbeat sent after it shows the vehicle
armed in AUTO.MISSION; without such a heartbeat it retries as every command does.
In-process, with a link whose ACKs are all lost."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import LinkError
from gcs.link import commands
from gcs.link.vehicle_state import VehicleSnapshot


class _Silent:
    def get(self, timeout_s: float) -> Any | None:
        time.sleep(min(timeout_s, 0.01))
        return None


class _AckLostLink:
    """Every COMMAND_ACK is lost; the vehicle's heartbeat shows ``mode`` after a send."""

    def __init__(self, mode_after_send: str) -> None:
        self.mav = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
        self.sent: list[int] = []
        self._mode_after = mode_after_send
        self._sent_s: float | None = None

    @contextlib.contextmanager
    def subscribe(self, sysid: int, types: list[str]) -> Iterator[_Silent]:
        yield _Silent()

    def send(self, sysid: int, msg: Any) -> None:
        self.sent.append(int(msg.confirmation))
        self._sent_s = time.monotonic() if self._sent_s is None else self._sent_s

    def snapshot(self, sysid: int) -> VehicleSnapshot:
        after = self._sent_s is not None
        heartbeat_s = time.monotonic() if after else 0.0
        mode = self._mode_after if after else "AUTO.LOITER"
        return VehicleSnapshot(sysid=sysid, mode=mode, armed=True, last_heartbeat_s=heartbeat_s)


def test_a_start_seen_in_the_heartbeat_is_not_sent_again(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(commands, "START_TRY_S", 0.05)
    link = _AckLostLink("AUTO.MISSION")
    commands.start_mission(link, 1)  # type: ignore[arg-type]
    assert link.sent == [0]


def test_without_it_the_start_is_retried(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(commands, "START_TRY_S", 0.01)
    link = _AckLostLink("AUTO.LOITER")
    with pytest.raises(LinkError, match="did not answer MAV_CMD_MISSION_START"):
        commands.start_mission(link, 1)  # type: ignore[arg-type]
    assert link.sent == list(range(commands.COMMAND_RETRIES + 1))
