"""What every avoiding NMPC backend shares: the neighbour slots and the braking fallback.

A solve that does not converge within its budget is checked: its predicted path is flown if
it keeps every neighbour's distance (within GAP_TOLERANCE_M); otherwise the vehicle brakes
along its path instead (:func:`brake_input`), and the solver counts it in ``brakes``. With the
"smooth" penalty (:attr:`AvoidConfig.soft`) a converged solve is checked the same way: a
penalty can be outweighed (a neighbour already on top of the vehicle), hard rows cannot. Why:
an unchecked solution may cut through a neighbour's predicted positions; braking in a
straight line is what the neighbours' own predictions of this vehicle can best absorb.
"""

from __future__ import annotations

import math

import numpy as np

from sitl_sim.dynamics.plant import NX
from sitl_sim.nmpc.avoid_model import FAR_AWAY_M, AvoidConfig, AvoidLayout, empty_slots
from sitl_sim.nmpc.base import STATUS_CONVERGED, STATUS_NOT_CONVERGED, NmpcSolver, SolveStatus
from sitl_sim.nmpc.model import FloatArray, NmpcConfig, NmpcWeights
from sitl_sim.nmpc.neighbours import broadcast_positions

STATUS_BRAKED = "braked"
"""The solve did not converge in its budget; the braking input was flown instead."""
GAP_TOLERANCE_M = 0.02
"""An unconverged solve is flown when its predicted path keeps every distance within this."""
BRAKE_TIME_S = 0.4
"""Velocity time constant of the braking input, s."""
BRAKE_MAX_ACCEL_MPS2 = 4.0
"""Largest horizontal deceleration of the braking input, m/s^2."""
CLEAR_MARGIN_M = 0.05
"""A plain solution whose predicted path keeps every slot's distance by this much is the
avoiding problem's solution too (its separation rows are zero around it), m."""


def clear_margin_m(config: AvoidConfig) -> float:
    """How far outside every distance a plain solution's path must keep to be the avoiding
    problem's solution too: the distance term is zero around it (the "smooth" penalty starts
    at its margin), m."""
    return max(CLEAR_MARGIN_M, config.smooth_margin_m) if config.soft else CLEAR_MARGIN_M


def slots_gap_m(path_m: FloatArray, slots_m: FloatArray, separation_m: FloatArray) -> float:
    """Smallest |p_k - q_j,k| - d_j of a path (N, 3) over slots (k, N, 3) and their
    distances (k,), stages of far-away (unused) positions left out (inf if none), m."""
    live = slots_m[:, :, 0] < FAR_AWAY_M * 0.5
    if not live.any():
        return float("inf")
    gaps = np.linalg.norm(slots_m - path_m[None], axis=2) - separation_m[:, None]
    return float(np.where(live, gaps, np.inf).min())


def brake_input(x: FloatArray, config: NmpcConfig) -> FloatArray:
    """Input [T, roll_ref, pitch_ref] that decelerates the vehicle in a straight line and
    holds its height: a = -v / BRAKE_TIME_S, horizontal part at most BRAKE_MAX_ACCEL_MPS2."""
    g = config.plant.gravity_mps2
    a = -np.asarray(x[3:6], dtype=np.float64) / BRAKE_TIME_S
    horizontal = math.hypot(float(a[0]), float(a[1]))
    if horizontal > BRAKE_MAX_ACCEL_MPS2:
        a[0:2] *= BRAKE_MAX_ACCEL_MPS2 / horizontal
    ax, ay, az_g = float(a[0]), float(a[1]), float(a[2]) + g
    thrust = math.sqrt(ax * ax + ay * ay + az_g * az_g)
    roll = -math.asin(max(-1.0, min(1.0, ay / thrust))) if thrust > 0.0 else 0.0
    pitch = math.atan2(ax, az_g)
    lo, hi = config.bounds()
    u: FloatArray = np.clip(np.array([thrust, roll, pitch]), lo[:3], hi[:3])
    return u


