"""The onboard NMPC with neighbours (issue 13): eq. (5)-(6) plus a separation term.

The problem of :mod:`sitl_sim.nmpc.model` gains M neighbour slots (M fixed at build time).
Each slot holds one neighbour's predicted positions q_j,1..q_j,N over the horizon, and every
stage k = 1..N should keep ``|p_k - q_j,k| >= d_j`` (one distance per slot: a silent
neighbour's grows with time). Three ways to hold it (:attr:`AvoidConfig.method`):

- ``"smooth"`` (the vehicles' default): a smooth penalty in the cost that starts a margin
  outside the distance, ``w * max(0, d_j + margin - |p_k - q_j,k|)^2``. One PANOC solve of a
  well-conditioned problem; the weight and margin are chosen so that the distance itself
  holds (the penalty's give is well under the margin). The IPOPT reference solves the same
  cost. Chosen by measurement (bench/nmpc_avoid.py, ``--method``): the penalty method needs
  weights so large for its rows to hold that PANOC gets slow and inexact on them;
- ``"pm"``: OpEn's penalty method (the paper group's choice, Lindqvist et al. IROS 2021)
  with the rows ``F2(u, p) = [ max(0, d^2 - |p_k - q_j,k|^2) ]_{k, j} = 0``;
- ``"alm"``: OpEn's augmented Lagrangian with the rows ``d^2 - |p_k - q_j,k|^2 <= 0``.

For "pm" and "alm" the IPOPT reference takes the rows as hard inequalities. A slot nobody
uses holds a far-away position (:data:`FAR_AWAY_M`) and a zero distance, so it costs nothing.

PARAMETER VECTOR LAYOUT: the base layout of :class:`sitl_sim.nmpc.model.ParamLayout`, then::

    [ ... base (188 for N = 20) | d (M) | q (M x N x 3, slot-major, then stage, then xyz) ]
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as cs
import numpy as np

from sitl_sim.dynamics.plant import NU, NX
from sitl_sim.errors import ConfigError
from sitl_sim.nmpc import model
from sitl_sim.nmpc.model import FloatArray, NmpcConfig, ParamLayout

MAX_NEIGHBOURS = 6
"""Neighbour slots M of the generated solver."""
FAR_AWAY_M = 1.0e4
"""Coordinate of an unused slot's positions: its constraint rows are zero, m."""
AVOID_TIME_BUDGET_US = 20_000
"""Time budget of one avoiding solve; a solve that is not done by then is a fallback, us."""


METHODS = ("smooth", "pm", "alm")
"""Ways of holding the distance (see the module docstring)."""


@dataclass(frozen=True)
class AvoidConfig:
    """What the avoiding solver is built for: the base problem, slots, how the distance is held."""

    base: NmpcConfig = field(default_factory=NmpcConfig)
    neighbours: int = MAX_NEIGHBOURS
    method: str = "smooth"
    """How the distance is held: "smooth" (penalty in the cost), "pm" or "alm" (OpEn's penalty
    method or augmented Lagrangian on separation rows); see the module docstring."""
    smooth_weight: float = 3000.0
    """Weight w of the "smooth" penalty w * max(0, d + margin - |p_k - q_j,k|)^2, 1/m^2: large
    enough that its give stays well inside the margin, small enough for PANOC to stay exact."""
    smooth_margin_m: float = 0.1
    """The "smooth" penalty starts this far outside d, so that its give stays outside d, m."""
    delta_tolerance: float = 1e-3
    """"pm", "alm": largest accepted norm of F2 (m^2): the rows hold to ~delta / (2 d) metres."""
    initial_penalty: float = 100.0
    penalty_update_factor: float = 5.0
    max_outer_iterations: int = 6
    initial_tolerance: float = 1e-4
    max_warm_penalty: float = 1e4
    """Largest penalty weight carried over to the next solve (keeps PANOC well conditioned)."""
    max_duration_us: int = AVOID_TIME_BUDGET_US

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ConfigError(f"avoidance method {self.method!r} is not one of {METHODS}")

    @property
    def soft(self) -> bool:
        """Whether a converged solve may still come short of a distance (the "smooth" penalty)."""
        return self.method == "smooth"


@dataclass(frozen=True)
class AvoidLayout(ParamLayout):
    """The base layout followed by d and the neighbour slots (see the module docstring)."""

    neighbours: int = MAX_NEIGHBOURS

    @cached_property
    def base_size(self) -> int:
        return int(self.qdu.stop)

    @cached_property
    def separation(self) -> slice:
        return slice(self.base_size, self.base_size + self.neighbours)

    @cached_property
    def slots(self) -> slice:
        start = self.separation.stop
        return slice(start, start + 3 * self.horizon * self.neighbours)

    @cached_property
    def size(self) -> int:
        return int(self.slots.stop)

    def pack_neighbours(
        self, base: FloatArray, separation_m: FloatArray, q_m: FloatArray
    ) -> FloatArray:
        """The full vector from a packed base vector, d per slot (M,) and the slots (M, N, 3)."""
        p = np.empty(self.size)
        p[: self.base_size] = base
        p[self.separation] = separation_m
        p[self.slots] = np.asarray(q_m, dtype=np.float64).reshape(-1)
        return p


