"""In-flight re-assignment is deconflicted: a vehicle hovering where it is on the new path
(held, or lost but still flying) is an obstacle (hand-made link snapshots, no I/O)."""

from __future__ import annotations

from pathlib import Path

import pytest
from deconflict_support import write_mission

from gcs.core.fleet import FleetCore
from gcs.core.reassign import Reassignment, continuation_missions, deconflict_replan
from gcs.link.vehicle_state import VehicleSnapshot
from gcs.mission.spec import Vec3, load_mission
from gcs.planning.plan import plan_mission


class _Link:
    def __init__(self, where: dict[int, tuple[Vec3, str]]) -> None:
        self.where = where

    def snapshot(self, sysid: int) -> VehicleSnapshot:
        p, state = self.where[sysid]
        return VehicleSnapshot(sysid=sysid, p_world_m=p, landed_state=state, mission_seq=0)

    def sysids(self) -> list[int]:
        return list(self.where)


@pytest.mark.parametrize("mark", ["held", "lost"])
def test_a_hovering_vehicle_on_the_new_path_is_avoided(tmp_path: Path, mark: str) -> None:
    path = write_mission(
        tmp_path / "m.toml", ((-6.0, -4.0, -1.0), (6.0, 4.0, 2.2)), [],
        [(-5.0, 0.0, 0.0), (0.0, -3.0, 0.0)], [(5.0, 0.0, 1.0)],
    )  # fmt: skip
    mission = load_mission(path)
    core = FleetCore(mission)
    here: Vec3 = (-4.0, 0.0, 1.0)
    core.link = _Link({1: (here, "IN_AIR"), 2: ((0.0, 0.0, 1.0), "IN_AIR")})  # type: ignore[assignment]
    # hovers right on A1's straight line to T1: held, or lost (silent) but still in the air
    setattr(core.runs["A2"], mark, True)
    starts = {"A1": here}
    plan = plan_mission(
        mission, starts_m=starts, agent_ids=["A1"], goal_ids=["T1"], world=core.world()
    )
    assert plan.deconfliction is None  # in flight: the caller deconflicts
    plan = deconflict_replan(core, plan, starts)
    dec = plan.deconfliction
    assert dec is not None
    assert [(c.a, c.b) for c in dec.conflicts_before] == [("A1", "A2")]
    assert not dec.unresolved and dec.predicted_min_separation_m >= 1.0 - 1e-3
    assert dec.schedule["A1"].replanned
    re = Reassignment(0.0, None, "test", {}, {"A1": "T1"}, {}, 0.0, (), 0.0, plan=plan)
    missions = continuation_missions(core, re)
    mission_a1, airborne = missions["A1"]
    assert airborne and mission_a1.items[0].command == 16  # no take-off in the air
