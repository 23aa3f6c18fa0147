"""The live separation watch on real sitl-sim vehicles: two vehicles whose straight missions
cross at one point at the same time. With the watch one of them is held before the
crossing and released after it, and the separation is kept; without it (the feature off)
the same flight violates the separation (and the bodies often touch: both crash)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.core.mission_build import mission_from_items
from gcs.core.reporting import write_report
from gcs.frames import degE7
from gcs.mission.items import MissionItem
from gcs.mission.spec import Goal, Mission, load_mission
from gcs.run.folder import RunFolder
from sitl_sim import Fleet

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

CROSSING = """
name = "two vehicles crossing at the origin"
[world]
bounds_min_m = [-5.2, -5.2, -0.4]
bounds_max_m = [5.2, 5.2, 3.2]
resolution_m = 0.4
[flight]
cruise_speed_mps = 1.0
separation_m = 1.0
body_radius_m = 0.15
[[agents]]
id = "A1"
start_m = [-3.0, 0.0, 0.0]
[[agents]]
id = "A2"
start_m = [0.0, -3.0, 0.0]
[[goals]]
id = "T1"
position_m = [3.0, 0.0, 1.0]
[[goals]]
id = "T2"
position_m = [0.0, 3.0, 1.0]
"""


def _straight(mission: Mission, start: tuple[float, float], goal: tuple[float, float]) -> Any:
    """Take off 1 m above the start, fly straight to the goal at 1 m, land."""
    geo = mission.world.geo_origin
    points = [(*start, 1.0), (*goal, 1.0), (*goal, 1.0)]
    items = []
    for seq, (command, p) in enumerate(zip((22, 16, 21), points, strict=True)):
        lat, lon, alt = geo.world_to_global(np.array(p))
        items.append(MissionItem(seq, command, lat_e7=degE7(lat), lon_e7=degE7(lon), alt_m=alt))
    return tuple(items)


def _fly_crossing(tmp_path: Path, *, watch: bool) -> tuple[dict[str, Any], list[ev.Event]]:
    path = tmp_path / "crossing.toml"
    path.write_text(CROSSING)
    mission = load_mission(path)
    events: list[ev.Event] = []
    bus = ev.EventBus()
    bus.subscribe(events.append)
    core = FleetCore(mission, bus, separation_watch=watch)
    geo = mission.world.geo_origin
    for aid, gid, start, goal in (("A1", "T1", (-3.0, 0.0), (3.0, 0.0)),
                                  ("A2", "T2", (0.0, -3.0), (0.0, 3.0))):  # fmt: skip
        run = core.runs[aid]
        run.goal = Goal(gid, (*goal, 1.0))
        run.mission = mission_from_items(aid, gid, _straight(mission, start, goal), geo, 0.0)
    folder = RunFolder.create(tmp_path / "run")
    with Fleet(path, speed=5, log_dir=tmp_path / "sim") as fleet:
        try:
            core.connect([v.pymavlink_url for v in fleet.vehicles], 60.0,
                         tlog_factory=folder.tlog_factory(lambda s: f"A{s}_sys{s}"))  # fmt: skip
            core.upload()
            core.go()
            result = core.fly_until_done(60.0, land_others_on_fault=False)
            core.wait(core.all_landed, 20.0)
        finally:
            core.close()
    return write_report(core, folder, result), events


def test_the_watch_holds_one_of_two_crossing_vehicles_and_keeps_the_separation(
    tmp_path: Path,
) -> None:
    report, events = _fly_crossing(tmp_path, watch=True)
    holds = [e for e in events if isinstance(e, ev.SeparationHold)]
    releases = [e for e in events if isinstance(e, ev.SeparationRelease)]
    # one of the two yields (the one farther from its goal), before they come within
    # separation, once; it is released once the other has passed
    (hold,) = holds
    assert hold.ok and {hold.agent, hold.yields_to} == {"A1", "A2"}, holds
    assert hold.distance_m > 1.0 and hold.predicted_min_m < 1.0
    assert [(r.agent, r.ok) for r in releases] == [(hold.agent, True)]
    assert releases[0].t_unix_s > holds[0].t_unix_s
    assert report["outcome"] == "success", report["reason"]
    assert not any(v["crashed"] for v in report["vehicles"])
    sep = report["separation"]
    assert sep["min_pair"] == ["A1", "A2"]
    assert sep["min_centre_distance_m"] >= 1.0 - 0.05, sep  # the separation kept
    assert sep["violations"] == []
    assert sep["min_body_distance_m"] == sep["min_centre_distance_m"] - 0.3
    watch = sep["watch"]
    assert watch["holds"] == 1 and watch["releases"] == 1 and not watch["still_held"]
    assert (tmp_path / "run" / "report.png").stat().st_size > 0


def test_without_the_watch_the_crossing_vehicles_violate_the_separation(tmp_path: Path) -> None:
    """The feature off: the same flight violates the separation (the test above keeps it)."""
    report, events = _fly_crossing(tmp_path, watch=False)
    assert not [e for e in events if isinstance(e, ev.SeparationHold | ev.SeparationWarning)]
    sep = report["separation"]
    # the two reach the crossing within a poll or two of each other: always well inside the
    # separation (a contact, both crashed, when the take-offs happen to line up exactly)
    assert sep["min_centre_distance_m"] < 1.0 - 0.05, sep
    assert sep["violations"] == ["A1-A2"]
