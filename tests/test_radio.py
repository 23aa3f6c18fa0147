"""The simulated vehicle-to-vehicle radio in the shared board (issue 13), in process."""

from __future__ import annotations

import numpy as np

from sitl_sim.dynamics.contact import IN_AIR
from sitl_sim.dynamics.contact_board import COLUMNS, ContactBoard
from sitl_sim.dynamics.radio import IX_SEQ, Radio
from sitl_sim.nmpc.neighbours import Broadcast


def test_two_workers_hear_each_others_predictions_through_one_buffer() -> None:
    shared = bytearray(3 * COLUMNS * 8)
    a, b = ContactBoard(shared, 3), ContactBoard(shared, 3)
    positions = np.arange(21 * 3, dtype=float).reshape(21, 3)
    Radio(a.radio_table).publish(2, 4.5, 0.05, positions)
    got = Radio(b.radio_table).read(2)
    assert isinstance(got, Broadcast)
    assert (got.sender, got.stamp_s, got.ts_s) == (2, 4.5, 0.05)
    np.testing.assert_array_equal(got.positions_m, positions)
    assert Radio(b.radio_table).read(0) is None  # never said anything
    Radio(a.radio_table).withdraw(2)  # landed: nobody avoids it
    assert Radio(b.radio_table).read(2) is None


def test_a_row_being_written_is_not_read_and_contacts_are_untouched() -> None:
    board = ContactBoard.local(2)
    board.write(1, np.array([1.0, 2.0, 3.0]), IN_AIR)
    radio = Radio(board.radio_table)
    radio.publish(1, 1.0, 0.05, np.zeros((21, 3)))
    radio.table[1, IX_SEQ] += 1.0  # a writer in the middle of its write
    assert radio.read(1) is False
    np.testing.assert_array_equal(board.positions_m()[1], [1.0, 2.0, 3.0])
    assert board.states()[1] == IN_AIR
