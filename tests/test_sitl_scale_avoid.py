"""The fast paths of the simulator's avoidance (issue 13, bench/sitl_scale.py at 64 vehicles)
give the numbers of the slow ones: every broadcast aligned at once, the radio read at once,
and a plain solution whose path keeps every distance flown without an avoiding solve."""

from __future__ import annotations

import numpy as np

from sitl_sim.dynamics.contact_board import ContactBoard
from sitl_sim.dynamics.radio import IX_SEQ, Broadcast, Radio
from sitl_sim.nmpc.avoid_model import FAR_AWAY_M
from sitl_sim.nmpc.avoid_solver import slots_gap_m
from sitl_sim.nmpc.neighbours import STALE_S, aligned, aligned_many


def test_aligned_many_gives_what_aligned_gives_late_early_and_stale() -> None:
    rng = np.random.default_rng(3)
    t_s = 20.0
    # on time, late (extrapolated), stale (held and grown), a stamp ahead of the reader
    stamps = np.array([t_s, t_s - 0.3, t_s - STALE_S - 1.0, t_s + 0.1, t_s - 0.05 * 3])
    periods = np.array([0.05, 0.05, 0.05, 0.05, 0.1])
    for length in (1, 2, 21):
        rows = rng.normal(size=(len(stamps), length, 3))
        many, grown = aligned_many(stamps, periods, rows, t_s, 20, 0.05)
        for k in range(len(stamps)):
            one, grow = aligned(Broadcast(k, stamps[k], periods[k], rows[k]), t_s, 20, 0.05)
            np.testing.assert_allclose(many[k], one, rtol=0.0, atol=1e-12)
            assert grown[k] == grow


def test_read_all_says_what_read_says_of_each_row() -> None:
    board = ContactBoard.local(4)
    radio = Radio(board.radio_table)
    radio.publish(0, 1.0, 0.05, np.ones((21, 3)))
    radio.publish(2, 2.0, 0.05, np.zeros((21, 3)))
    radio.withdraw(2)
    radio.publish(3, 3.0, 0.05, np.full((21, 3), 3.0))
    radio.table[3, IX_SEQ] += 1.0  # being written
    consistent, copy = radio.read_all()
    assert list(consistent) == [True, True, True, False]
    assert radio.read(3) is False and radio.read(1) is None and radio.read(2) is None
    got = radio.read(0)
    assert isinstance(got, Broadcast)
    np.testing.assert_array_equal(copy[0, 4 : 4 + 63].reshape(21, 3), got.positions_m)


def test_slots_gap_leaves_out_far_away_stages() -> None:
    path = np.zeros((20, 3))
    slots = np.full((2, 20, 3), FAR_AWAY_M)
    assert slots_gap_m(path, slots, np.ones(2)) == float("inf")
    slots[0, :5] = (2.0, 0.0, 0.0)  # 2 m away for the first five stages, then free
    assert slots_gap_m(path, slots, np.array([1.2, 1.0])) == 2.0 - 1.2
