"""Which vehicle may serve which goal at all, and why a goal no vehicle may serve is left out.

A vehicle may serve a goal when it has every capability the goal requires, can carry its
payload, can fly there (and back, when it returns to its start), and can do so within its
endurance and the goal's time window when the goal is the only one on its route. These pairs
become hard constraints of the solver (allowed vehicles per goal), never mere high costs, and a
goal with no allowed vehicle is reported with the reason of the vehicle that came closest.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcs.routing.problem import RoutingProblem

TIME_TOL_S = 1e-6
"""Times within this of a limit count as meeting it."""

REASONS = (
    "needs a capability no vehicle has",
    "payload is more than any capable vehicle carries",
    "unreachable for every vehicle that could carry it",
    "no vehicle can arrive by its latest_s",
    "beyond the endurance of every vehicle that could reach it",
)
"""Why a goal is dead, in the order the checks rule vehicles out."""


def allowed_pairs(problem: RoutingProblem) -> tuple[NDArray[np.bool_], dict[int, str]]:
    """(V, G) matrix of vehicle-goal pairs that can be served, and the reason per dead goal."""
    n_v, n_g = problem.n_vehicles, problem.n_goals
    goals, vehicles = problem.goals, problem.vehicles
    # stage[v, g]: how many of the checks the pair passes (5 = all)
    stage = np.zeros((n_v, n_g), dtype=np.int64)
    service = np.array([g.service_s for g in goals])
    latest = np.array([g.latest_s for g in goals])
    payload = np.array([g.payload_kg for g in goals])
    for v, veh in enumerate(vehicles):
        out_s, back_s = problem.out_back_s(v)
        ok = np.array([g.requires <= veh.capabilities for g in goals], dtype=bool)
        checks = (
            ok,
            payload <= veh.payload_kg,
            np.isfinite(out_s) & np.isfinite(back_s),
            out_s <= latest + TIME_TOL_S,
            out_s + service + back_s <= veh.endurance_s + TIME_TOL_S,
        )
        passed = np.ones(n_g, dtype=bool)
        for check in checks:
            passed &= check
            stage[v] += passed
    allowed = stage == len(REASONS)
    dead: dict[int, str] = {}
    for g in np.flatnonzero(~allowed.any(axis=0)):
        dead[int(g)] = f"no vehicle can serve it: {REASONS[int(stage[:, g].max())]}"
    return allowed, dead
