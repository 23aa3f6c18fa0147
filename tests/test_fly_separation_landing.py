"""A held vehicle is never landed onto another: its straight descent is checked against every
vehicle known (on the ground, in the air, wrecks) before the end-of-flight landing."""

from __future__ import annotations

from pathlib import Path

from deconflict_support import write_mission

from gcs.core import events as ev
from gcs.core.fleet import FleetCore
from gcs.core.safe_landing import Vec3, landing_blocker, split_landings
from gcs.link.vehicle_state import VehicleSnapshot
from gcs.mission.spec import load_mission


def test_a_vehicle_under_a_held_one_blocks_its_landing() -> None:
    where = {
        "A1": (0.0, 0.0, 2.0),  # held, hovering
        "A2": (0.3, 0.2, 0.0),  # landed at its goal under A1
        "A3": (5.0, 0.0, 1.0),  # held, nothing under it
        "A4": (5.6, 0.0, 3.0),  # above A3: A3's way down stays clear
    }
    under = landing_blocker("A1", where, 1.0)
    assert under is not None and under[0] == "A2" and abs(under[1] - 0.3606) < 1e-3
    clear, blocked = split_landings(["A1", "A3", "A4"], where, 1.0)
    assert clear == ["A3"]
    assert set(blocked) == {"A1", "A4"} and blocked["A4"][0] == "A3"


def test_side_by_side_or_far_enough_is_clear() -> None:
    where = {"A1": (0.0, 0.0, 1.0), "A2": (0.8, 0.0, 1.0), "A3": (1.2, 1.0, 0.0)}
    assert landing_blocker("A1", where, 1.0) is None  # A2 at its height, A3 1.56 m away
    assert split_landings(["A1", "A2"], where, 1.0)[0] == ["A1", "A2"]


class _Link:
    """The few link calls the end-of-flight landing makes, recorded."""

    def __init__(self, where: dict[int, tuple[Vec3, str]]) -> None:
        self.where = where
        self.landed: list[int] = []

    def sysids(self) -> list[int]:
        return sorted(self.where)

    def snapshot(self, sysid: int) -> VehicleSnapshot:
        p, state = self.where[sysid]
        return VehicleSnapshot(sysid=sysid, p_world_m=p, landed_state=state, armed=True)

    def land(self, sysid: int) -> None:
        self.landed.append(sysid)


def test_the_core_lands_only_held_vehicles_with_nothing_under_them(tmp_path: Path) -> None:
    path = write_mission(
        tmp_path / "m.toml", ((-6.0, -4.0, -1.0), (6.0, 4.0, 2.2)), [],
        [(-5.0, 0.0, 0.0), (0.0, -3.0, 0.0), (3.0, 3.0, 0.0)],
        [(0.0, 0.0, 1.0), (2.0, 0.0, 1.0), (-2.0, 2.0, 1.0)],
    )  # fmt: skip
    bus = ev.EventBus()
    alerts: list[str] = []
    bus.subscribe(lambda e: alerts.append(e.message) if isinstance(e, ev.Alert) else None)
    core = FleetCore(load_mission(path), bus)
    link = _Link({
        1: ((0.1, 0.0, 0.0), "ON_GROUND"),  # A1 landed at its goal
        2: ((0.3, 0.2, 1.5), "IN_AIR"),  # A2 held right above it
        3: ((-2.0, 2.0, 1.0), "IN_AIR"),  # A3 held with nothing under it
    })  # fmt: skip
    core.link = link  # type: ignore[assignment]
    core.wait = lambda until, timeout_s, **kw: True  # type: ignore[method-assign]
    core.runs["A2"].held = core.runs["A3"].held = True
    still_up = core.land_held(1.0)
    assert link.landed == [3]
    assert "A2" not in still_up and "A2" in core.left_hovering  # safe where it hovers
    assert any(m.startswith("A2 not landed: A1 is 0.28 m under it") for m in alerts), alerts
