"""The avoiding NMPC in process (issue 13): separation in closed loop, neighbours, braking."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_sim.autopilot.reference import PathReference
from sitl_sim.errors import ConfigError
from sitl_sim.nmpc.avoid_model import FAR_AWAY_M, AvoidConfig, AvoidLayout
from sitl_sim.nmpc.avoid_solver import STATUS_BRAKED, brake_input
from sitl_sim.nmpc.fleet_loop import fly_fleet
from sitl_sim.nmpc.model import NmpcConfig
from sitl_sim.nmpc.neighbours import GROWTH_MPS, STALE_S, Broadcast, aligned, pick

SEPARATION_M = 1.0
HEAD_ON_STEPS = 200


@pytest.fixture(scope="module")
def open_solver_type() -> type:
    try:
        from sitl_sim.nmpc.avoid_backend import AvoidOpenSolver
    except Exception as exc:  # pragma: no cover - no Rust toolchain
        pytest.skip(f"OpEn unavailable: {exc}")
    return AvoidOpenSolver


def _head_on(n: int, radius_m: float = 6.0) -> tuple[np.ndarray, list[PathReference]]:
    """n vehicles on a circle at 2 m altitude, each flying to the antipodal point."""
    x0 = np.zeros((n, 8))
    refs = []
    for i in range(n):
        a = 2.0 * np.pi * i / n
        start = np.array([radius_m * np.cos(a), radius_m * np.sin(a), 2.0])
        goal = np.array([-start[0], -start[1], 2.0])
        x0[i, 0:3] = start
        refs.append(PathReference(np.vstack([start, goal]), 2.0))
    return x0, refs


@pytest.mark.parametrize("avoid", [True, False])
def test_head_on_pair_keeps_its_distance_only_with_avoidance(
    open_solver_type: type, avoid: bool
) -> None:
    x0, refs = _head_on(2)
    solvers = [open_solver_type(AvoidConfig()) for _ in range(2)]
    run = fly_fleet(solvers, refs, x0, HEAD_ON_STEPS, SEPARATION_M, avoid=avoid)
    final = run.states[-1, :, 0:3]
    goals = np.array([-x0[:, 0], -x0[:, 1], np.full(2, 2.0)]).T
    if avoid:
        assert run.min_separation_m() >= SEPARATION_M - 0.05
        assert np.linalg.norm(final - goals, axis=1).max() < 0.1  # both got through
    else:  # the same flight without the constraint: they meet (the test measures)
        assert run.min_separation_m() < 0.5


def test_unconverged_solve_brakes_and_is_counted(open_solver_type: type) -> None:
    """A neighbour sitting on the vehicle over the whole horizon: no input separates them
    within the horizon, so the solution's path cuts through the neighbour and the vehicle
    brakes instead of flying it (the smooth penalty converges; it is checked all the same)."""
    solver = open_solver_type(AvoidConfig())
    x0 = np.zeros(8)
    x0[0:3] = (0.0, 0.0, 2.0)
    x0[3] = 2.0  # flying +x at 2 m/s
    ref = PathReference(np.vstack([x0[0:3], [10.0, 0.0, 2.0]]), 2.0)
    n = solver.config.horizon
    ahead = np.tile(x0[0:3], (n, 1))
    ahead[:, 0] += 0.05 * np.arange(1, n + 1)  # it sits just ahead, moving like us
    solver.set_neighbours(ahead[None], SEPARATION_M)
    u = solver.solve(x0, solver.config.u_hover, ref.horizon(0.0, n, solver.config.ts_s))
    assert solver.last_status.status == STATUS_BRAKED
    assert solver.brakes == 1
    np.testing.assert_allclose(u, brake_input(x0, solver.config))
    assert u[2] < 0.0  # pitched back: decelerating along +x


def test_a_converged_smooth_solve_is_checked_on_the_path_it_is_given(
    open_solver_type: type,
) -> None:
    """The smooth penalty can be outweighed, so a converged solve is checked on the predicted
    path the vehicle computed for its broadcast: one that cuts a distance brakes, one that
    keeps them is flown."""
    solver = open_solver_type(AvoidConfig())
    assert solver.avoid.soft
    x0 = np.zeros(8)
    x0[0:3] = (0.0, 0.0, 2.0)
    n = solver.config.horizon
    neighbour = np.tile([3.0, 0.0, 2.0], (n, 1))  # hovering 3 m ahead
    solver.set_neighbours(neighbour[None], SEPARATION_M)
    ref = PathReference(np.vstack([x0[0:3], [0.0, 5.0, 2.0]]), 1.0)
    u = solver.solve(x0, solver.config.u_hover, ref.horizon(0.0, n, 0.05), check=False)
    assert solver.last_status.status == "converged"
    solver.last_cost = 2.0 * solver.soft_safe_cost()  # too costly to rule a cut out
    clear = np.tile(x0[0:3], (n, 1))
    assert solver.checked(x0, u, clear) is u  # 3 m away from it all along: flown
    assert solver.brakes == 0
    cutting = clear.copy()
    cutting[-5:] = neighbour[-5:] + np.array([0.3, 0.0, 0.0])  # ends 0.3 m from it
    braked = solver.checked(x0, u, cutting)
    assert solver.brakes == 1 and solver.last_status.status == STATUS_BRAKED
    np.testing.assert_allclose(braked, brake_input(x0, solver.config))


def test_an_unknown_avoidance_method_is_refused() -> None:
    with pytest.raises(ConfigError, match="avoidance method"):
        AvoidConfig(method="barrier")


def test_brake_input_stops_in_a_straight_line_and_holds_height() -> None:
    from sitl_sim.dynamics.plant import Plant

    cfg = NmpcConfig()
    plant = Plant(cfg.plant, 200.0)
    x = np.zeros((1, 8))
    x[0, 0:6] = (0.0, 0.0, 2.0, 1.5, -1.0, 0.0)
    for _ in range(100):  # 5 s
        x = plant.run(x, brake_input(x[0], cfg).reshape(1, 3), 10)
    assert np.linalg.norm(x[0, 3:6]) < 0.05
    assert abs(x[0, 2] - 2.0) < 0.1
    direction = x[0, 0:2] / np.linalg.norm(x[0, 0:2])
    np.testing.assert_allclose(direction, np.array([1.5, -1.0]) / np.hypot(1.5, 1.0), atol=0.02)


def test_layout_packs_distances_then_slots() -> None:
    lay = AvoidLayout(20, 6)
    assert lay.size == lay.base_size + 6 + 6 * 20 * 3
    base = np.arange(lay.base_size, dtype=float)
    q = np.full((6, 20, 3), FAR_AWAY_M)
    q[1, 3] = (1.0, 2.0, 3.0)
    p = lay.pack_neighbours(base, np.full(6, 1.5), q)
    np.testing.assert_array_equal(p[lay.separation], 1.5)
    np.testing.assert_array_equal(p[lay.slots].reshape(6, 20, 3)[1, 3], (1.0, 2.0, 3.0))


def test_late_broadcast_is_extrapolated_and_a_silent_one_held_and_grown() -> None:
    rows = np.zeros((21, 3))
    rows[:, 0] = 0.1 * np.arange(21)  # 2 m/s along x, Ts = 0.05 s
    b = Broadcast(sender=1, stamp_s=10.0, ts_s=0.05, positions_m=rows)
    late, grow = aligned(b, 10.3, 20, 0.05)  # 0.3 s late: the tail runs past the prediction
    assert grow == 0.0
    np.testing.assert_allclose(late[:, 0], 0.1 * (np.arange(20) + 7), atol=1e-9)
    held, grow = aligned(b, 10.0 + STALE_S + 2.0, 20, 0.05)
    np.testing.assert_allclose(held, np.zeros((20, 3)))
    assert grow == pytest.approx(2.0 * GROWTH_MPS)


def test_pick_takes_the_nearest_within_radius_and_keeps_right() -> None:
    own = np.tile([0.0, 0.0, 2.0], (20, 1))
    others = np.stack([np.tile([x, 0.0, 2.0], (20, 1)) for x in (3.0, 30.0, 1.5)])
    slots, dist = pick(own, others, np.ones(3), 6, 5.0, np.array([1.0, 0.0]), 0.2)
    assert len(slots) == 2  # the one 30 m away gets no slot
    np.testing.assert_allclose(slots[:, 0, 0], [1.5, 3.0])  # nearest first
    np.testing.assert_allclose(slots[:, 0, 1], 0.2)  # shifted to the left of +x travel
    np.testing.assert_allclose(dist, 1.2)
    unshifted, dist = pick(own, others, np.ones(3), 1, 5.0, None)
    np.testing.assert_allclose(unshifted[:, 0], [[1.5, 0.0, 2.0]])
    np.testing.assert_allclose(dist, 1.0)


def test_the_simulator_brakes_a_solve_whose_broadcast_path_cuts_a_distance(
    open_solver_type: type,
) -> None:
    """sitl-sim's worker checks an avoiding solve on the path it predicts for the broadcast
    (not inside the solve): a neighbour on top of the vehicle over the whole horizon cannot
    be separated from, so the vehicle brakes and broadcasts the braking path."""
    from types import SimpleNamespace

    from sitl_sim.dynamics.contact_board import ContactBoard
    from sitl_sim.nmpc import make_solver
    from sitl_sim.nmpc.neighbours import broadcast_positions
    from sitl_sim.process.avoidance import WorkerAvoidance

    config = NmpcConfig()
    worker = WorkerAvoidance(ContactBoard.local(2), [0], [SimpleNamespace(sysid=1)])
    worker.solvers = [open_solver_type(AvoidConfig())]
    plain = make_solver(config)
    x = np.zeros((1, 8))
    x[0, 0:3] = (0.0, 0.0, 2.0)
    x[0, 3] = 2.0  # flying +x at 2 m/s
    n = config.horizon
    ref = PathReference(np.vstack([x[0, 0:3], [10.0, 0.0, 2.0]]), 2.0).horizon(0.0, n, 0.05)
    u = plain.solve(x[0], config.u_hover, ref)[None].copy()
    ahead = np.tile(x[0, 0:3], (n, 1))
    ahead[:, 0] += 0.1 * np.arange(1, n + 1)  # it sits on the vehicle, moving like it
    worker._candidate[0] = (ahead[None], np.array([SEPARATION_M]))
    used: list = [plain]
    rows = worker.settle(x, used, u, config.u_hover[None], [ref], [None], config)
    solver = worker.solvers[0]
    assert used[0] is solver and worker.avoid_solves == 1
    assert solver.brakes == 1 and solver.last_status.status == STATUS_BRAKED
    np.testing.assert_allclose(u[0], brake_input(x[0], config))
    assert rows is not None  # what it broadcasts is the braking path
    braking = broadcast_positions(x, np.tile(u[0], n)[None], config)
    np.testing.assert_allclose(rows, braking)
