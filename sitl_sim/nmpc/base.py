"""The interface every NMPC backend shares: solve, warm start, diagnostics, safe fallback."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from sitl_sim.nmpc.model import FloatArray, NmpcConfig, NmpcWeights, ParamLayout
from sitl_sim.plant import NU, NX

STATUS_CONVERGED = "converged"
STATUS_NOT_CONVERGED = "not_converged"
"""The solver stopped early (iterations or time); its finite iterate is used."""
STATUS_FAILED = "failed"
"""The solver gave no usable answer; the fallback input was applied."""
STATUS_INVALID_INPUT = "invalid_input"
"""x0, u_prev or x_ref held NaN/inf; the solver was not called, the fallback was applied."""


@dataclass(frozen=True)
class RawSolution:
    """What a backend returns for one solve."""

    u_seq: FloatArray | None
    converged: bool
    iterations: int
    message: str


@dataclass(frozen=True)
class SolveStatus:
    """Diagnostics of the last solve."""

    status: str
    iterations: int
    message: str
    used_fallback: bool


class NmpcSolver(ABC):
    """``solve(x0, u_prev, x_ref, weights) -> u0``; never returns NaN/inf."""

    def __init__(self, config: NmpcConfig) -> None:
        self.config = config
        self.layout = ParamLayout(config.horizon)
        lo, hi = config.bounds()
        self._u_lo = np.asarray(lo).reshape(config.horizon, NU)
        self._u_hi = np.asarray(hi).reshape(config.horizon, NU)
        self._u_seq: FloatArray | None = None
        self.last_status = SolveStatus(STATUS_CONVERGED, 0, "not solved yet", False)

    @property
    def predicted_inputs(self) -> FloatArray:
        """Input sequence (N, 3) of the last solve (hover before the first)."""
        if self._u_seq is None:
            return self._hover_sequence()
        return self._u_seq.copy()

    def reset(self) -> None:
        """Forget the warm start."""
        self._u_seq = None
        self.last_status = SolveStatus(STATUS_CONVERGED, 0, "reset", False)

    def solve(
        self,
        x0: FloatArray,
        u_prev: FloatArray,
        x_ref: FloatArray,
        weights: NmpcWeights | None = None,
    ) -> FloatArray:
        """First optimal input (3,) for state x0, last applied input, reference (N, 8)."""
        x0 = np.asarray(x0, dtype=np.float64).reshape(NX)
        u_prev = np.asarray(u_prev, dtype=np.float64).reshape(NU)
        x_ref = np.asarray(x_ref, dtype=np.float64).reshape(self.config.horizon, NX)
        if not (np.isfinite(x0).all() and np.isfinite(u_prev).all() and np.isfinite(x_ref).all()):
            return self._fall_back(STATUS_INVALID_INPUT, 0, "non-finite x0, u_prev or x_ref")
        w = weights if weights is not None else self.config.weights
        p = self.layout.pack(x0, u_prev, x_ref, self.config.u_hover, w)
        raw = self._solve_raw(p, self._warm_start())
        if raw.u_seq is None or not np.isfinite(raw.u_seq).all():
            return self._fall_back(STATUS_FAILED, raw.iterations, raw.message)
        u_seq = np.clip(raw.u_seq.reshape(self.config.horizon, NU), self._u_lo, self._u_hi)
        self._u_seq = u_seq
        status = STATUS_CONVERGED if raw.converged else STATUS_NOT_CONVERGED
        self.last_status = SolveStatus(status, raw.iterations, raw.message, False)
        first: FloatArray = u_seq[0].copy()
        return first

    @abstractmethod
    def _solve_raw(self, p: FloatArray, u_guess: FloatArray) -> RawSolution:
        """Solve for parameter vector p from the stacked guess (3 N)."""

    def _hover_sequence(self) -> FloatArray:
        return np.tile(self.config.u_hover, (self.config.horizon, 1))

    def _shifted(self) -> FloatArray:
        if self._u_seq is None:
            return self._hover_sequence()
        return np.vstack([self._u_seq[1:], self._u_seq[-1:]])

    def _warm_start(self) -> FloatArray:
        return self._shifted().reshape(-1)

    def _fall_back(self, status: str, iterations: int, message: str) -> FloatArray:
        u_seq = self._shifted()
        self._u_seq = u_seq
        self.last_status = SolveStatus(status, iterations, message, True)
        first: FloatArray = u_seq[0].copy()
        return first
