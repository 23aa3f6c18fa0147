"""The simulated vehicle-to-vehicle radio: each vehicle's predicted trajectory in shared memory.

Every vehicle owns the radio part of its row of the shared board
(:mod:`sitl_sim.dynamics.contact_board`), so vehicles of different worker processes hear
each other: ``[sequence, stamp_s, ts_s, rows, positions (rows x 3)]``. Only the owner writes
a row; it makes the sequence odd while it writes and even again when done (a sequence lock),
and a reader that sees an odd or changed sequence keeps what it heard before. ``rows = 0``
means the vehicle is not flying (landed or a wreck): nobody needs to avoid it. A vehicle that
stops writing (lost link) leaves its last broadcast, which the receivers then see growing
old (:mod:`sitl_sim.nmpc.neighbours` holds and grows it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sitl_sim.dynamics.contact import BoolArray
from sitl_sim.dynamics.contact_board import RADIO_COLUMNS, RADIO_STAGES
from sitl_sim.dynamics.plant import FloatArray

IX_SEQ = 0
IX_STAMP = 1
IX_TS = 2
IX_ROWS = 3
IX_POS = 4
MAX_ROWS = RADIO_STAGES + 1


@dataclass(frozen=True)
class Broadcast:
    """One vehicle's predicted trajectory as the radio carries it."""

    sender: int
    """Fleet index of the sender."""
    stamp_s: float
    """Simulated time of the first row (the sender's state when it solved), s."""
    ts_s: float
    positions_m: FloatArray
    """(N + 1, 3): the position at ``stamp_s`` then the N predicted stages."""


class Radio:
    """A worker's view of every vehicle's radio row."""

    def __init__(self, table: FloatArray) -> None:
        if table.shape[1] != RADIO_COLUMNS:
            raise ValueError(f"radio rows need {RADIO_COLUMNS} columns, got {table.shape[1]}")
        self.table = table

    def publish(self, index: int, stamp_s: float, ts_s: float, positions_m: FloatArray) -> None:
        """Vehicle ``index`` broadcasts its positions (k <= RADIO_STAGES + 1, 3) from stamp_s."""
        rows = min(len(positions_m), MAX_ROWS)
        row = self.table[index]
        seq = row[IX_SEQ]
        row[IX_SEQ] = seq + 1.0
        row[IX_STAMP] = stamp_s
        row[IX_TS] = ts_s
        row[IX_ROWS] = rows
        row[IX_POS : IX_POS + 3 * rows] = np.asarray(positions_m[:rows]).reshape(-1)
        row[IX_SEQ] = seq + 2.0

    def withdraw(self, index: int) -> None:
        """Vehicle ``index`` is not flying: a broadcast with no rows."""
        row = self.table[index]
        seq = row[IX_SEQ]
        row[IX_SEQ] = seq + 1.0
        row[IX_ROWS] = 0.0
        row[IX_SEQ] = seq + 2.0

    def read(self, index: int) -> Broadcast | bool | None:
        """Vehicle ``index``'s newest broadcast; None when it is not flying (or never said
        anything); False when the row was being written (keep what you had)."""
        row = self.table[index]
        seq = row[IX_SEQ]
        copy = row.copy()
        if seq != row[IX_SEQ] or int(seq) % 2 == 1:
            return False
        rows = int(copy[IX_ROWS])
        if rows <= 0:
            return None
        positions = copy[IX_POS : IX_POS + 3 * rows].reshape(rows, 3)
        return Broadcast(index, float(copy[IX_STAMP]), float(copy[IX_TS]), positions)

    def read_all(self) -> tuple[BoolArray, FloatArray]:
        """Every row at once, as one sequence-locked copy: (consistent (n,) bool, the copy
        (n, RADIO_COLUMNS)). A row not consistent was being written (keep what you had);
        a consistent row with ``rows = 0`` is not flying. What :meth:`read` says of each row,
        without one Python call (and Broadcast) per vehicle."""
        before = self.table[:, IX_SEQ].copy()
        copy = self.table.copy()
        after = self.table[:, IX_SEQ]
        consistent: BoolArray = (before == after) & (np.fmod(before, 2.0) == 0.0)
        return consistent, copy
