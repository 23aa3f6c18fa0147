"""The RK4 plant of eq. (4): equilibria, analytic solutions, conventions, ground, rates."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_sim.dynamics.plant import (
    GRAVITY_MPS2,
    NU,
    NX,
    Plant,
    PlantParams,
    dynamics,
    hover_input,
    substeps,
)
from sitl_sim.errors import ConfigError, RateMismatchError

G = GRAVITY_MPS2
PARAMS = PlantParams()


def state(**values: float) -> np.ndarray:
    names = ["px", "py", "pz", "vx", "vy", "vz", "roll", "pitch"]
    x = np.zeros((1, NX))
    for key, value in values.items():
        x[0, names.index(key)] = value
    return x


def test_hover_at_thrust_g_is_an_equilibrium() -> None:
    plant = Plant(PARAMS, 200.0)
    x0 = state(px=1.0, py=-2.0, pz=3.0)
    x = plant.run(x0, hover_input(1), 400)
    np.testing.assert_allclose(x, x0, atol=1e-12)


def test_free_fall_matches_the_analytic_solution_with_drag() -> None:
    plant = Plant(PARAMS, 100.0)
    az = PARAMS.drag_z_per_s
    t_s = 2.0
    x = plant.run(state(pz=100.0), np.zeros((1, NU)), int(t_s * 100))
    vz = -G / az * (1.0 - np.exp(-az * t_s))
    z = 100.0 - G / az * t_s + G / az**2 * (1.0 - np.exp(-az * t_s))
    assert x[0, 5] == pytest.approx(vz, abs=1e-8)
    assert x[0, 2] == pytest.approx(z, abs=1e-8)


def test_vertical_fall_approaches_g_over_drag() -> None:
    plant = Plant(PARAMS, 100.0)
    x = plant.run(state(pz=1e5), np.zeros((1, NU)), 2_000)  # 20 s of v = v_inf (1 - e^-kt)
    k = PARAMS.drag_z_per_s
    assert x[0, 5] == pytest.approx(-G / k * (1.0 - np.exp(-k * 20.0)), rel=1e-6)


def test_a_held_pitch_approaches_its_terminal_speed() -> None:
    pitch = 0.2
    plant = Plant(PARAMS, 100.0)
    u = np.array([[G / np.cos(pitch), 0.0, pitch]])
    x = plant.run(state(pz=10.0, pitch=pitch), u, 2_000)  # 20 s of v = v_inf (1 - e^-kt)
    k = PARAMS.drag_x_per_s
    assert x[0, 3] == pytest.approx(G * np.tan(pitch) / k * (1.0 - np.exp(-k * 20.0)), rel=1e-6)
    assert x[0, 5] == pytest.approx(0.0, abs=1e-9)


def test_positive_pitch_accelerates_east_and_positive_roll_south() -> None:
    u = np.array([[G, 0.0, 0.0]])
    pitched = dynamics(state(pitch=0.1), u, PARAMS)[0]
    rolled = dynamics(state(roll=0.1), u, PARAMS)[0]
    assert pitched[3] > 0.0
    assert pitched[4] == pytest.approx(0.0)
    assert rolled[4] < 0.0
    assert rolled[3] == pytest.approx(0.0)
    assert pitched[3] == pytest.approx(G * np.sin(0.1))
    assert rolled[4] == pytest.approx(-G * np.sin(0.1))


def test_attitude_follows_its_reference_with_time_constant_tau() -> None:
    plant = Plant(PARAMS, 200.0)
    x = plant.run(state(pz=5.0), np.array([[G, 0.3, -0.2]]), 100)  # 0.5 s = tau
    expected = 1.0 - np.exp(-1.0)
    assert x[0, 6] == pytest.approx(0.3 * expected, rel=1e-8)
    assert x[0, 7] == pytest.approx(-0.2 * expected, rel=1e-8)


def _manoeuvre(rate_hz: float) -> np.ndarray:
    plant = Plant(PARAMS, rate_hz)
    x0 = state(pz=5.0, vx=1.0, vy=-0.5, vz=0.3, roll=0.3, pitch=-0.4)
    u = np.array([[1.3 * G, -0.5, 0.5]])
    return plant.run(x0, u, round(rate_hz))[0]


def test_rk4_converges_with_fourth_order() -> None:
    fine = _manoeuvre(1600.0)  # its error is (100/1600)^4 of the 100 Hz one
    err_100 = np.abs(_manoeuvre(100.0) - fine).max()
    err_200 = np.abs(_manoeuvre(200.0) - fine).max()
    assert err_100 < 1e-6
    assert 12.0 < err_100 / err_200 < 20.0


def test_a_falling_vehicle_stops_on_the_ground() -> None:
    plant = Plant(PARAMS, 200.0)
    x = plant.run(state(px=1.0, pz=0.5), np.zeros((1, NU)), 400)
    assert x[0, 2] == 0.0
    assert x[0, 5] == 0.0
    assert x[0, 0] == pytest.approx(1.0)


def test_landed_vehicle_with_thrust_below_g_stays_put() -> None:
    plant = Plant(PARAMS, 200.0)
    x0 = state(px=2.0, py=3.0, pz=1.5)
    u = np.array([[0.8 * G, 0.3, 0.3]])
    x = plant.run(x0, u, 200, ground_z_m=1.5)
    np.testing.assert_array_equal(x[0, 0:6], x0[0, 0:6])


def test_thrust_above_g_lifts_off() -> None:
    plant = Plant(PARAMS, 200.0)
    x = plant.run(state(), np.array([[1.2 * G, 0.0, 0.0]]), 200)
    assert x[0, 2] > 0.5
    assert x[0, 5] > 0.0


def test_ground_height_is_per_vehicle() -> None:
    plant = Plant(PARAMS, 200.0)
    x0 = np.vstack([state(pz=3.0), state(pz=3.0)])
    x = plant.run(x0, np.zeros((2, NU)), 600, ground_z_m=np.array([0.0, 2.0]))
    np.testing.assert_array_equal(x[:, 2], [0.0, 2.0])


def test_vectorised_step_equals_per_vehicle_steps() -> None:
    rng = np.random.default_rng(7)
    n = 64
    x = rng.normal(size=(n, NX))
    x[:, 2] = rng.uniform(0.0, 0.05, size=n)  # some hit the ground
    u = np.column_stack([rng.uniform(0, 2 * G, n), rng.uniform(-0.5, 0.5, (n, 2))])
    ground = rng.uniform(-0.1, 0.02, size=n)
    plant = Plant(PARAMS, 200.0)
    together = plant.step(x, u, ground)
    for i in range(n):
        alone = plant.step(x[i : i + 1], u[i : i + 1], ground[i : i + 1])
        np.testing.assert_allclose(together[i], alone[0], rtol=0, atol=1e-14)


def test_substeps_of_matching_rates() -> None:
    assert substeps(200.0, 20.0) == 10
    assert substeps(250.0, 50.0) == 5
    assert Plant(PARAMS, 200.0).substeps_for(20.0) == 10


@pytest.mark.parametrize(("plant_hz", "control_hz"), [(200.0, 30.0), (100.0, 40.0), (100.0, 0.0)])
def test_rate_mismatch_raises(plant_hz: float, control_hz: float) -> None:
    with pytest.raises(RateMismatchError):
        substeps(plant_hz, control_hz)


def test_plant_rate_below_100_hz_is_refused() -> None:
    with pytest.raises(ConfigError):
        Plant(PARAMS, 50.0)


def test_compiled_derivative_is_eq_4_written_out() -> None:
    rng = np.random.default_rng(4)
    x, u, wind = rng.normal(size=(5, NX)), rng.normal(size=(5, NU)), rng.normal(size=(5, 3))
    roll, pitch, thrust = x[:, 6], x[:, 7], u[:, 0]
    want = np.empty_like(x)
    want[:, 0:3] = x[:, 3:6]
    want[:, 3:6] = thrust[:, None] * np.stack(
        [np.cos(roll) * np.sin(pitch), -np.sin(roll), np.cos(roll) * np.cos(pitch)], axis=1
    )
    want[:, 5] -= G
    want[:, 3:6] -= np.array(PARAMS.drag_per_s) * (x[:, 3:6] - wind)
    want[:, 6] = (PARAMS.roll_gain * u[:, 1] - roll) / PARAMS.roll_tau_s
    want[:, 7] = (PARAMS.pitch_gain * u[:, 2] - pitch) / PARAMS.pitch_tau_s
    np.testing.assert_allclose(dynamics(x, u, PARAMS, wind), want, rtol=1e-12, atol=1e-12)


def test_broadcast_rollout_equals_the_plants_rk4_steps() -> None:
    from sitl_sim.dynamics.plant import rk4_step
    from sitl_sim.nmpc.model import NmpcConfig
    from sitl_sim.nmpc.neighbours import broadcast_positions

    cfg = NmpcConfig()
    rng = np.random.default_rng(5)
    x = rng.normal(size=(3, NX))
    u_seqs = rng.normal(size=(3, cfg.horizon, NU)) + np.array([G, 0.0, 0.0])
    got = broadcast_positions(x, u_seqs, cfg)
    h, xs = cfg.ts_s / cfg.rk4_substeps, x.copy()
    assert got.shape == (3, cfg.horizon + 1, 3)
    np.testing.assert_array_equal(got[:, 0], x[:, 0:3])
    for k in range(cfg.horizon):
        for _ in range(cfg.rk4_substeps):
            xs = rk4_step(xs, u_seqs[:, k], cfg.plant, h)
        np.testing.assert_allclose(got[:, k + 1], xs[:, 0:3], rtol=0, atol=1e-12)
