"""The NMPC: OpEn agrees with converged IPOPT, flies the plant, is safe, weights are runtime."""

from __future__ import annotations

import multiprocessing
import time
from pathlib import Path

import numpy as np
import pytest

from sitl_sim.autopilot.reference import HoldReference, PathReference
from sitl_sim.dynamics.plant import GRAVITY_MPS2, NX, Plant
from sitl_sim.errors import ConfigError, SolverBuildError
from sitl_sim.nmpc import NmpcConfig, NmpcSolver, NmpcWeights, ParamLayout, make_solver
from sitl_sim.nmpc.base import STATUS_FAILED, STATUS_INVALID_INPUT
from sitl_sim.nmpc.build_cache import READY_MARKER, cache_root, ensure_built
from sitl_sim.nmpc.closed_loop import fly
from sitl_sim.nmpc.model import predict

pytestmark = pytest.mark.sitl  # starts processes (concurrent solver builds)

CONFIG = NmpcConfig()
N = CONFIG.horizon
START_M = np.array([0.0, 0.0, 1.0])
TARGET_M = np.array([5.0, 0.0, 1.0])
INPUT_RANGE = np.array([2 * GRAVITY_MPS2, 1.0, 1.0])


@pytest.fixture(scope="module")
def open_solver() -> NmpcSolver:
    return make_solver(CONFIG, "open")


@pytest.fixture(scope="module")
def ipopt_solver() -> NmpcSolver:
    return make_solver(CONFIG, "ipopt")


def hover_state(p_m: np.ndarray = START_M) -> np.ndarray:
    x = np.zeros(NX)
    x[0:3] = p_m
    return x


def step_reference() -> np.ndarray:
    return HoldReference(TARGET_M).horizon(0.0, N, CONFIG.ts_s)


def test_parameter_layout_is_contiguous() -> None:
    lay = ParamLayout(N)
    blocks = [lay.x0, lay.u_prev, lay.x_ref, lay.u_ref, lay.qx, lay.qu, lay.qdu]
    assert [b.start for b in blocks[1:]] == [b.stop for b in blocks[:-1]]
    assert lay.size == 8 + 3 + 8 * N + 3 + 8 + 3 + 3


def test_open_agrees_with_ipopt_on_a_step(
    open_solver: NmpcSolver, ipopt_solver: NmpcSolver
) -> None:
    for solver in (open_solver, ipopt_solver):
        solver.reset()
    x0, u_hover = hover_state(), CONFIG.u_hover
    u_open = open_solver.solve(x0, u_hover, step_reference())
    u_ipopt = ipopt_solver.solve(x0, u_hover, step_reference())
    assert ipopt_solver.last_status.status == "converged"
    assert np.all(np.abs(u_open - u_ipopt) <= 1e-3 * INPUT_RANGE)


def test_open_agrees_with_ipopt_along_a_smooth_flight(
    open_solver: NmpcSolver, ipopt_solver: NmpcSolver
) -> None:
    reference = PathReference(np.vstack([START_M, [6.0, 8.0, 1.0]]), cruise_speed_mps=2.0)
    runs = []
    for solver in (open_solver, ipopt_solver):
        solver.reset()
        runs.append(fly(solver, Plant(CONFIG.plant, 200.0), reference, hover_state(), 60))
    u_gap = np.abs(runs[0].inputs - runs[1].inputs).max(axis=0)
    assert np.all(u_gap <= 5e-4 * INPUT_RANGE)
    path_gap_m = np.linalg.norm(runs[0].states[:, 0:3] - runs[1].states[:, 0:3], axis=1)
    assert path_gap_m.max() < 1e-3
    assert runs[0].tracking_error_m().max() < 0.2


def test_closed_loop_reaches_a_waypoint_5_m_away_and_settles(open_solver: NmpcSolver) -> None:
    open_solver.reset()
    run = fly(open_solver, Plant(CONFIG.plant, 200.0), HoldReference(TARGET_M), hover_state(), 140)
    error_m = run.tracking_error_m()
    assert error_m[-1] < 0.4
    last_second = slice(-20, None)
    assert error_m[last_second].max() < 0.05
    assert np.linalg.norm(run.states[last_second, 3:6], axis=1).max() < 0.05
    assert run.fallbacks == 0


def test_inputs_stay_within_bounds_on_an_extreme_reference(open_solver: NmpcSolver) -> None:
    open_solver.reset()
    far = HoldReference(np.array([100.0, -100.0, 50.0])).horizon(0.0, N, CONFIG.ts_s)
    u0 = open_solver.solve(hover_state(), CONFIG.u_hover, far)
    lo, hi = (np.asarray(b).reshape(N, 3) for b in CONFIG.bounds())
    seq = open_solver.predicted_inputs
    assert np.all(seq >= lo - 1e-12)
    assert np.all(seq <= hi + 1e-12)
    np.testing.assert_allclose(u0, seq[0])
    predicted = open_solver.predicted_states(hover_state())
    assert predicted.shape == (N, NX)
    assert predicted[-1, 2] > 1.5  # the plan climbs
    assert u0[0] == pytest.approx(CONFIG.thrust_max_mps2, rel=1e-3)  # climbing hard


