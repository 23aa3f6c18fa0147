"""Helpers of the deconfliction tests: small missions written as TOML, and paths planned
for given agent-goal pairs (bypassing the assignment, to force head-on and swap cases)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from gcs.mission.spec import Mission, load_mission
from gcs.planning.costmodel import cell_costs
from gcs.planning.deconflict.schedule import Deconfliction, deconflict_paths
from gcs.planning.plan import plan_mission
from gcs.planning.plan_types import PathPlan
from gcs.planning.world import VoxelWorld

Box = tuple[tuple[float, float, float], tuple[float, float, float]]
Point = tuple[float, float, float]


def write_mission(
    path: Path,
    bounds: Box,
    boxes: Sequence[Box],
    starts: Sequence[Point],
    goals: Sequence[Point],
    flight: str = "",
    risk: int = 1,
) -> Path:
    """A mission file with box obstacles, agents A1.. and goals T1.."""
    lines = [
        'name = "test"',
        "[world]",
        f"bounds_min_m = {list(bounds[0])}",
        f"bounds_max_m = {list(bounds[1])}",
        "resolution_m = 0.4",
    ]
    for lo, hi in boxes:
        lines += [
            "[[world.obstacles]]",
            'kind = "box"',
            f"min_m = {list(lo)}",
            f"max_m = {list(hi)}",
        ]
    lines += [
        "[planner]",
        f"risk_radius_vox = {risk}",
        "[flight]",
        "cruise_speed_mps = 1.0",
        flight,
    ]
    for i, s in enumerate(starts, 1):
        lines += ["[[agents]]", f'id = "A{i}"', f"start_m = {list(s)}"]
    for i, g in enumerate(goals, 1):
        lines += ["[[goals]]", f'id = "T{i}"', f"position_m = {list(g)}"]
    path.write_text("\n".join(lines) + "\n")
    return path


def forced_paths(mission: Mission, pairs: Sequence[tuple[str, str]]) -> dict[str, PathPlan]:
    """The D*+ path of each given (agent, goal) pair, each planned on its own."""
    world = VoxelWorld.from_spec(mission.world)
    out: dict[str, PathPlan] = {}
    for a, g in pairs:
        plan = plan_mission(mission, agent_ids=[a], goal_ids=[g], world=world, deconflict=False)
        out[a] = plan.paths[a]
    return out


def deconflict_forced(
    mission: Mission, pairs: Sequence[tuple[str, str]], *, enabled: bool = True
) -> Deconfliction:
    """Deconfliction of the given pairs flown from the mission's pads."""
    world = VoxelWorld.from_spec(mission.world)
    cost = cell_costs(world.occupancy, mission.planner)
    paths = forced_paths(mission, pairs)
    pads = {a.id: a.start_m for a in mission.agents}
    return deconflict_paths(mission, world, cost, paths, pads, enabled=enabled)


def load(path: Path | str) -> Mission:
    """load_mission, re-exported for the tests."""
    return load_mission(path)
