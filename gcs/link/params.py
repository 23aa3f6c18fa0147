"""PARAM_SET with its PARAM_VALUE echo: the vehicle parameters the ground station sets.

MAVLink's parameter protocol answers a PARAM_SET with the parameter's PARAM_VALUE (its new
value, or the old one when the vehicle refused it). The set is sent again, up to
``retries`` times, until an echo with the asked value arrives; an echo with another value
is a refusal (:class:`gcs.errors.CommandDenied`), none at all a :class:`LinkError`.
"""

from __future__ import annotations

import math
import time

from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import CommandDenied, LinkError
from gcs.link.commands import COMMAND_RETRIES
from gcs.link.connection import Link

PARAM_TOLERANCE = 1e-4
"""Relative difference between asked and echoed value that still counts as set (REAL32)."""


def set_param_real32(
    link: Link,
    sysid: int,
    name: str,
    value: float,
    *,
    timeout_s: float = 0.5,
    retries: int = COMMAND_RETRIES,
) -> None:
    """Set a REAL32 parameter of component 1 of a vehicle and wait until it echoes it.

    An echo of another value is a refusal only if no echo of the value asked for follows
    within the attempt's time: a late echo of an earlier PARAM_SET (a retry answered after
    its caller gave up, on a loaded link) is not this one's answer."""
    param_id = name.encode("ascii")
    kind = mavlink2.MAV_PARAM_TYPE_REAL32
    with link.subscribe(sysid, ["PARAM_VALUE"]) as sub:
        for _attempt in range(retries + 1):
            link.send(sysid, link.mav.param_set_encode(sysid, 1, param_id, float(value), kind))
            deadline = time.monotonic() + timeout_s
            other: float | None = None
            while (left := deadline - time.monotonic()) > 0:
                echo = sub.get(left)
                if echo is None or _name(echo.param_id) != name:
                    continue
                if math.isclose(float(echo.param_value), value, rel_tol=PARAM_TOLERANCE):
                    return
                other = float(echo.param_value)
            if other is not None:
                raise CommandDenied(
                    f"system id {sysid} refused {name} = {value:g} (still {other:g})"
                )
    raise LinkError(f"system id {sysid} did not answer PARAM_SET {name} ({retries + 1} tries)")


def _name(param_id: object) -> str:
    if isinstance(param_id, bytes):
        param_id = param_id.decode("ascii", "replace")
    return str(param_id).rstrip("\x00")
