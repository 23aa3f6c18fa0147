"""MISSION_START is not idempotent on PX4 (a repeat goes back to item 0): when its ACK is
lost, gcs.link does not send it again once a heartbeat sent after it shows the vehicle
armed in AUTO.MISSION; without such a heartbeat it retries as every command does. A mode
change (DO_SET_MODE, e.g. hold) whose ACKs are lost succeeds once a heartbeat after it shows
the mode. In-process, with a link whose ACKs are all lost."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from functools import partial
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import LinkError
from gcs.link import commands
from gcs.link.vehicle_state import VehicleSnapshot

LOITER = (commands.PX4_MAIN_AUTO << 16) | (commands.PX4_AUTO_LOITER << 24)
"""PX4's custom_mode of AUTO.LOITER."""
MISSION = (commands.PX4_MAIN_AUTO << 16) | (commands.PX4_AUTO_MISSION << 24)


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
        custom = {"AUTO.LOITER": LOITER, "AUTO.MISSION": MISSION}[mode]
        return VehicleSnapshot(
            sysid=sysid, mode=mode, custom_mode=custom, armed=True, last_heartbeat_s=heartbeat_s
        )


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


def test_a_hold_whose_acks_are_lost_succeeds_on_the_heartbeat() -> None:
    link = _AckLostLink("AUTO.LOITER")
    commands.hold(link, 1)  # type: ignore[arg-type]
    assert link.sent == [0]  # the second try finds the mode in a heartbeat after the first


def test_a_hold_the_heartbeat_does_not_show_is_retried_then_fails(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(commands, "send_command", partial(commands.send_command, timeout_s=0.01))
    link = _AckLostLink("AUTO.MISSION")
    with pytest.raises(LinkError, match="did not answer MAV_CMD_DO_SET_MODE"):
        commands.hold(link, 1)  # type: ignore[arg-type]
    assert link.sent == list(range(commands.COMMAND_RETRIES + 1))
