"""Onboard NMPC of the simulator: the paper's problem (eq. (4) to (6)) with OpEn and IPOPT.

``make_solver(config, backend="open")`` returns an ``NmpcSolver``:
``solve(x0 (8,), u_prev (3,), x_ref (N, 8), weights=None) -> u0 (3,)``. The parameter vector
layout is defined once, in ``sitl_sim.nmpc.model`` (``ParamLayout``).
"""

from __future__ import annotations

from typing import Literal

from sitl_sim.errors import ConfigError
from sitl_sim.nmpc.base import NmpcSolver, SolveStatus
from sitl_sim.nmpc.model import NmpcConfig, NmpcWeights, ParamLayout

Backend = Literal["open", "ipopt"]

__all__ = [
    "Backend",
    "NmpcConfig",
    "NmpcSolver",
    "NmpcWeights",
    "ParamLayout",
    "SolveStatus",
    "make_solver",
]


def make_solver(config: NmpcConfig | None = None, backend: Backend = "open") -> NmpcSolver:
    """An NMPC solver: ``"open"`` (generated PANOC, built and cached) or ``"ipopt"``."""
    cfg = config if config is not None else NmpcConfig()
    if backend == "open":
        from sitl_sim.nmpc.open_backend import OpenSolver

        return OpenSolver(cfg)
    if backend == "ipopt":
        from sitl_sim.nmpc.ipopt_backend import IpoptSolver

        return IpoptSolver(cfg)
    raise ConfigError(f"unknown NMPC backend {backend!r}: use 'open' or 'ipopt'")
