"""Converged CasADi IPOPT solve of the avoiding problem: the oracle of tests and benchmark.

The same cost and dynamics as the OpEn backend (:mod:`sitl_sim.nmpc.avoid_model`): the
"smooth" penalty in the same cost, or ("pm", "alm") the separation rows as hard inequalities
``|p_k - q_j,k|^2 - d^2 >= 0``.
"""

from __future__ import annotations

from typing import Any

import casadi as cs
import numpy as np

from sitl_sim.nmpc import avoid_model
from sitl_sim.nmpc.avoid_model import AvoidConfig
from sitl_sim.nmpc.avoid_solver import AvoidingSolver
from sitl_sim.nmpc.base import RawSolution
from sitl_sim.nmpc.ipopt_backend import IPOPT_MAX_ITERATIONS
from sitl_sim.nmpc.model import FloatArray


def _make_nlpsol(config: AvoidConfig) -> Any:
    u, p = avoid_model.symbols(config)
    cost, positions = avoid_model.rollout(u, p, config.base)
    if config.soft:
        cost = cost + avoid_model.smooth_penalty(positions, p, config)
        nlp = {"x": u, "p": p, "f": cost}
    else:
        nlp = {"x": u, "p": p, "f": cost, "g": avoid_model.margin_rows(positions, p, config)}
    tol = config.base.ipopt_tolerance
    options: dict[str, Any] = {
        "print_time": False,
        "ipopt": {
            "print_level": 0,
            "sb": "yes",
            "tol": tol,
            "acceptable_tol": tol,
            "constr_viol_tol": tol,
            "max_iter": IPOPT_MAX_ITERATIONS,
            "warm_start_init_point": "yes",
        },
    }
    return cs.nlpsol("nmpc_avoid_ipopt", "ipopt", nlp, options)


class AvoidIpoptSolver(AvoidingSolver):
    """CasADi nlpsol IPOPT of the avoiding problem, tight tolerance, primal warm start."""

    def __init__(self, config: AvoidConfig | None = None) -> None:
        super().__init__(config if config is not None else AvoidConfig())
        self._nlpsol = _make_nlpsol(self.avoid)
        lo, hi = self.avoid.base.bounds()
        self._lbx = cs.DM(lo)
        self._ubx = cs.DM(hi)
        rows = 0 if self.avoid.soft else self.avoid.neighbours * self.avoid.base.horizon
        self._lbg = cs.DM.zeros(rows)
        self._ubg = cs.DM.inf(rows)

    def _solve_raw(self, p: FloatArray, u_guess: FloatArray) -> RawSolution:
        full = self.full_parameters(p)
        try:
            result = self._nlpsol(
                x0=u_guess, p=full, lbx=self._lbx, ubx=self._ubx, lbg=self._lbg, ubg=self._ubg
            )
        except RuntimeError as exc:
            return RawSolution(None, False, 0, f"IPOPT error: {exc}")
        stats = self._nlpsol.stats()
        self.last_cost = float(result["f"])
        u_seq = np.asarray(result["x"], dtype=np.float64).reshape(-1)
        iterations = int(stats.get("iter_count", 0))
        return RawSolution(
            u_seq, bool(stats.get("success", False)), iterations, str(stats["return_status"])
        )
