"""Helpers of the deconfliction tests: small missions written as TOML, paths planned
for given agent-goal pairs (bypassing the assignment, to force head-on and swap cases), and
the flown minimum separation of a run."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from gcs.link.tlog import read_track
from gcs.mission.box_toml import box_mission_toml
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
    """A mission file with box obstacles, agents A1.. and goals T1.. (the bench's writer)."""
    path.write_text(
        box_mission_toml(
            "test", bounds, boxes, starts, goals, flight_lines=[flight], risk_radius_vox=risk
        )
    )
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


def flown_min_separation_m(run: Path, mission_path: Path) -> tuple[float, str]:
    """Smallest distance between two vehicles' recorded centres at the same wall time (from
    the run's .tlogs: the reported positions, noise included), and the pair (``A1-A2``)."""
    geo = load_mission(mission_path).world.geo_origin
    tracks = {}
    for tlog in sorted(run.glob("*_sys*.tlog")):
        samples = read_track(tlog, geo)
        t = np.array([s.t_wall_s for s in samples])
        p = np.array([s.p_world_m for s in samples])
        tracks[tlog.name.split("_")[0]] = (t, p)
    t0 = max(t[0] for t, _ in tracks.values())
    t1 = min(t[-1] for t, _ in tracks.values())
    grid = np.arange(t0, t1, 0.01)
    at = {
        a: np.stack([np.interp(grid, t, p[:, k]) for k in range(3)], axis=1)
        for a, (t, p) in tracks.items()
    }
    best, pair = np.inf, ""
    for a, b in itertools.combinations(sorted(at), 2):
        d = float(np.linalg.norm(at[a] - at[b], axis=1).min())
        if d < best:
            best, pair = d, f"{a}-{b}"
    return best, pair
