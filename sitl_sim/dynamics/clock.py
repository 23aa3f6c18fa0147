"""Simulated time and its pacing against the wall clock.

Simulated time advances in whole control ticks (``Rates.control_hz``, the NMPC's 20 Hz);
each tick integrates the plant ``Rates.substeps`` times at ``Rates.plant_hz`` (>= 100 Hz).
Every periodic job (telemetry streams, the NMPC) runs every whole number of control ticks:
a configured rate whose period is not a whole number of ticks raises RateMismatchError.
``SimClock`` keeps the loop ``speed`` times faster than real time; when the loop cannot keep
up it runs as fast as it can and counts the lag (``real_time_factor`` reports what it held).
MAVLink timestamps (time_boot_ms, TIMESYNC) follow simulated time; link time-outs (mission
protocol, offboard stream loss) use the wall clock, so a client written for real time works
at any ``--speed``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

from sitl_sim.dynamics.plant import MIN_PLANT_RATE_HZ, substeps
from sitl_sim.errors import ConfigError, RateMismatchError

DEFAULT_PLANT_HZ = 100.0
"""Plant RK4 rate, Hz (eq. (4) integrated at 5 sub-steps per NMPC period; the attitude
time constant is 0.5 s, so RK4 at 10 ms is far below any error that matters here)."""
DEFAULT_CONTROL_HZ = 20.0
"""NMPC rate, Hz: the paper's Ts = 50 ms."""
MAX_LAG_S = 1.0
"""Wall-clock lag after which pacing stops trying to catch up, s (below it, late ticks run
back to back so that the average rate stays exact)."""


@dataclass(frozen=True)
class Rates:
    """The loop's explicit rates."""

    plant_hz: float = DEFAULT_PLANT_HZ
    control_hz: float = DEFAULT_CONTROL_HZ

    def __post_init__(self) -> None:
        if self.plant_hz < MIN_PLANT_RATE_HZ:
            raise ConfigError(f"plant rate {self.plant_hz} Hz is below {MIN_PLANT_RATE_HZ} Hz")
        substeps(self.plant_hz, self.control_hz)

    @property
    def substeps(self) -> int:
        """Plant steps per control tick."""
        return substeps(self.plant_hz, self.control_hz)

    @property
    def tick_s(self) -> float:
        """Control period, s."""
        return 1.0 / self.control_hz

    def ticks_for_rate(self, rate_hz: float) -> int:
        """Control ticks per period of a periodic job; RateMismatchError unless whole."""
        if not rate_hz > 0.0:
            raise RateMismatchError(f"rate must be positive, got {rate_hz}")
        return substeps(self.control_hz, rate_hz)

    def ticks_for_interval(self, interval_s: float) -> int:
        """Nearest whole number of ticks (>= 1) for a client-requested interval."""
        return max(1, round(interval_s * self.control_hz))


class SimClock:
    """Tick counter plus wall-clock pacing at ``speed`` x real time."""

    def __init__(self, rates: Rates, speed: float) -> None:
        if not speed > 0.0:
            raise ConfigError(f"--speed must be > 0, got {speed}")
        self.rates = rates
        self.speed = float(speed)
        self.tick = 0
        self._wall0 = time.monotonic()
        self._tick0 = 0
        self.lag_events = 0
        self.started_wall = self._wall0

    @property
    def sim_time_s(self) -> float:
        """Simulated time since boot, s."""
        return self.tick / self.rates.control_hz

    @property
    def time_boot_ms(self) -> int:
        """Simulated time since boot, ms (MAVLink time_boot_ms)."""
        return (
            (self.tick * 1000) // round(self.rates.control_hz)
            if self._whole_hz
            else int(self.sim_time_s * 1000.0)
        )

    @property
    def _whole_hz(self) -> bool:
        return float(self.rates.control_hz).is_integer()

    def next_deadline_wall(self) -> float:
        """Wall time (time.monotonic) at which the next tick is due."""
        ticks = self.tick + 1 - self._tick0
        return self._wall0 + ticks * self.rates.tick_s / self.speed

    def advance(self) -> None:
        """Count one tick; re-anchor pacing if the loop fell more than MAX_LAG_S behind."""
        self.tick += 1
        now = time.monotonic()
        due = self._wall0 + (self.tick - self._tick0) * self.rates.tick_s / self.speed
        if now - due > MAX_LAG_S:
            self.lag_events += 1
            self._wall0 = now
            self._tick0 = self.tick

    def real_time_factor(self) -> float:
        """Simulated seconds per wall second since start."""
        elapsed = time.monotonic() - self.started_wall
        return self.sim_time_s / elapsed if elapsed > 0.0 else 0.0
