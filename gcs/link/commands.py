"""COMMAND_LONG with COMMAND_ACK, retries, and the PX4 commands the ground station uses.

A command is sent, then its COMMAND_ACK awaited for ``timeout_s``; without an answer it is
sent again (confirmation incremented) up to ``retries`` times (COMMAND_RETRIES: more than
the 3 clients usually make, since a try fails when the command or its ACK is lost: at 20 %
loss each way p = 0.36, and 4 tries fail 1.7 % of the commands, one per round of a
16-vehicle fleet; 9 tries fail 1e-4, at 30 % loss 0.2 %). An ACK with a result other
than ACCEPTED raises :class:`CommandDenied` naming the MAV_RESULT; IN_PROGRESS extends the
wait. No answer at all raises :class:`LinkError`: "denied" and "no answer" never mix.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import CommandDenied, LinkError
from gcs.link.connection import GCS_SYSTEM_ID, Link

MAV = mavlink2
"""MAVLink ids are pymavlink's (``MAV.MAV_CMD_NAV_LAND``, ...); PX4's modes are mavutil's."""
MAV_CMD_COMPONENT_ARM_DISARM = MAV.MAV_CMD_COMPONENT_ARM_DISARM
COMMAND_RETRIES = 8
START_TRY_S = 1.2
"""How long one MISSION_START try waits for its ACK (a heartbeat comes every second), s."""
PX4_MAIN_AUTO = mavutil.PX4_CUSTOM_MAIN_MODE_AUTO
PX4_AUTO_LOITER = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_LOITER
PX4_AUTO_MISSION = mavutil.PX4_CUSTOM_SUB_MODE_AUTO_MISSION


def result_name(result: int) -> str:
    """MAV_RESULT value as its enum name."""
    entry = mavlink2.enums["MAV_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_RESULT_{result}"


def command_name(command: int) -> str:
    """MAV_CMD value as its enum name."""
    entry = mavlink2.enums["MAV_CMD"].get(command)
    return entry.name if entry is not None else f"MAV_CMD_{command}"


def send_command(
    link: Link,
    sysid: int,
    command: int,
    params: tuple[float, ...] = (),
    *,
    timeout_s: float = 0.5,
    retries: int = COMMAND_RETRIES,
    took_effect: Callable[[], bool] | None = None,
) -> None:
    """Send COMMAND_LONG to component 1 of a vehicle and wait for an ACCEPTED ack.

    ``took_effect``: for a command that is not idempotent, True once the vehicle's state
    shows it was executed; it is then not re-sent even if its ACK was lost."""
    p = [float(v) for v in params] + [0.0] * (7 - len(params))
    with link.subscribe(sysid, ["COMMAND_ACK"]) as sub:
        for attempt in range(retries + 1):
            if attempt > 0 and took_effect is not None and took_effect():
                return
            link.send(sysid, link.mav.command_long_encode(sysid, 1, command, attempt, *p))
            deadline = time.monotonic() + timeout_s
            while (left := deadline - time.monotonic()) > 0:
                ack = sub.get(left)
                if ack is None or ack.command != command or not _for_us(ack):
                    continue
                if ack.result == MAV.MAV_RESULT_IN_PROGRESS:
                    deadline = time.monotonic() + timeout_s
                    continue
                if ack.result != MAV.MAV_RESULT_ACCEPTED:
                    raise CommandDenied(
                        f"system id {sysid} denied {command_name(command)}: "
                        f"{result_name(ack.result)}",
                        int(ack.result),
                    )
                return
    raise LinkError(
        f"system id {sysid} did not answer {command_name(command)} "
        f"({retries + 1} tries, {timeout_s:g} s each)"
    )


def _for_us(ack: object) -> bool:
    target = getattr(ack, "target_system", 0)
    return target in (0, GCS_SYSTEM_ID)


def arm(link: Link, sysid: int) -> None:
    """Arm a vehicle."""
    send_command(link, sysid, MAV_CMD_COMPONENT_ARM_DISARM, (1.0,))


def disarm(link: Link, sysid: int) -> None:
    """Disarm a vehicle."""
    send_command(link, sysid, MAV_CMD_COMPONENT_ARM_DISARM, (0.0,))


def set_px4_mode(link: Link, sysid: int, main: int, sub: int = 0) -> None:
    """DO_SET_MODE with a PX4 main and sub mode. When its ACKs are lost, a heartbeat sent
    after the first try that shows the mode is as good as an ACK: not sent again."""
    sent_s = time.monotonic()
    custom_mode = (main << 16) | (sub << 24)

    def in_mode() -> bool:
        snap = link.snapshot(sysid)
        return snap.last_heartbeat_s > sent_s and snap.custom_mode == custom_mode

    send_command(
        link, sysid, MAV.MAV_CMD_DO_SET_MODE, (MAV.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub),
        took_effect=in_mode,
    )  # fmt: skip


def start_mission(link: Link, sysid: int) -> None:
    """MISSION_START from item 0; AUTO.MISSION mode if the vehicle lacks the command.

    PX4 runs a repeated MISSION_START again (back to item 0), so a try whose ACK was lost is
    not repeated once a heartbeat sent after it shows the vehicle armed in AUTO.MISSION; a
    try waits START_TRY_S, longer than the heartbeat period, so that one can come."""
    sent_s = time.monotonic()

    def started() -> bool:
        snap = link.snapshot(sysid)
        return snap.last_heartbeat_s > sent_s and snap.armed and snap.mode == "AUTO.MISSION"

    try:
        send_command(
            link, sysid, MAV.MAV_CMD_MISSION_START, (0.0, 0.0), timeout_s=START_TRY_S,
            took_effect=started,
        )  # fmt: skip
    except CommandDenied as exc:
        if exc.result != MAV.MAV_RESULT_UNSUPPORTED:
            raise
        set_px4_mode(link, sysid, PX4_MAIN_AUTO, PX4_AUTO_MISSION)


def hold(link: Link, sysid: int) -> None:
    """Hold position (AUTO.LOITER)."""
    set_px4_mode(link, sysid, PX4_MAIN_AUTO, PX4_AUTO_LOITER)


def land(link: Link, sysid: int) -> None:
    """Land where the vehicle is."""
    send_command(link, sysid, MAV.MAV_CMD_NAV_LAND, (0.0, 0.0, 0.0, float("nan")) + (0.0,) * 3)


def return_to_launch(link: Link, sysid: int) -> None:
    """Return to the launch position and land."""
    send_command(link, sysid, MAV.MAV_CMD_NAV_RETURN_TO_LAUNCH)


def set_message_interval(link: Link, sysid: int, msg_id: int, interval_s: float) -> None:
    """SET_MESSAGE_INTERVAL for one message id."""
    send_command(link, sysid, MAV.MAV_CMD_SET_MESSAGE_INTERVAL, (msg_id, interval_s * 1e6))