class AvoidingSolver(NmpcSolver):
    """An NMPC solver of the avoiding problem: set the neighbours, then ``solve``."""

    def __init__(self, config: AvoidConfig) -> None:
        super().__init__(config.base)
        self.avoid = config
        self.avoid_layout = AvoidLayout(config.base.horizon, config.neighbours)
        self._slots = empty_slots(config)
        self._separation_m = np.zeros(config.neighbours)
        self.brakes = 0
        """Solves replaced by braking: not converged in budget, or (smooth) cutting a distance."""
        self.last_cost = math.inf
        """Cost of the last solve's solution (the backends set it)."""

    def set_neighbours(self, slots_m: FloatArray, separation_m: FloatArray | float) -> None:
        """Neighbour slots (k <= M, N, 3) and their distances d (k,) or one for all, for the
        next solves; missing slots and non-finite positions become far away (no constraint)."""
        m = self.avoid.neighbours
        slots = empty_slots(self.avoid)
        given = np.asarray(slots_m, dtype=np.float64)
        d = np.zeros(m)
        if given.size:
            k = min(len(given), m)
            slots[:k] = np.where(np.isfinite(given[:k]), given[:k], slots[:k])
            dist = np.broadcast_to(np.asarray(separation_m, dtype=np.float64), (len(given),))
            d[:k] = np.where(np.isfinite(dist[:k]), np.maximum(dist[:k], 0.0), 0.0)
        self._slots = slots
        self._separation_m = d

    def full_parameters(self, base: FloatArray) -> FloatArray:
        """The avoiding problem's parameter vector from the base one."""
        return self.avoid_layout.pack_neighbours(base, self._separation_m, self._slots)

    def soft_safe_cost(self) -> float:
        """A "smooth" solution that costs less than this keeps every distance: a stage closer
        than d_j to a neighbour alone costs w * margin^2 (every other term is >= 0)."""
        return self.avoid.smooth_weight * self.avoid.smooth_margin_m**2

    def predicted_gap_m(self, x0: FloatArray, path_m: FloatArray | None = None) -> float:
        """Smallest |p_k - q_j,k| - d_j over the slots and stages of the last sequence's
        predicted path from x0 (``path_m``: its positions p_1..p_N when the caller has them;
        inf without neighbours), m."""
        active = self._slots[:, 0, 0] < FAR_AWAY_M * 0.5
        if not active.any():
            return float("inf")
        if path_m is None:
            seq = self.predicted_inputs[None]
            path_m = broadcast_positions(np.asarray(x0)[None], seq, self.config)[0, 1:]
        return slots_gap_m(path_m, self._slots[active], self._separation_m[active])

    def solve(
        self,
        x0: FloatArray,
        u_prev: FloatArray,
        x_ref: FloatArray,
        weights: NmpcWeights | None = None,
        *,
        check: bool = True,
    ) -> FloatArray:
        """As :meth:`NmpcSolver.solve`; a solve whose path is not known to keep the distances
        brakes (counted in ``brakes``). ``check=False`` leaves that to :meth:`checked`, for a
        caller that predicts the path anyway (a vehicle does, for its broadcast)."""
        u0 = super().solve(x0, u_prev, x_ref, weights)
        return self.checked(x0, u0) if check else u0

    def checked(
        self, x0: FloatArray, u0: FloatArray, path_m: FloatArray | None = None
    ) -> FloatArray:
        """``u0`` of the last solve from x0, or the braking input (counted in ``brakes``) when
        that solve's path is not known to keep the distances: not converged and cutting a
        distance, or (soft) converged but too costly to rule it out and cutting one.
        ``path_m``: the solve's predicted positions p_1..p_N if the caller has them."""
        status = self.last_status
        converged = status.status == STATUS_CONVERGED
        if (converged and not self.avoid.soft) or np.shape(x0) != (NX,):
            return u0
        if not np.isfinite(x0).all():
            return u0
        if converged and self.last_cost < self.soft_safe_cost():
            return u0  # no stage's penalty reaches the margin's: every distance holds
        flown = converged or status.status == STATUS_NOT_CONVERGED
        if flown and self.predicted_gap_m(x0, path_m) >= -GAP_TOLERANCE_M:
            return u0  # its predicted path keeps every distance: fly it
        self.brakes += 1
        self.last_status = SolveStatus(STATUS_BRAKED, status.iterations, status.message, True)
        u_brake = brake_input(np.asarray(x0, dtype=np.float64), self.config)
        self._u_seq = np.tile(u_brake, self.config.horizon)  # what it flies is what it predicts
        return u_brake
