"""Batteries that run down, on a real sitl-sim process (loopback UDP): a vehicle whose
mission agent has ``endurance_s = 60`` takes off and hovers; its BATTERY_STATUS and SYS_STATUS
report the charge falling (faster than linear in time would on the ground, as it flies), it
warns at BAT_LOW_THR, and at BAT_CRIT_THR it returns and lands on its pad (COM_LOW_BAT_ACT 3).
With the failsafe off (COM_LOW_BAT_ACT 0: warnings only) it hovers on until the battery is
empty, loses thrust and crashes."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import pytest
from mav_raw_client import RawClient, from_system

from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

CMD_ARM, CMD_TAKEOFF = 400, 22
NAN = math.nan
MISSION = """
name = "short battery"
[world]
bounds_min_m = [-3.0, -3.0, 0.0]
bounds_max_m = [3.0, 3.0, 4.0]
resolution_m = 0.5
[planner]
assignment = "routes"
[[agents]]
id = "A1"
start_m = [0.0, 0.0, 0.0]
endurance_s = 60.0
[[goals]]
id = "P1"
position_m = [1.0, 1.0, 1.5]
"""
CHARGE_STATE_OK, CHARGE_STATE_LOW, CHARGE_STATE_CRITICAL = 1, 2, 3


def _hover_until_down(tmp_path: Path, act: int) -> tuple[Any, list[Any], list[str]]:
    """Take off, hold, and wait until the vehicle is down (landed or crashed): its last truth,
    its BATTERY_STATUS messages and its STATUSTEXTs."""
    mission = tmp_path / "battery.toml"
    mission.write_text(MISSION)
    extra = ["--param", f"COM_LOW_BAT_ACT={act}"]
    with Fleet(mission, speed=8, log_dir=tmp_path / "sim", extra_args=extra) as fleet:
        v = fleet.vehicles[0]
        client = RawClient()
        try:
            since = time.monotonic()
            assert client.command_ack(v.listen_port, 1, CMD_ARM, 1.0) == 0
            takeoff = client.command_ack(v.listen_port, 1, CMD_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN)
            assert takeoff == 0
            v.wait_for(lambda s: s.in_air and s.position_world_m[2] > 0.8, 30, "take-off")
            v.wait_for(lambda s: s.crashed or not s.armed, 90, "down")
            truth = v.fresh_truth()
            # the truth comes through shared memory, the messages over UDP: read until the
            # stream has caught up with the truth's time (a loaded machine lags)
            now_ms = truth.t_s * 1000.0

            def caught_up(m: Any) -> bool:
                return from_system(1, "ATTITUDE")(m) and m.time_boot_ms >= now_ms

            assert client.wait_for(caught_up, 20.0, since) is not None
            msgs = [m for _, m in client.messages(since)]
        finally:
            client.close()
    battery = [m for m in msgs if from_system(1, "BATTERY_STATUS")(m)]
    texts = [m.text for m in msgs if from_system(1, "STATUSTEXT")(m)]
    return truth, battery, texts


def test_a_battery_that_runs_down_warns_then_returns_and_lands(tmp_path: Path) -> None:
    truth, battery, texts = _hover_until_down(tmp_path, act=3)
    assert not truth.crashed and truth.mode in ("AUTO.RTL", "AUTO.LAND"), truth
    assert math.dist(truth.position_world_m[0:2], (0.0, 0.0)) < 0.3  # on its pad
    remaining = [m.battery_remaining for m in battery]
    assert remaining[0] >= 95 and min(remaining) <= 7 and remaining == sorted(remaining)[::-1]
    states = [m.charge_state for m in battery]
    # 0.5 Hz of a 60 s pack: 3 % between two reports, so a level may fall between them
    assert CHARGE_STATE_LOW in states and max(states) >= CHARGE_STATE_CRITICAL, states
    flying = [m for m in battery if 10 < m.battery_remaining < 90]
    assert flying and all(900 <= m.current_battery <= 1300 for m in flying)  # ~10 A hover
    low = next(i for i, t in enumerate(texts) if t.startswith("Low battery level"))
    crit = next(i for i, t in enumerate(texts) if t.startswith("Critical battery level"))
    assert low < crit and texts[crit].endswith("failsafe return"), texts


def test_with_the_failsafe_off_an_empty_battery_crashes(tmp_path: Path) -> None:
    truth, battery, texts = _hover_until_down(tmp_path, act=0)
    assert truth.crashed and "battery empty" in (truth.crash_reason or ""), truth
    assert any(t.startswith("Critical battery level") for t in texts)
    assert not any("failsafe" in t for t in texts)
    assert min(m.battery_remaining for m in battery) <= 2