@pytest.mark.parametrize("field", ["x0", "u_prev", "x_ref"])
def test_non_finite_input_gives_a_finite_fallback(open_solver: NmpcSolver, field: str) -> None:
    open_solver.reset()
    good = open_solver.solve(hover_state(), CONFIG.u_hover, step_reference())
    args = {"x0": hover_state(), "u_prev": CONFIG.u_hover, "x_ref": step_reference()}
    args[field] = args[field].copy()
    args[field].flat[0] = np.nan if field != "u_prev" else np.inf
    u = open_solver.solve(args["x0"], args["u_prev"], args["x_ref"])
    assert np.isfinite(u).all()
    assert open_solver.last_status.status == STATUS_INVALID_INPUT
    assert open_solver.last_status.used_fallback
    assert np.linalg.norm(u - good) < 0.5  # the shifted previous plan, not garbage
    u_after = open_solver.solve(hover_state(), CONFIG.u_hover, step_reference())
    assert np.isfinite(u_after).all()
    assert not open_solver.last_status.used_fallback


def test_fallback_before_any_solve_is_hover(open_solver: NmpcSolver) -> None:
    open_solver.reset()
    x0 = np.full(NX, np.nan)
    np.testing.assert_array_equal(
        open_solver.solve(x0, CONFIG.u_hover, step_reference()), [GRAVITY_MPS2, 0.0, 0.0]
    )


def test_runtime_weights_change_behaviour_and_match_ipopt(
    open_solver: NmpcSolver, ipopt_solver: NmpcSolver
) -> None:
    light_x = NmpcWeights(qx=(1.0, 6.0, 40.0, 2.0, 2.0, 3.0, 8.0, 8.0))
    heavy_x = NmpcWeights(qx=(20.0, 6.0, 40.0, 2.0, 2.0, 3.0, 8.0, 8.0))
    x0, u_hover = hover_state(), CONFIG.u_hover
    ref = HoldReference(START_M + np.array([0.5, 0.0, 0.0])).horizon(0.0, N, CONFIG.ts_s)
    pitch = {}
    for name, weights in (("light_x", light_x), ("default", None), ("heavy_x", heavy_x)):
        open_solver.reset()
        ipopt_solver.reset()
        u_open = open_solver.solve(x0, u_hover, ref, weights)
        u_ipopt = ipopt_solver.solve(x0, u_hover, ref, weights)
        assert np.all(np.abs(u_open - u_ipopt) <= 1e-2 * INPUT_RANGE)
        pitch[name] = u_open[2]
    assert pitch["light_x"] > 0.0  # target is east: positive pitch
    assert pitch["default"] > pitch["light_x"] + 0.05
    assert pitch["heavy_x"] > pitch["default"] + 0.05


def test_prediction_of_the_model_matches_the_plant() -> None:
    u_seq = np.tile([1.1 * GRAVITY_MPS2, 0.2, -0.1], (N, 1))
    predicted = predict(hover_state(), u_seq, CONFIG)
    plant = Plant(CONFIG.plant, 200.0)
    x = hover_state().reshape(1, NX)
    for j in range(N):
        x = plant.run(x, u_seq[j : j + 1], 10)
        np.testing.assert_allclose(predicted[j], x[0], atol=1e-5)


def test_unknown_backend_is_refused() -> None:
    with pytest.raises(ConfigError):
        make_solver(CONFIG, "acados")  # type: ignore[arg-type]


def test_bad_weights_are_refused() -> None:
    with pytest.raises(ConfigError):
        NmpcWeights(qx=(1.0, 2.0))
    with pytest.raises(ConfigError):
        NmpcWeights(qu=(1.0, -1.0, 1.0))


class _Failing(NmpcSolver):
    def _solve_raw(self, p: np.ndarray, u_guess: np.ndarray):  # type: ignore[no-untyped-def]
        from sitl_sim.nmpc.base import RawSolution

        return RawSolution(np.full_like(u_guess, np.nan), False, 3, "diverged")


def test_a_solver_returning_nan_falls_back() -> None:
    solver = _Failing(CONFIG)
    u = solver.solve(hover_state(), CONFIG.u_hover, step_reference())
    np.testing.assert_array_equal(u, CONFIG.u_hover)
    assert solver.last_status.status == STATUS_FAILED


def _slow_build(out: Path, log: str) -> None:
    with open(log, "a") as fh:
        fh.write("built\n")
    time.sleep(0.5)
    (out / "artefact").write_text("ok")


def _build_in_child(cache_home: str, log: str) -> str:
    import os

    os.environ["XDG_CACHE_HOME"] = cache_home
    return str(ensure_built("demo", lambda out: _slow_build(out, log)))


def test_concurrent_builds_run_once(tmp_path: Path) -> None:
    log = tmp_path / "log.txt"
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(3) as pool:
        folders = pool.starmap(_build_in_child, [(str(tmp_path), str(log))] * 3)
    assert len(set(folders)) == 1
    assert log.read_text().count("built") == 1
    folder = Path(folders[0])
    assert (folder / READY_MARKER).is_file()
    assert (folder / "artefact").read_text() == "ok"
    assert folder.parent == tmp_path / "fleet-gcs" / "nmpc"


def test_failed_build_raises_and_leaves_nothing(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))

    def broken(out: Path) -> None:
        raise RuntimeError("cargo says no")

    with pytest.raises(SolverBuildError, match="cargo says no"):
        ensure_built("broken", broken)
    root = cache_root()
    assert not (root / "broken").exists()
    assert [p.name for p in root.iterdir() if p.name.startswith(".broken")] == []


def test_a_failing_cargo_build_raises_with_its_output(tmp_path: Path) -> None:
    from sitl_sim.nmpc.open_backend import run_cargo

    (tmp_path / "Cargo.toml").write_text('[package]\nname = "broken"\nversion = "0.1.0"\n')
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "lib.rs").write_text("this is not rust\n")
    with pytest.raises(SolverBuildError, match="cargo build failed") as info:
        run_cargo(tmp_path, tmp_path / "target")
    assert "error" in str(info.value)