def empty_slots(config: AvoidConfig) -> FloatArray:
    """Slots (M, N, 3) that all hold the far-away position (no neighbour)."""
    return np.full((config.neighbours, config.base.horizon, 3), FAR_AWAY_M)


def rollout(u: cs.SX, p: cs.SX, config: NmpcConfig) -> tuple[cs.SX, list[cs.SX]]:
    """Cost (6) of the input sequence and the predicted positions p_1..p_N (same as model)."""
    lay = ParamLayout(config.horizon)
    x = p[lay.x0]
    u_last = p[lay.u_prev]
    u_ref, qx, qu, qdu = p[lay.u_ref], p[lay.qx], p[lay.qu], p[lay.qdu]
    x_ref = p[lay.x_ref]
    cost = cs.SX(0)
    positions: list[cs.SX] = []
    for j in range(config.horizon):
        u_j = u[NU * j : NU * (j + 1)]
        x = model.discrete_dynamics(x, u_j, config)
        e = x_ref[NX * j : NX * (j + 1)] - x
        cost += cs.dot(qx, e * e)
        du, dj = u_ref - u_j, u_j - u_last
        cost += cs.dot(qu, du * du) + cs.dot(qdu, dj * dj)
        positions.append(x[0:3])
        u_last = u_j
    return cost, positions


def _squared_gaps(positions: list[cs.SX], p: cs.SX, config: AvoidConfig) -> list[cs.SX]:
    """|p_k - q_j,k|^2 - d_j^2 for every slot j and stage k (slot-major)."""
    lay = AvoidLayout(config.base.horizon, config.neighbours)
    ds = p[lay.separation]
    q = p[lay.slots]
    rows: list[cs.SX] = []
    for j in range(config.neighbours):
        d = ds[j]
        for k, pk in enumerate(positions):
            start = 3 * (j * config.base.horizon + k)
            diff = pk - q[start : start + 3]
            rows.append(cs.dot(diff, diff) - d * d)
    return rows


def penalty_rows(positions: list[cs.SX], p: cs.SX, config: AvoidConfig) -> cs.SX:
    """F2 of OpEn's penalty method: max(0, d^2 - |p_k - q_j,k|^2), zero when separated."""
    return cs.vertcat(*[cs.fmax(0.0, -g) for g in _squared_gaps(positions, p, config)])


def alm_rows(positions: list[cs.SX], p: cs.SX, config: AvoidConfig) -> cs.SX:
    """F1 of OpEn's augmented Lagrangian: d^2 - |p_k - q_j,k|^2 in (-inf, 0]."""
    return cs.vertcat(*[-g for g in _squared_gaps(positions, p, config)])


def smooth_penalty(positions: list[cs.SX], p: cs.SX, config: AvoidConfig) -> cs.SX:
    """The "smooth" method's cost term: w * max(0, d_j + margin - |p_k - q_j,k|)^2 summed
    over slots and stages (a slot with d_j = 0 costs nothing)."""
    lay = AvoidLayout(config.base.horizon, config.neighbours)
    ds = p[lay.separation]
    q = p[lay.slots]
    total = cs.SX(0)
    for j in range(config.neighbours):
        reach = cs.if_else(ds[j] > 0.0, ds[j] + config.smooth_margin_m, 0.0)
        for k, pk in enumerate(positions):
            start = 3 * (j * config.base.horizon + k)
            diff = pk - q[start : start + 3]
            short = cs.fmax(0.0, reach - cs.sqrt(cs.dot(diff, diff) + 1e-12))
            total += config.smooth_weight * short * short
    return total


def margin_rows(positions: list[cs.SX], p: cs.SX, config: AvoidConfig) -> cs.SX:
    """|p_k - q_j,k|^2 - d^2 >= 0: the same rows as hard inequalities (IPOPT)."""
    return cs.vertcat(*_squared_gaps(positions, p, config))


def symbols(config: AvoidConfig) -> tuple[cs.SX, cs.SX]:
    """Symbolic decision vector u (3 N) and the full parameter vector p."""
    u = cs.SX.sym("u", NU * config.base.horizon)
    p = cs.SX.sym("p", AvoidLayout(config.base.horizon, config.neighbours).size)
    return u, p
