"""One worker's side of onboard collision avoidance (issue 13): radio, neighbours, solvers.

Every control tick, for each of the worker's vehicles that flies with ``CA_ENABLE = 1``, the
newest broadcasts of the other vehicles (:mod:`sitl_sim.dynamics.radio`, also those of other
workers) are aligned to its stage times, the nearest ones within ``CA_RADIUS_M`` get the
slots of the avoiding NMPC with distance ``CA_DIST_M`` (stages past ``CA_HORIZON_S`` free),
and the avoiding solver flies it; with no neighbour near, the plain solver does (same
problem, cheaper), the warm start carried across. With neighbours near, the plain solution
is tried first: when its predicted path keeps every slot's distance (by clear_margin_m) it is
the avoiding problem's optimum too (the separation rows are zero around it) and is flown
without an avoiding solve; only the others solve the avoiding problem (:meth:`settle`).
Neighbours are aligned once per tick for the whole worker (one numpy pass), the radio table
read in one sequence-locked copy. After the solves every flying vehicle
broadcasts its predicted trajectory, through its own link's impairment (loss, and delay in
wall time) and silenced by an injected link loss; a landed vehicle or a wreck withdraws.
The predicted trajectory also goes to the ground station as
TRAJECTORY_REPRESENTATION_WAYPOINTS at ``TRAJECTORY_RATE_HZ``. A solve that brakes
(:mod:`sitl_sim.nmpc.avoid_solver`) is counted and written to the vehicle's run log.
"""

from __future__ import annotations

import random
import sys
from typing import Any

import numpy as np

from sitl_sim.dynamics.contact import IN_AIR
from sitl_sim.dynamics.contact_board import ContactBoard
from sitl_sim.dynamics.plant import FloatArray
from sitl_sim.dynamics.radio import IX_POS, IX_ROWS, IX_STAMP, IX_TS, MAX_ROWS, Radio
from sitl_sim.mavlink.impairment import ImpairedLink
from sitl_sim.mavlink.telemetry import TRAJECTORY_RATE_HZ, trajectory_waypoints
from sitl_sim.nmpc.avoid_model import FAR_AWAY_M
from sitl_sim.nmpc.avoid_solver import (
    STATUS_BRAKED,
    AvoidingSolver,
    clear_margin_m,
    slots_gap_m,
)
from sitl_sim.nmpc.base import NmpcSolver
from sitl_sim.nmpc.model import NmpcConfig, NmpcWeights
from sitl_sim.nmpc.neighbours import (
    MAX_GROWTH_M,
    Broadcast,
    aligned_many,
    broadcast_positions,
    pick,
)

PREFILTER_MARGIN_M = 0.5
"""A broadcast whose first position is farther than CA_RADIUS_M + CA_DIST_M + both speeds
times the horizon + this is not aligned at all (it cannot come within the radius), m."""
GROWTH_CLEARANCE_M = 0.3
"""How far inside this vehicle's current distance a silent neighbour's growth stops, m."""


