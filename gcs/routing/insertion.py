"""A feasible start for a large routing problem: regret insertion that keeps every constraint.

PyVRP's iterated local search improves a solution a few goals at a time; on a thousand goals
its time goes to repairing a poor start (late goals, overfull vehicles) rather than to
shortening routes. This builds routes goal by goal instead: each step takes the goal whose best
insertion (the least added flight time, over the allowed vehicles whose starts are nearest and
every position) beats its second best by the most (regret-2: a goal few vehicles can take goes
first) and puts it there.
An insertion is taken only if it keeps the route feasible: the vehicle's capabilities (the
allowed pairs), its payload, every time window on the route (by each stop's push-forward
slack), its endurance and the deadline of a makespan search. Times are from a take-off at 0,
which only overstates a route's duration (the schedule later takes off as late as helps), so
a route built here is feasible. Goals that fit nowhere are left out: the solver may still
place them.
"""

from __future__ import annotations

import math
import time

import numpy as np
from numpy.typing import NDArray

from gcs.routing.feasible import TIME_TOL_S, allowed_pairs
from gcs.routing.problem import RoutingProblem

NEAR_VEHICLES = 12
"""Vehicles a goal may be inserted into: those with the nearest starts (in flight time)."""


class _Route:
    """One vehicle's route under construction: its points and the times of a take-off at 0."""

    def __init__(self, problem: RoutingProblem, v: int, end_by_s: float, pad_s: float) -> None:
        veh = problem.vehicles[v]
        self.v = v
        self.problem = problem
        self.cost = problem.vehicle_cost_m(v)
        self.speed = veh.speed_mps
        self.overhead = veh.leg_overhead_s
        self.takeoff = 0.0 if veh.airborne else veh.takeoff_s
        self.landing = veh.landing_s
        self.back = veh.return_to == "start"
        self.end_by = min(veh.endurance_s, end_by_s) - pad_s  # from a take-off at 0
        self.pad = pad_s
        self.capacity = veh.payload_kg
        self.load = 0.0
        self.points: list[int] = []

    def leg(self, a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.float64]:
        """Flight times from points ``a`` to points ``b`` (broadcast together), s
        (:meth:`RoutingProblem.leg_s` for many pairs at once)."""
        t = self.cost[a, b] / self.speed + self.overhead
        t = t + np.where(a == self.v, self.takeoff, 0.0) + np.where(b == self.v, self.landing, 0.0)
        out: NDArray[np.float64] = np.where(a == b, 0.0, t)
        return out

    def times(
        self, service: NDArray[np.float64], early: NDArray[np.float64], late: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
        """Per gap k (after stop k, stop 0 the start): departure from stop k, arrival at the
        next stop (or the end), how much that arrival may be pushed later, and the next
        point (-1 for the end of an open route)."""
        pts = self.points
        dep = np.zeros(len(pts) + 1)
        arr_next = np.zeros(len(pts) + 1)
        start = np.zeros(len(pts))
        here, t = self.v, 0.0
        for i, p in enumerate(pts):
            a = t + self.problem.leg_s(self.v, here, p) + self.pad
            arr_next[i] = a
            start[i] = max(a, early[i])
            t = start[i] + service[i]
            dep[i + 1] = t
            here = p
        back = self.problem.leg_s(self.v, here, self.v) + self.pad
        end = t + (back if self.back and pts else 0.0)
        arr_next[len(pts)] = end
        push = np.empty(len(pts) + 1)
        push[len(pts)] = self.end_by - end
        for i in range(len(pts) - 1, -1, -1):
            wait = start[i] - arr_next[i]
            push[i] = wait + min(late[i] - start[i], push[i + 1])
        nxt = np.array([*pts, self.v if self.back else -1], dtype=np.int64)
        return dep, arr_next, push, nxt


def _near_vehicles(
    problem: RoutingProblem, allowed: NDArray[np.bool_], gs: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Per goal of ``gs``, the NEAR_VEHICLES allowed vehicles whose start is the fewest seconds
    of flight away: (G, K) vehicle numbers (-1: none), and (V, G) each pair's place in that
    row (-1: not near). A far vehicle's route is rarely a goal's best, and leaving it out
    keeps each step's work small."""
    n_v, n = allowed.shape
    out = np.stack([problem.out_back_s(v)[0][gs] for v in range(n_v)])
    order = np.argsort(np.where(allowed, out, np.inf), axis=0, kind="stable")
    order = order[: min(NEAR_VEHICLES, n_v)].T
    valid = np.take_along_axis(allowed.T, order, axis=1)
    vehicles = np.where(valid, order, -1)
    slot = np.full((n_v, n), -1, dtype=np.int64)
    g_idx, s_idx = np.nonzero(valid)
    slot[vehicles[g_idx, s_idx], g_idx] = s_idx
    return vehicles, slot


def regret_insertion(
    problem: RoutingProblem,
    goals: list[int],
    stop_at: float = math.inf,
    end_by_s: float = math.inf,
    pad_s: float = 0.0,
) -> list[list[int]]:
    """Goal orders per vehicle (goal numbers of ``problem``) built by regret insertion, every
    route ending by ``end_by_s``; goals of ``goals`` that fit in no route, or are still left
    at ``stop_at`` (a ``time.perf_counter`` time), are in none. ``pad_s`` is added to every
    leg and service and taken off every limit: the routes stay feasible once a solver has
    rounded each of those times up by as much."""
    n_v = problem.n_vehicles
    allowed, _ = allowed_pairs(problem)
    gs = np.array(goals, dtype=np.int64)
    vehicles, slot = _near_vehicles(problem, allowed[:, gs], gs)
    service = np.array([problem.goals[g].service_s for g in goals]) + pad_s
    early = np.array([problem.goals[g].earliest_s for g in goals])
    if pad_s > 0:  # the solver rounds a window's opening up to its unit too
        early = np.ceil(early / pad_s - 1e-9) * pad_s
    late = np.array([problem.goals[g].latest_s for g in goals]) - pad_s
    payload = np.array([problem.goals[g].payload_kg for g in goals])
    routes = [_Route(problem, v, end_by_s, pad_s) for v in range(n_v)]
    members: list[list[int]] = [[] for _ in range(n_v)]  # indices into goals, in route order
    n = len(goals)
    width = vehicles.shape[1]
    best = np.full((n, width), np.inf)  # least added flight time per near vehicle
    pos = np.zeros((n, width), dtype=np.int64)  # and the stop it goes after
    left = np.ones(n, dtype=bool)

    def refresh(v: int) -> None:
        mine = np.flatnonzero(slot[v] >= 0)
        best[mine, slot[v, mine]] = np.inf
        r, idx = routes[v], mine[left[mine]]
        if not len(idx):
            return
        m = members[v]
        dep, arr_next, push, nxt = r.times(service[m], early[m], late[m])
        ok_load = r.load + payload[idx] <= r.capacity + 1e-9
        idx = idx[ok_load]
        if not len(idx):
            return
        here = np.array([r.v, *r.points], dtype=np.int64)
        gp = n_v + gs[idx]
        to = np.where(nxt >= 0, nxt, r.v)  # an open route's end: no flight, zeroed below
        t_in = r.leg(here[:, None], gp[None, :])  # (K, m): into the goal after stop k
        t_out = np.ascontiguousarray(r.leg(gp[None, :], to[:, None]))  # out to stop k+1
        direct = r.leg(here, to)
        if not r.back:
            t_out[-1] = 0.0
            direct[-1] = 0.0
        pad = np.full(len(here), pad_s)
        if not r.back:
            pad[-1] = 0.0
        start = np.maximum(dep[:, None] + t_in + pad_s, early[idx])
        ok = start <= late[idx] + TIME_TOL_S
        # the next stop is reached that much later: within its push-forward slack
        ok &= start + t_out + pad[:, None] <= (push + arr_next + TIME_TOL_S)[:, None] - service[idx]
        added = np.where(ok, t_in + t_out - direct[:, None], np.inf)
        k = np.argmin(added, axis=0)
        best[idx, slot[v, idx]] = added[k, np.arange(len(idx))]
        pos[idx, slot[v, idx]] = k

    for v in range(n_v):
        refresh(v)
    for _ in range(n):
        live = np.flatnonzero(left)
        if not len(live) or time.perf_counter() > stop_at:
            break
        b = best[live]
        two = np.partition(b, 1, axis=1)[:, :2] if width > 1 else np.hstack([b, b + np.inf])
        feasible = np.isfinite(two[:, 0])
        if not feasible.any():
            break
        regret = np.subtract(two[:, 1], two[:, 0], out=np.full(len(live), -np.inf), where=feasible)
        # the largest regret; among equal ones (e.g. one vehicle only) the cheapest
        top = np.flatnonzero(regret == regret.max())
        i = int(live[top[np.argmin(two[top, 0])]])
        j = int(np.argmin(best[i]))
        v, k = int(vehicles[i, j]), int(pos[i, j])
        r = routes[v]
        r.points.insert(k, n_v + int(gs[i]))
        members[v].insert(k, i)
        r.load += float(payload[i])
        left[i] = False
        refresh(v)
    return [[goals[i] for i in m] for m in members]
