"""A worker shapes each NMPC reference by the NmpcConfig its solvers are built for (horizon
and step), not by numbers of its own: one real Worker in-process (its vehicle's socket on a
reserved loopback port block), a recording solver in place of OpEn."""

from __future__ import annotations

from typing import Any

import numpy as np

from sitl_sim.nmpc import NmpcConfig
from sitl_sim.nmpc.base import STATUS_NOT_SOLVED, SolveStatus
from sitl_sim.process.cli import build_parser, make_config
from sitl_sim.process.ports import reserve_block
from sitl_sim.process.worker import Worker


class RecordingSolver:
    """Hovers, and keeps the shape of every reference it was asked to follow."""

    def __init__(self, horizon: int) -> None:
        self.shapes: list[tuple[int, ...]] = []
        self.predicted_inputs = np.tile([9.81, 0.0, 0.0], (horizon, 1))
        self.last_status = SolveStatus(STATUS_NOT_SOLVED, 0, "recording", False)

    def solve(self, x: Any, u_prev: Any, ref: Any, weights: Any) -> Any:
        self.shapes.append(np.shape(ref))
        return np.array([9.81, 0.0, 0.0])

    def reset(self) -> None:
        pass


def test_the_reference_follows_the_solvers_horizon() -> None:
    block = reserve_block(1)
    try:
        args = ["--vehicles", "1", "--port-offset", str(block.offset)]
        config = make_config(build_parser().parse_args(args))
        worker = Worker(config, list(config.vehicles), 0)
        try:
            solver = RecordingSolver(7)
            worker.solvers, worker.nmpc_config = [solver], NmpcConfig(horizon=7)
            ap = worker.vehicles[0].autopilot
            ap.solver_ready = True
            assert ap.arm(0.0) == 0 and ap.takeoff(0.0, 3.0) == 0
            for _ in range(3):
                worker.step()
            assert solver.shapes and all(shape[0] == 7 for shape in solver.shapes), solver.shapes
        finally:
            worker.close()
    finally:
        block.release()
