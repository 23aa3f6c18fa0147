"""Energy bench (issue 15): does the routing's battery model match the simulator's?

The routing charges each route its duration against the vehicle's ``endurance_s`` (time in
the air, waits in the air and service holds included; a wait on the pad is free). The
simulator drains the battery by rotor power, thrust^1.5 in units of hover power
(:mod:`sitl_sim.dynamics.battery`): climbs and accelerations cost more than a second, descents
less, idling armed on the pad costs 5 %. This bench flies a routes mission on a real
``sitl-sim`` (``gcs fly``, accelerated) and, per vehicle, sets the charge the simulator
reported used (BATTERY_STATUS.current_consumed of its .tlog, in hover seconds) against the
route's planned duration (plan.json's routes: the routing's times), against the flight's
prediction (plan.json's deconfliction: take-off to rest, holds as flown) and against the time
it was armed.

Two cases: the mission as it is, and the hard case for the power model next to it
(``climb``): every other goal raised to CLIMB_ALT_M, above every building, so the routes climb
and descend several metres between goals (``--no-climb`` leaves it out). Prints a table per
case, then ONE JSON line (key ``cases``; per case ``vehicles`` and ``max_abs_error_pct``, the
worst |used / armed - 1|, the power model against flight time).

    .venv/bin/python bench/energy.py [missions/inspection_4uav.toml] [--speed 4]
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pymavlink.dialects.v20 import common  # noqa: E402

from gcs.link.tlog import iter_tlog  # noqa: E402
from gcs.mission.spec import load_mission  # noqa: E402
from sitl_sim.dynamics.battery import CAPACITY_MAH  # noqa: E402

CLIMB_ALT_M = 13.5
"""Height of every other goal in the ``climb`` case (inspection_4uav's tallest block: 10.5 m)."""


def climb_variant(mission: Path, out: Path) -> Path:
    """A copy of ``mission`` (next to its original, so relative paths hold) whose every other
    goal is raised to CLIMB_ALT_M."""
    count = 0

    def raise_goal(m: re.Match[str]) -> str:
        nonlocal count
        count += 1
        if count % 2:
            return m.group(0)
        return f"{m.group(1)}{m.group(2)}, {m.group(3)}, {CLIMB_ALT_M}]"

    text = mission.read_text()
    goals = text.index("[[goals]]")
    pattern = r"(position_m = \[)([-\d.]+), ([-\d.]+), [-\d.]+\]"
    out.write_text(text[:goals] + re.sub(pattern, raise_goal, text[goals:]))
    return out


def used_and_armed(tlog: Path) -> tuple[float, float]:
    """(fraction of a full pack used, at the last BATTERY_STATUS; seconds of simulated time
    the vehicle was armed, from GLOBAL_POSITION_INT's boot time between armed heartbeats)."""
    ids = (
        common.MAVLINK_MSG_ID_BATTERY_STATUS,
        common.MAVLINK_MSG_ID_HEARTBEAT,
        common.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    )
    used_mah = 0
    armed = False
    boot_s = 0.0
    armed_s = 0.0
    last_boot_s: float | None = None
    for _, msg in iter_tlog(tlog, ids):
        if msg.get_srcComponent() != 1:
            continue
        kind = msg.get_msgId()
        if kind == common.MAVLINK_MSG_ID_BATTERY_STATUS:
            used_mah = max(used_mah, int(msg.current_consumed))
        elif kind == common.MAVLINK_MSG_ID_HEARTBEAT:
            armed = bool(msg.base_mode & common.MAV_MODE_FLAG_SAFETY_ARMED)
        else:
            boot_s = msg.time_boot_ms / 1000.0
            if armed and last_boot_s is not None:
                armed_s += boot_s - last_boot_s
            last_boot_s = boot_s
    return used_mah / CAPACITY_MAH, armed_s


def fly(mission: Path, speed: float, out: Path) -> int:
    """``gcs fly`` the mission into ``out``; its exit code."""
    cmd = [sys.executable, "-m", "gcs", "fly", str(mission), "--speed", str(speed)]
    cmd += ["--out", str(out)]
    print(f"flying {mission} at {speed}x (gcs fly, embedded sitl-sim)...", file=sys.stderr)
    return subprocess.run(cmd, cwd=ROOT, stdout=subprocess.DEVNULL).returncode


def measure(mission_path: Path, run: Path) -> dict[str, dict[str, Any]]:
    """Per agent: planned duration, armed time and charge used (hover seconds)."""
    mission = load_mission(mission_path)
    plan = json.loads((run / "plan.json").read_text())
    out: dict[str, dict[str, Any]] = {}
    for agent in mission.agents:
        route = plan["routes"].get(agent.id)
        tlogs = sorted(run.glob(f"{agent.id}_sys*.tlog"))
        if route is None or not route["goals"] or not tlogs:
            continue
        used_frac, armed_s = used_and_armed(tlogs[0])
        used_s = used_frac * agent.endurance_s
        planned_s = float(route["duration_s"])
        dec = plan["deconfliction"]
        takeoff_s = float(route["depart_s"]) + float(dec["added_delay_s"].get(agent.id, 0.0))
        predicted_s = float(dec["ends_s"][agent.id]) - takeoff_s
        out[agent.id] = {
            "planned_s": planned_s,
            "predicted_s": predicted_s,
            "armed_s": armed_s,
            "used_hover_s": used_s,
            "used_over_planned": used_s / planned_s,
            "used_over_predicted": used_s / predicted_s,
            "used_over_armed": used_s / armed_s if armed_s > 0 else None,
        }
    return out


def print_case(name: str, vehicles: dict[str, dict[str, Any]]) -> None:
    print(f"{name}:")
    print(
        f"{'agent':>6} {'planned s':>10} {'predicted s':>12} {'armed s':>8} {'used hover s':>13}"
        f" {'used/planned':>13} {'used/predicted':>15} {'used/armed':>11}"
    )
    for aid, v in vehicles.items():
        per_armed = v["used_over_armed"]
        print(
            f"{aid:>6} {v['planned_s']:10.1f} {v['predicted_s']:12.1f} {v['armed_s']:8.1f}"
            f" {v['used_hover_s']:13.1f} {v['used_over_planned']:13.3f}"
            f" {v['used_over_predicted']:15.3f} {per_armed if per_armed else float('nan'):11.3f}"
        )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mission", nargs="?", default="missions/inspection_4uav.toml")
    parser.add_argument("--speed", type=float, default=4.0, help="simulation speed-up")
    parser.add_argument("--no-climb", action="store_true", help="leave out the climb case")
    args = parser.parse_args(argv)
    mission = (ROOT / args.mission).resolve()
    cases: dict[str, Any] = {}
    failed = False
    with tempfile.TemporaryDirectory() as tmp:
        missions = {"as given": mission}
        if not args.no_climb:
            climb = mission.with_name(f".energy-climb-{Path(tmp).name}.toml")
            missions["climb"] = climb_variant(mission, climb)
        try:
            for name, path in missions.items():
                run = Path(tmp) / name.replace(" ", "-")
                code = fly(path, args.speed, run)
                if code != 0:
                    print(f"{name}: gcs fly exited {code}", file=sys.stderr)
                    failed = True
                vehicles = measure(path, run)
                print_case(name, vehicles)
                errors = [
                    abs(v["used_over_armed"] - 1.0)
                    for v in vehicles.values()
                    if v["used_over_armed"] is not None
                ]
                cases[name] = {
                    "flight_exit_code": code,
                    "vehicles": vehicles,
                    "max_abs_error_pct": 100 * max(errors) if errors else None,
                    "used_over_planned_min": min(
                        (v["used_over_planned"] for v in vehicles.values()), default=None
                    ),
                }
        finally:
            for path in missions.values():
                if path != mission:
                    path.unlink(missing_ok=True)
    summary = {"bench": "energy", "mission": args.mission, "speed": args.speed, "cases": cases}
    print(json.dumps(summary))
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
