"""Moving path reference (trapezoidal speed along arc length) and hold reference."""

from __future__ import annotations

import numpy as np
import pytest

from sitl_sim.autopilot.reference import HoldReference, PathReference, horizon_times
from sitl_sim.errors import ConfigError

L_PATH_M = np.array([[0.0, 0.0, 1.0], [3.0, 4.0, 1.0], [3.0, 4.0, 3.0]])


def test_arc_length_of_a_polyline() -> None:
    ref = PathReference(L_PATH_M, cruise_speed_mps=2.0)
    assert ref.length_m == pytest.approx(7.0)
    points = ref.position_at_arc_m(np.array([0.0, 2.5, 5.0, 6.0, 7.0, 99.0]))
    expected = [[0, 0, 1], [1.5, 2, 1], [3, 4, 1], [3, 4, 2], [3, 4, 3], [3, 4, 3]]
    np.testing.assert_allclose(points, expected, atol=1e-12)


def test_reference_starts_at_rest_and_stops_exactly_at_the_last_waypoint() -> None:
    ref = PathReference(L_PATH_M, cruise_speed_mps=2.0, max_accel_mps2=1.0, start_time_s=3.0)
    start = ref.states_at(np.array([0.0, 3.0]))
    np.testing.assert_allclose(start[:, 0:3], [L_PATH_M[0]] * 2)
    np.testing.assert_allclose(start[:, 3:6], 0.0)
    end = ref.states_at(np.array([ref.end_time_s, ref.end_time_s + 10.0]))
    np.testing.assert_allclose(end[:, 0:3], [L_PATH_M[-1]] * 2, atol=1e-12)
    np.testing.assert_allclose(end[:, 3:], 0.0, atol=1e-12)
    # 2 s up to 2 m/s (2 m), 3 m at cruise (1.5 s), 2 s down (2 m)
    assert ref.end_time_s == pytest.approx(3.0 + 5.5)


def test_speed_limit_acceleration_limit_and_consistent_velocity() -> None:
    ref = PathReference(L_PATH_M, cruise_speed_mps=2.0, max_accel_mps2=1.0)
    dt = 1e-3
    t = np.arange(0.0, ref.end_time_s + 1.0, dt)
    states = ref.states_at(t)
    speed = np.linalg.norm(states[:, 3:6], axis=1)
    assert speed.max() <= 2.0 + 1e-12
    assert speed.max() == pytest.approx(2.0)
    assert np.abs(np.diff(speed) / dt).max() <= 1.0 + 1e-6
    travelled = np.linalg.norm(np.diff(states[:, 0:3], axis=0), axis=1)
    np.testing.assert_allclose(travelled / dt, 0.5 * (speed[1:] + speed[:-1]), atol=2e-3)
    np.testing.assert_allclose(states[:, 6:], 0.0)


def test_short_path_uses_a_triangular_profile() -> None:
    ref = PathReference(np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0]]), cruise_speed_mps=5.0)
    assert ref.profile.peak_speed_mps == pytest.approx(1.0)  # sqrt(a L)
    assert ref.end_time_s == pytest.approx(2.0)
    np.testing.assert_allclose(ref.states_at(np.array([2.0]))[0, 0:3], [1.0, 0.0, 1.0])


def test_horizon_rows_are_one_step_ahead() -> None:
    ref = PathReference(L_PATH_M, cruise_speed_mps=2.0)
    rows = ref.horizon(1.0, 20, 0.05)
    assert rows.shape == (20, 8)
    np.testing.assert_allclose(rows, ref.states_at(1.0 + 0.05 * np.arange(1, 21)))
    np.testing.assert_allclose(horizon_times(1.0, 3, 0.5), [1.5, 2.0, 2.5])


def test_hold_reference_is_the_point_at_rest() -> None:
    rows = HoldReference(np.array([1.0, 2.0, 3.0])).horizon(0.0, 20, 0.05)
    assert rows.shape == (20, 8)
    np.testing.assert_allclose(rows[:, 0:3], [[1.0, 2.0, 3.0]] * 20)
    np.testing.assert_allclose(rows[:, 3:], 0.0)


def test_repeated_waypoints_are_merged_and_a_single_point_holds() -> None:
    ref = PathReference(np.vstack([L_PATH_M[:1], L_PATH_M]), cruise_speed_mps=2.0)
    assert ref.length_m == pytest.approx(7.0)
    single = PathReference(L_PATH_M[:1], cruise_speed_mps=2.0)
    np.testing.assert_allclose(single.horizon(0.0, 5, 0.1)[:, 0:3], [L_PATH_M[0]] * 5)


@pytest.mark.parametrize(
    ("waypoints", "speed", "accel"),
    [
        (np.zeros((0, 3)), 1.0, 1.0),
        (np.zeros((2, 2)), 1.0, 1.0),
        (np.array([[0.0, 0.0, np.nan]]), 1.0, 1.0),
        (L_PATH_M, 0.0, 1.0),
        (L_PATH_M, 1.0, -1.0),
    ],
)
def test_bad_reference_arguments_raise(waypoints: np.ndarray, speed: float, accel: float) -> None:
    with pytest.raises(ConfigError):
        PathReference(waypoints, speed, accel)
