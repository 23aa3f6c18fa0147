"""The shared board of vehicle states: positions and contact marks of every vehicle of a
simulator, in shared memory, so that vehicles stepped by different worker processes can touch.

The Supervisor creates one board (:func:`create`, a lock-free ``multiprocessing`` RawArray of
the spawn context) and hands it to every worker. Row i belongs to vehicle i (fleet index):
``[x, y, z, state, hit_by, t, vx, vy, vz]``. Every tick each worker writes x, y, z, state
(:mod:`sitl_sim.dynamics.contact`: absent, on the ground, in the air), its simulated time and
the velocity of its own vehicles, then looks for contacts of its vehicles with every vehicle.
A worker that finds a contact of its vehicle i with another worker's vehicle j crashes i and
writes ``hit_by = i + 1`` into row j; the owner of j crashes j when it sees the mark (both
crash even if only one worker saw the contact, e.g. because the other had not stepped yet).
Each 8-byte field has one writer at a time (the owner writes columns 0..3 and 5..8, others
column 4), so no lock is needed. Another worker's row may be a few ticks old or new (workers
keep in step within a slack): readers move it to their own time with its velocity before
they measure distances. The rest of a row is the vehicle's radio broadcast (its predicted
trajectory), written and read by :mod:`sitl_sim.dynamics.radio`.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sitl_sim.dynamics.contact import ABSENT, IntArray, contacts
from sitl_sim.dynamics.plant import FloatArray

CONTACT_COLUMNS = 9
IX_STATE = 3
IX_HIT_BY = 4
IX_T = 5
"""Simulated time the row's position is of (its worker's tick), s."""
IX_V = 6
"""Velocity (3 columns): other workers' rows are moved to the reader's time with it."""
MIN_COLUMNS = 5
"""Position, state and contact mark: a buffer this wide has no time (no extrapolation)."""
MAX_EXTRAPOLATION_S = 0.5
"""A row older (or newer) than this is moved this far at most (a stalled worker), s."""
RADIO_STAGES = 20
"""Predicted stages a row's radio part carries (the NMPC's horizon N)."""
RADIO_COLUMNS = 4 + 3 * (RADIO_STAGES + 1)
"""The vehicle-to-vehicle radio's part of a row (:mod:`sitl_sim.dynamics.radio`): sequence,
stamp, Ts, rows, then the positions."""
COLUMNS = CONTACT_COLUMNS + RADIO_COLUMNS


def create(ctx: Any, n_vehicles: int) -> Any:
    """A zeroed board for ``n_vehicles`` in shared memory (pass it to the workers)."""
    return ctx.RawArray("d", n_vehicles * COLUMNS)


class ContactBoard:
    """A worker's view of the shared board (numpy over the shared buffer)."""

    def __init__(self, raw: Any, n_vehicles: int) -> None:
        self._raw = raw  # keeps the shared buffer alive
        flat = np.frombuffer(raw, dtype=np.float64)
        columns = len(flat) // max(1, n_vehicles)
        self.table: FloatArray = flat.reshape(n_vehicles, columns)
        self._timed = columns >= CONTACT_COLUMNS
        # a buffer of contact columns only (an older caller) gets a radio of this process
        self._radio: FloatArray = (
            self.table[:, CONTACT_COLUMNS:COLUMNS]
            if columns >= COLUMNS
            else np.zeros((n_vehicles, RADIO_COLUMNS))
        )

    @classmethod
    def local(cls, n_vehicles: int) -> ContactBoard:
        """A board in this process only (one worker, or tests)."""
        return cls(bytearray(n_vehicles * COLUMNS * 8), n_vehicles)

    @property
    def radio_table(self) -> FloatArray:
        """The radio part of every row (n, RADIO_COLUMNS), a view over the shared buffer."""
        return self._radio

    def write(self, index: int, x: FloatArray, state: float, t_s: float = 0.0) -> None:
        """Publish vehicle ``index``'s position (``x[0:3]``; ``x[3:6]``, if there, is its
        velocity) and state at simulated time ``t_s``."""
        self.write_many(np.array([index]), np.asarray(x, dtype=np.float64)[None], np.array([state]),
                        t_s)  # fmt: skip

    def write_many(
        self, indices: IntArray, x: FloatArray, states: FloatArray, t_s: float = 0.0
    ) -> None:
        """Publish the positions (``x[:, 0:3]``, velocities ``x[:, 3:6]`` if there) and
        states (n,) of vehicles ``indices`` at simulated time ``t_s``."""
        self.table[indices, 0:3] = x[:, 0:3]
        self.table[indices, IX_STATE] = states
        if self._timed:
            self.table[indices, IX_T] = t_s
            self.table[indices, IX_V : IX_V + 3] = x[:, 3:6] if x.shape[1] >= 6 else 0.0

    def positions_m(self, at_t_s: float | None = None) -> FloatArray:
        """A snapshot of every vehicle's position (n, 3); with ``at_t_s``, each row moved
        with its velocity from its own time to ``at_t_s``: another worker's row may be a few
        ticks old or new, and positions of different times would put two vehicles closer or
        farther than they ever were (by up to the closing speed times the skew)."""
        rows = self.table.copy()
        snapshot: FloatArray = rows[:, 0:3]
        if at_t_s is not None and self._timed:
            dt = np.clip(at_t_s - rows[:, IX_T], -MAX_EXTRAPOLATION_S, MAX_EXTRAPOLATION_S)
            snapshot = snapshot + rows[:, IX_V : IX_V + 3] * dt[:, None]
        return snapshot

    def states(self) -> FloatArray:
        """A snapshot of every vehicle's state (n,)."""
        snapshot: FloatArray = self.table[:, IX_STATE].copy()
        return snapshot

    def mark_hit(self, index: int, by_index: int) -> None:
        """Tell vehicle ``index``'s worker that vehicle ``by_index`` touched it."""
        self.table[index, IX_HIT_BY] = by_index + 1

    def hit_by(self, index: int) -> int | None:
        """The vehicle another worker saw touching vehicle ``index``, or None."""
        mark = int(self.table[index, IX_HIT_BY])
        return mark - 1 if mark > 0 else None

    def resolve(
        self, own: IntArray, body_radius_m: float, at_t_s: float | None = None
    ) -> list[tuple[int, int]]:
        """Every (mine, other) such that vehicle ``mine`` (one of ``own``) must crash
        because it touches ``other``: contacts seen now (at ``at_t_s``, see
        :meth:`positions_m`; the other vehicle, if it is not ours, is marked so that its
        worker crashes it too) and marks left by other workers. Call after writing every
        own vehicle."""
        found = contacts(own, self.positions_m(at_t_s), self.states(), body_radius_m)
        if found:
            mine = {int(i) for i in own}
            for a, b in found:
                if b not in mine:
                    self.mark_hit(b, a)
        marks = self.table[own, IX_HIT_BY]
        hit = (marks > 0.0) & (self.table[own, IX_STATE] != ABSENT)
        for i, mark in zip(own[hit], marks[hit], strict=True):
            found.append((int(i), int(mark) - 1))
        return found