class WorkerAvoidance:
    """Radio, neighbour slots and avoiding solvers of one worker's vehicles."""

    def __init__(self, board: ContactBoard, indices: Any, vehicles: list[Any]) -> None:
        self.board = board
        self.radio = Radio(board.radio_table)
        self.indices = [int(i) for i in indices]
        self.vehicles = vehicles
        self.solvers: list[AvoidingSolver] = []
        n_all = len(self.radio.table)
        # what this worker last heard from every vehicle (fleet index), kept across ticks:
        # a row being written when read keeps the previous broadcast
        self._heard_valid = np.zeros(n_all, dtype=bool)
        self._heard_stamp: FloatArray = np.zeros(n_all)
        self._heard_ts: FloatArray = np.zeros(n_all)
        self._heard_rows: Any = np.zeros(n_all, dtype=np.int64)
        self._heard_pos: FloatArray = np.zeros((n_all, MAX_ROWS, 3))
        self._heard_from: Any = np.empty(0, dtype=np.int64)
        """Fleet indices of the vehicles heard flying (the rows of the arrays below)."""
        self._heard_p0: FloatArray = np.empty((0, 3))
        self._heard_reach: FloatArray = np.empty(0)
        self._aligned_at: float | None = None
        """Simulated time the aligned views below are of (None: not aligned this tick)."""
        self._aligned: FloatArray = np.empty((0, 0, 3))
        self._grown: FloatArray = np.empty(0)
        self._own_aligned: FloatArray = np.empty((len(vehicles), 0, 3))
        self._pending: list[list[tuple[float, Broadcast]]] = [[] for _ in vehicles]
        self._rng = [random.Random(f"sitl-radio:{v.sysid}") for v in vehicles]
        self._used_avoid = [False] * len(vehicles)
        self._braking = [False] * len(vehicles)
        self._flying = [False] * len(vehicles)
        self._own_cast: list[Broadcast | None] = [None] * len(vehicles)
        """Each vehicle's own last prediction: it ranks the neighbours by predicted gap."""
        self._candidate: list[tuple[FloatArray, FloatArray] | None] = [None] * len(vehicles)
        """Each vehicle's neighbour slots this tick (None: nobody near), for :meth:`settle`."""
        self.brakes = 0
        self.avoid_solves = 0
        self.plain_kept = 0
        """Solves with neighbours in the slots whose plain solution kept every distance (by
        clear_margin_m): flown as the avoiding problem's solution, no avoiding solve."""
        self.closest_m = float("inf")
        """Smallest distance between centres of one of these vehicles and any other, both
        in the air, over every tick so far (what the worker's stats report), m."""
        self.closest_at: tuple[float, int, int] | None = None
        """(simulated time, fleet index, other fleet index) of the closest approach."""

    def load(self, backend: str) -> None:
        """Build one avoiding solver per vehicle (after the plain ones); avoidance stays off
        with a message when they cannot be built."""
        try:
            if backend == "ipopt":
                from sitl_sim.nmpc.avoid_ipopt import AvoidIpoptSolver

                self.solvers = [AvoidIpoptSolver() for _ in self.vehicles]
            else:
                from sitl_sim.nmpc.avoid_backend import AvoidOpenSolver

                self.solvers = [AvoidOpenSolver() for _ in self.vehicles]
        except Exception as exc:
            print(f"sitl-sim: collision avoidance unavailable: {exc}", file=sys.stderr)
            self.solvers = []

    def watch(self, t_s: float) -> None:
        """Track the closest approach (call after the board holds this tick's positions)."""
        states = self.board.states()
        own = np.array(self.indices, dtype=np.int64)
        airborne = states == IN_AIR
        if len(own) == 0 or int(airborne.sum()) < 2:
            return
        p = self.board.positions_m(at_t_s=t_s)
        dist = np.linalg.norm(p[own][:, None, :] - p[None, :, :], axis=2)
        dist[np.arange(len(own)), own] = np.inf
        dist[~airborne[own], :] = np.inf
        dist[:, ~airborne] = np.inf
        r, c = np.unravel_index(int(np.argmin(dist)), dist.shape)
        if float(dist[r, c]) < self.closest_m:
            self.closest_m = float(dist[r, c])
            self.closest_at = (t_s, int(own[r]), int(c))

    def refresh(self) -> None:
        """Read every vehicle's newest broadcast, this worker's own included (once per tick):
        the whole radio table in one sequence-locked copy, kept as arrays."""
        consistent, copy = self.radio.read_all()
        rows = np.where(consistent, copy[:, IX_ROWS], 0.0).astype(np.int64)
        self._heard_valid[consistent & (rows <= 0)] = False  # landed, a wreck: withdrawn
        new = consistent & (rows > 0)
        if new.any():
            self._heard_valid[new] = True
            self._heard_stamp[new] = copy[new, IX_STAMP]
            self._heard_ts[new] = copy[new, IX_TS]
            self._heard_rows[new] = np.minimum(rows[new], MAX_ROWS)
            positions = copy[new, IX_POS : IX_POS + 3 * MAX_ROWS]
            self._heard_pos[new] = positions.reshape(-1, MAX_ROWS, 3)
        heard = np.flatnonzero(self._heard_valid)
        self._heard_from = heard
        pos = self._heard_pos[heard]
        self._heard_p0 = pos[:, 0]
        # how far each sender may get from its first position over its prediction, and then
        # some while it is silent (held positions grow), m
        spread = np.linalg.norm(pos - pos[:, :1], axis=2)
        spread[np.arange(MAX_ROWS)[None, :] >= self._heard_rows[heard][:, None]] = 0.0
        self._heard_reach = spread.max(axis=1, initial=0.0) + MAX_GROWTH_M
        self._aligned_at = None
        self._candidate = [None] * len(self.vehicles)

    def _align(self, t_s: float, config: NmpcConfig) -> None:
        """Every heard broadcast and every own prediction at this tick's stage times, once
        per tick (one numpy pass per broadcast length, not one call per vehicle and
        neighbour)."""
        n, ts = config.horizon, config.ts_s
        heard = self._heard_from
        self._aligned = np.empty((len(heard), n, 3))
        self._grown = np.zeros(len(heard))
        counts = self._heard_rows[heard]
        for length in np.unique(counts):
            sel = np.flatnonzero(counts == length)
            at = heard[sel]
            self._aligned[sel], self._grown[sel] = aligned_many(
                self._heard_stamp[at], self._heard_ts[at],
                self._heard_pos[at, : int(length)], t_s, n, ts,
            )  # fmt: skip
        self._own_aligned = np.empty((len(self.vehicles), n, 3))
        casts = [(k, c) for k, c in enumerate(self._own_cast) if c is not None]
        for length in {len(c.positions_m) for _, c in casts}:
            group = [(k, c) for k, c in casts if len(c.positions_m) == length]
            stamps = np.array([c.stamp_s for _, c in group])
            periods = np.array([c.ts_s for _, c in group])
            rows = np.stack([c.positions_m for _, c in group])
            views, _ = aligned_many(stamps, periods, rows, t_s, n, ts)
            self._own_aligned[[k for k, _ in group]] = views
        self._aligned_at = t_s

    def solver_for(
        self, i: int, t_s: float, x_ref: FloatArray, plain: NmpcSolver, config: NmpcConfig
    ) -> NmpcSolver:
        """The solver vehicle i solves with first this tick: the plain one. When it has
        CA_ENABLE and neighbours near, their slots are kept for :meth:`settle`, which flies
        the plain solution if its path keeps every distance (then it is the avoiding
        problem's optimum too: the separation rows are zero around it, and the avoiding cost
        is never below the plain one), else solves the avoiding problem. Warm starts follow
        what was flown: the plain try starts from the avoiding solution when that was flown."""
        v = self.vehicles[i]
        use = bool(self.solvers) and v.params.get("CA_ENABLE") >= 0.5
        slots = self._slots(i, v, t_s, x_ref, config) if use else None
        self._candidate[i] = slots
        if self._used_avoid[i]:
            plain.warm_start_from(self.solvers[i])
            if slots is None:
                self._used_avoid[i] = False
        elif slots is not None:
            self.solvers[i].warm_start_from(plain)  # before the plain try changes it
        return plain

    def settle(
        self,
        x: FloatArray,
        used: list[NmpcSolver | None],
        u: FloatArray,
        u_prev: FloatArray,
        refs: list[FloatArray | None],
        weights: list[NmpcWeights | None],
        config: NmpcConfig,
    ) -> FloatArray | None:
        """After the plain solves of a tick: the avoiding solve of each vehicle whose plain
        path cuts a neighbour's distance (``u`` and ``used`` updated); the predicted
        positions of every flying vehicle (one batch, rows in the order of the flying
        vehicles), for :meth:`after_solves`. None when nobody flies."""
        flying = [k for k, s in enumerate(used) if s is not None]
        if not flying:
            return None
        rows = broadcast_positions(x[flying], _inputs(used, flying), config)
        redo: list[int] = []
        for r, k in enumerate(flying):
            candidate = self._candidate[k]
            if candidate is None:
                continue
            slots, dist = candidate
            if slots_gap_m(rows[r, 1:], slots, dist) >= clear_margin_m(self.solvers[k].avoid):
                self._used_avoid[k] = False
                self.plain_kept += 1
                continue
            solver = self.solvers[k]
            solver.set_neighbours(slots, dist)
            ref = refs[k]
            assert ref is not None  # a vehicle with a solver flies a reference
            u[k] = solver.solve(x[k], u_prev[k], ref, weights[k], check=False)
            used[k] = solver
            self._used_avoid[k] = True
            self.avoid_solves += 1
            redo.append(r)
        if redo:
            again = [flying[r] for r in redo]
            rows[redo] = broadcast_positions(x[again], _inputs(used, again), config)
            braked = []
            for r, k in zip(redo, again, strict=True):  # the solve's check, on its broadcast
                solver = self.solvers[k]
                brakes = solver.brakes
                flown = solver.checked(x[k], u[k], rows[r, 1:])
                if solver.brakes != brakes:
                    u[k] = flown
                    braked.append(r)
            if braked:
                gone = [flying[r] for r in braked]
                rows[braked] = broadcast_positions(x[gone], _inputs(used, gone), config)
        return rows

    def _slots(
        self, i: int, v: Any, t_s: float, x_ref: FloatArray, config: NmpcConfig
    ) -> tuple[FloatArray, FloatArray] | None:
        d = float(v.params.get("CA_DIST_M"))
        radius = float(v.params.get("CA_RADIUS_M"))
        p0 = v.x[0:3]
        if len(self._heard_from) == 0:
            return None
        own_reach = float(np.linalg.norm(v.x[3:6])) * config.horizon * config.ts_s
        reach = radius + d + PREFILTER_MARGIN_M + own_reach + self._heard_reach
        within = np.linalg.norm(self._heard_p0 - p0, axis=1) <= reach
        close = np.flatnonzero(within & (self._heard_from != self.indices[i]))  # not itself
        if len(close) == 0:
            return None
        if self._aligned_at != t_s:
            self._align(t_s, config)
        n = config.horizon
        others = self._aligned[close]
        # a silent neighbour's distance grows only as far as this vehicle is from it now: the
        # growth must not close in on a vehicle that is already flying around it
        now_m = np.linalg.norm(others[:, 0] - p0, axis=1)
        grown = self._grown[close]
        dists = d + np.minimum(grown, np.maximum(0.0, now_m - d - GROWTH_CLEARANCE_M))
        mine = self._own_cast[i]
        own = self._own_aligned[i] if mine is not None else np.repeat(p0[None], n, 0)
        heading = x_ref[:, 3:5].mean(axis=0)
        slots, dist = pick(own, others, dists, self.solvers[i].avoid.neighbours, radius, heading)
        if len(slots) == 0:
            return None
        stages = round(float(v.params.get("CA_HORIZON_S")) / config.ts_s)
        slots[:, max(1, stages) :] = FAR_AWAY_M
        return slots, dist

    def after_solves(
        self,
        t_s: float,
        wall: float,
        x: FloatArray,
        used: list[NmpcSolver | None],
        tick: int,
        config: NmpcConfig,
        rows: FloatArray | None = None,
    ) -> None:
        """Count brakes, broadcast every flying vehicle's prediction, send the MAVLink one
        (``rows``: the predictions :meth:`settle` computed, else computed here)."""
        flying = [k for k, s in enumerate(used) if s is not None]
        if flying and rows is None:
            rows = broadcast_positions(x[flying], _inputs(used, flying), config)
        self._aligned_at = None  # the own predictions change below
        period = max(1, round(1.0 / (TRAJECTORY_RATE_HZ * config.ts_s)))
        row_of = {k: r for r, k in enumerate(flying)}
        for k, v in enumerate(self.vehicles):
            self._count_brake(k, v, used[k], t_s)
            link = v.packet_filter
            muted = bool(v.faults.link_lost) or (isinstance(link, ImpairedLink) and link.muted)
            if k not in row_of or rows is None:
                self._own_cast[k] = None
                self._pending[k].clear()
                if self._flying[k] and not muted:
                    self.radio.withdraw(self.indices[k])
                self._flying[k] = False
                continue
            self._flying[k] = True
            cast = Broadcast(self.indices[k], t_s, config.ts_s, rows[row_of[k]])
            self._own_cast[k] = cast
            if not muted:
                self._send(k, link, cast, wall)
            if tick % period == 0:
                v.send(trajectory_waypoints(v.mav, int(t_s * 1e6), rows[row_of[k]][1:]))
            self._release(k, wall)

    def _send(self, k: int, link: Any, cast: Broadcast, wall: float) -> None:
        imp = link.impairment if isinstance(link, ImpairedLink) else None
        if imp is None or not imp.active:
            self._pending[k].append((wall, cast))
            return
        rng = self._rng[k]
        if imp.loss > 0.0 and rng.random() < imp.loss:
            return
        delay_s = rng.uniform(imp.delay_min_ms, imp.delay_max_ms) / 1000.0
        self._pending[k].append((wall + delay_s, cast))

    def _release(self, k: int, wall: float) -> None:
        """Publish the newest broadcast whose delay is over (older ones are superseded)."""
        due = [c for w, c in self._pending[k] if w <= wall]
        if not due:
            return
        self._pending[k] = [(w, c) for w, c in self._pending[k] if w > wall]
        newest = max(due, key=lambda c: c.stamp_s)
        self.radio.publish(self.indices[k], newest.stamp_s, newest.ts_s, newest.positions_m)

    def _count_brake(self, k: int, v: Any, solver: NmpcSolver | None, t_s: float) -> None:
        braked = solver is not None and solver.last_status.status == STATUS_BRAKED
        if solver is not None and braked:
            self.brakes += 1
            if not self._braking[k]:
                v.record("ca_brake", t=t_s, message=solver.last_status.message)
        self._braking[k] = braked


def _inputs(used: list[NmpcSolver | None], which: list[int]) -> FloatArray:
    """The predicted input sequences (k, N, 3) of the solvers vehicles ``which`` flew."""
    return np.stack([s.predicted_inputs for k in which if (s := used[k]) is not None])
