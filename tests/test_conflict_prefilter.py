"""The pair prefilter of the conflict check (gcs.planning.deconflict.conflicts.near_pairs)
never leaves out a pair that comes closer than the limit within the shift window, and the
shortcut of min_separation_m gives the brute-force minimum."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from gcs.planning.deconflict.conflicts import Samples, min_separation_m, near_pairs


def _tracks(seed: int, n: int = 16, steps: int = 130) -> np.ndarray:
    """Random walks at up to 3 m/s (0.1 s steps) from starts in a 30 m box."""
    rng = np.random.default_rng(seed)
    starts = rng.uniform(0.0, 30.0, size=(n, 1, 3))
    steps_m = rng.uniform(-0.3, 0.3, size=(n, steps, 3))
    return starts + np.cumsum(steps_m, axis=1)


def _shifted_min(a: np.ndarray, b: np.ndarray, w: int) -> float:
    steps = a.shape[0]
    best = np.inf
    for s in range(-w, w + 1):
        lo, hi = max(0, -s), min(steps, steps - s)
        best = min(best, float(np.linalg.norm(a[lo + s : hi + s] - b[lo:hi], axis=1).min()))
    return best


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("w", [0, 3, 25])
def test_no_pair_closer_than_the_limit_is_left_out(seed: int, w: int) -> None:
    points = _tracks(seed)
    limit = 5.0
    near = near_pairs(points, limit, w)
    assert not np.tril(near).any()
    close = [
        (i, j) for i, j in itertools.combinations(range(len(points)), 2)
        if _shifted_min(points[i], points[j], w) < limit
    ]  # fmt: skip
    assert close, "the case has close pairs"
    assert all(near[i, j] for i, j in close)
    assert near.sum() < len(points) * (len(points) - 1) // 2, "and clears some pairs"


@pytest.mark.parametrize("spread_m", [1.0, 400.0])
def test_min_separation_is_the_brute_force_minimum(spread_m: float) -> None:
    """Close tracks (the prefilter's pairs hold the minimum) and tracks far apart (none come
    within its distance: every pair is measured)."""
    points = _tracks(3) * (spread_m / 30.0)
    s = Samples(tuple(f"A{k}" for k in range(len(points))), 0.1, points)
    brute = min(
        float(np.linalg.norm(points[i] - points[j], axis=1).min())
        for i, j in itertools.combinations(range(len(points)), 2)
    )
    assert min_separation_m(s) == brute


def test_a_crossing_within_the_shift_window_is_kept() -> None:
    """A flies east through P at sample 100, B flies north through P at sample 125 (3 m/s,
    0.1 s samples): 2.5 s apart, so only the shift window of 25 samples makes them meet
    (centre distance 0), across two chunks whose plain boxes are 1.5 m apart."""
    t = np.arange(300)[:, None]
    a = np.hstack([0.3 * (t - 100), 0 * t, 0 * t + 2.0])
    b = np.hstack([0 * t, 0.3 * (t - 125), 0 * t + 2.0])
    points = np.stack([a, b]).astype(np.float64)
    assert _shifted_min(points[0], points[1], 25) == 0.0
    assert near_pairs(points, 1.0, 25)[0, 1]
    assert not near_pairs(points, 1.0, 0)[0, 1]


def test_parked_tracks_pair_only_by_their_points_and_with_every_mover() -> None:
    """Parked vehicles (one point for the whole horizon) are compared with each other by
    their points only, and every moving track with all of them."""
    steps = 90
    parked = [(0.0, 0.0, 0.0), (0.5, 0.0, 0.0), (20.0, 0.0, 0.0), (40.0, 0.0, 0.0)]
    tracks = [np.repeat(np.array([p]), steps, axis=0) for p in parked]
    t = np.arange(steps)[:, None]
    tracks.append(np.hstack([0.5 * t, 0 * t + 0.4, 0 * t]))  # flies past 0, 0.5, 20 and 40
    near = near_pairs(np.stack(tracks).astype(np.float64), 1.0, 2)
    assert {(int(i), int(j)) for i, j in zip(*np.nonzero(near), strict=True)} == {
        (0, 1),
        (0, 4),
        (1, 4),
        (2, 4),
        (3, 4),
    }
