"""Result types of planning and assignment (the contract between the planner and its users)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    from gcs.planning.deconflict.schedule import Deconfliction

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class PathPlan:
    """The planned path of one agent to its assigned goal."""

    agent: str
    """Agent id."""
    goal: str
    """Goal id."""
    cost: float
    """Exact D*+ cost of the path, voxel units (as Table I)."""
    voxels: tuple[tuple[int, int, int], ...]
    """Voxel indices from start to goal (greedy descent, repeats removed)."""
    waypoints_m: tuple[Vec3, ...]
    """Simplified waypoints, world metres; first is the start voxel centre, last the goal's."""
    length_m: float
    """Length of the voxel-centre path, metres."""
    min_clearance_m: float
    """Smallest distance from a path voxel centre to an occupied voxel centre, metres."""
    start_delay_s: float = 0.0
    """Wait on the ground before the take-off (the deconfliction's schedule), s."""
    holds_s: tuple[float, ...] = ()
    """Hold time at each waypoint after the start (``waypoints_m[1:]``; empty: none), s."""
    speed_mps: float | None = None
    """Cruise speed of this vehicle (None: the mission's), m/s."""


@dataclass(frozen=True)
class Assignment:
    """Which agent serves which goal."""

    pairs: tuple[tuple[int, int], ...]
    """(agent index, goal index) pairs, in agent order."""
    total_cost: float
    """Sum of the chosen costs."""
    max_cost: float
    """Largest chosen cost (the bottleneck)."""
    unassigned_agents: tuple[int, ...] = ()
    """Agents left without a goal (more agents than goals)."""
    unserved_goals: tuple[int, ...] = ()
    """Goals nobody serves (more goals than agents, or unreachable)."""


@dataclass(frozen=True)
class PlanResult:
    """Everything ``gcs plan`` computes for a mission."""

    agents: tuple[str, ...]
    """Agent ids (rows of the cost matrix)."""
    goals: tuple[str, ...]
    """Goal ids (columns of the cost matrix)."""
    cost_matrix: NDArray[np.float64]
    """D*+ costs, inf where unreachable; lower bounds where cost_exact is False."""
    cost_exact: NDArray[np.bool_]
    """Which entries of cost_matrix are exact."""
    assignment: Assignment
    """The chosen assignment."""
    paths: dict[str, PathPlan]
    """Planned path of every assigned agent, by agent id."""
    timings_s: dict[str, float] = field(default_factory=dict)
    """Seconds per stage (world, costs, matrix, assignment, paths, deconflict)."""
    deconfliction: Deconfliction | None = None
    """Schedules, predicted separation and conflict resolution (None: not deconflicted)."""

    def goal_of(self, agent_id: str) -> str | None:
        """Goal id assigned to an agent, or None."""
        path = self.paths.get(agent_id)
        return path.goal if path else None

    def to_json(self) -> dict[str, Any]:
        """The ``gcs plan --json`` object."""
        a = self.assignment

        def cell(v: float) -> float | None:
            return None if not np.isfinite(v) else float(v)

        return {
            "agents": list(self.agents),
            "goals": list(self.goals),
            "cost_matrix": [[cell(v) for v in row] for row in self.cost_matrix],
            "cost_exact": [[bool(v) for v in row] for row in self.cost_exact],
            "assignment": [
                {
                    "agent": self.agents[i],
                    "goal": self.goals[j],
                    "cost": float(self.cost_matrix[i, j]),
                }
                for i, j in a.pairs
            ],
            "unassigned_agents": [self.agents[i] for i in a.unassigned_agents],
            "unserved_goals": [self.goals[j] for j in a.unserved_goals],
            "total_cost": float(a.total_cost),
            "paths": {
                aid: {
                    "goal": p.goal,
                    "cost": p.cost,
                    "voxels": [list(v) for v in p.voxels],
                    "waypoints_m": [list(w) for w in p.waypoints_m],
                    "length_m": p.length_m,
                    "min_clearance_m": cell(p.min_clearance_m),
                }
                for aid, p in self.paths.items()
            },
            "timings_s": dict(self.timings_s),
            **(self.deconfliction.to_json() if self.deconfliction is not None else {}),
        }
