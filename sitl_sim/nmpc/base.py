"""The interface every NMPC backend shares: solve, warm start, diagnostics, safe fallback."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import numpy as np

from sitl_sim.dynamics.plant import NU, NX
from sitl_sim.nmpc.model import (
    FloatArray,
    NmpcConfig,
    NmpcWeights,
    ParamLayout,
    predict,
    step_function,
)

STATUS_NOT_SOLVED = "not_solved"
"""No solve since construction or reset()."""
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
        self._u_lo = np.asarray(lo)
        self._u_hi = np.asarray(hi)
        self._u_hover = config.u_hover
        self._hover_seq = np.tile(self._u_hover, config.horizon)
        self._u_seq: FloatArray | None = None
        """Last input sequence, stacked (3 N)."""
        self._step_function: Any = None
        self.last_status = SolveStatus(STATUS_NOT_SOLVED, 0, "not solved yet", False)

    @property
    def predicted_inputs(self) -> FloatArray:
        """Input sequence (N, 3) of the last solve (hover before the first)."""
        seq = self._hover_seq if self._u_seq is None else self._u_seq
        return seq.reshape(self.config.horizon, NU).copy()

    def predicted_states(self, x0: FloatArray) -> FloatArray:
        """States x_1..x_N (N, 8) the model predicts from x0 under ``predicted_inputs``."""
        if self._step_function is None:
            self._step_function = step_function(self.config)
        return predict(x0, self.predicted_inputs, self.config, self._step_function)

    def warm_start_from(self, other: NmpcSolver) -> None:
        """Take another solver's last input sequence as this one's warm start (a vehicle
        switching between the plain and the avoiding problem keeps flying smoothly)."""
        seq = other._u_seq
        self._u_seq = None if seq is None or seq.shape != self._hover_seq.shape else seq.copy()

    def reset(self) -> None:
        """Forget the warm start."""
        self._u_seq = None
        self.last_status = SolveStatus(STATUS_NOT_SOLVED, 0, "reset", False)

    def solve(
        self,
        x0: FloatArray,
        u_prev: FloatArray,
        x_ref: FloatArray,
        weights: NmpcWeights | None = None,
    ) -> FloatArray:
        """First optimal input (3,) for state x0 (8,), last applied input (3,), x_ref (N, 8)."""
        if np.shape(x_ref) != (self.config.horizon, NX):
            raise ValueError(f"x_ref must have shape ({self.config.horizon}, {NX})")
        w = weights if weights is not None else self.config.weights
        p = self.layout.pack(x0, u_prev, x_ref, self._u_hover, w)
        if not np.isfinite(p).all():
            return self._fall_back(STATUS_INVALID_INPUT, 0, "non-finite x0, u_prev or x_ref")
        raw = self._solve_raw(p, self._shifted())
        if raw.u_seq is None or raw.u_seq.shape != self._u_lo.shape:
            return self._fall_back(STATUS_FAILED, raw.iterations, raw.message)
        if not np.isfinite(raw.u_seq).all():
            return self._fall_back(STATUS_FAILED, raw.iterations, raw.message)
        self._u_seq = np.minimum(np.maximum(raw.u_seq, self._u_lo), self._u_hi)
        status = STATUS_CONVERGED if raw.converged else STATUS_NOT_CONVERGED
        self.last_status = SolveStatus(status, raw.iterations, raw.message, False)
        return self._u_seq[:NU].copy()

    @abstractmethod
    def _solve_raw(self, p: FloatArray, u_guess: FloatArray) -> RawSolution:
        """Solve for parameter vector p from the stacked guess (3 N); u_seq stacked (3 N)."""

    def _shifted(self) -> FloatArray:
        """Warm start: the last sequence shifted one stage, last stage repeated (3 N)."""
        if self._u_seq is None:
            return self._hover_seq.copy()
        return np.concatenate([self._u_seq[NU:], self._u_seq[-NU:]])

    def _fall_back(self, status: str, iterations: int, message: str) -> FloatArray:
        self._u_seq = self._shifted()
        self.last_status = SolveStatus(status, iterations, message, True)
        return self._u_seq[:NU].copy()
