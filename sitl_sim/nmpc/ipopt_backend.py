"""Converged CasADi IPOPT solve of the same problem: the oracle of tests and benchmark."""

from __future__ import annotations

from typing import Any

import casadi as cs
import numpy as np

from sitl_sim.nmpc import model
from sitl_sim.nmpc.base import NmpcSolver, RawSolution
from sitl_sim.nmpc.model import FloatArray, NmpcConfig

IPOPT_MAX_ITERATIONS = 500


def _make_nlpsol(config: NmpcConfig) -> Any:
    u, p = model.symbols(config)
    nlp = {"x": u, "p": p, "f": model.cost_expression(u, p, config)}
    options: dict[str, Any] = {
        "print_time": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "tol": config.ipopt_tolerance,
            "acceptable_tol": config.ipopt_tolerance,
            "max_iter": IPOPT_MAX_ITERATIONS,
            "warm_start_init_point": "yes",
        },
    }
    return cs.nlpsol("nmpc_ipopt", "ipopt", nlp, options)


class IpoptSolver(NmpcSolver):
    """CasADi nlpsol IPOPT, tight tolerance, primal warm start; slow but converged."""

    def __init__(self, config: NmpcConfig) -> None:
        super().__init__(config)
        self._nlpsol = _make_nlpsol(config)
        lo, hi = config.bounds()
        self._lbx = cs.DM(lo)
        self._ubx = cs.DM(hi)

    def _solve_raw(self, p: FloatArray, u_guess: FloatArray) -> RawSolution:
        try:
            result = self._nlpsol(x0=u_guess, p=p, lbx=self._lbx, ubx=self._ubx)
        except RuntimeError as exc:
            return RawSolution(None, False, 0, f"IPOPT error: {exc}")
        stats = self._nlpsol.stats()
        u_seq = np.asarray(result["x"], dtype=np.float64).reshape(-1)
        iterations = int(stats.get("iter_count", 0))
        return RawSolution(
            u_seq, bool(stats.get("success", False)), iterations, str(stats["return_status"])
        )
