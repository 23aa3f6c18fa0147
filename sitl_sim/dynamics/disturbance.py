"""Disturbances of the simulator: mean wind, gusts and noise on the reported position.

Pure (numpy only), vectorised over the vehicles of a worker, stepped once per control tick.

- Wind: the mean wind ``wind_mps`` (world frame, x east, y north, z up) plus a gust per
  vehicle; the plant's linear drag acts on the velocity relative to this air
  (:mod:`sitl_sim.dynamics.plant`). The NMPC does not know the wind: it compensates through its
  feedback, with the steady offset a proportional controller has.
- Gusts: a first-order Gauss-Markov process per vehicle and axis (the Dryden spectrum's
  low-order approximation), stationary with standard deviation ``gust_mps`` and correlation
  time ``GUST_TAU_S``: ``g[k+1] = a g[k] + gust_mps sqrt(1 - a^2) n[k]``, a = exp(-dt / tau).
  The same standard deviation on every axis (a simplification of Dryden's anisotropy).
- Position noise: the error of the REPORTED position (GPS / EKF output), a Gauss-Markov
  process too, with standard deviation ``gps_noise_m`` per axis and correlation time
  ``GPS_NOISE_TAU_S``. A real receiver's error wanders slowly (multipath, atmosphere), it
  does not jump independently at every 5 Hz sample; white noise would average out over a
  second of telemetry and make a ground station's separation checks look better than they
  are. The controller flies the true state; only what the vehicle reports is noisy.

Reproducible: each vehicle has its own random streams, seeded from ``(seed, sysid, stream)``,
so the same seed gives every vehicle the same gusts and noise whatever the worker split or
the other vehicles. Everything is zero (and no random number is drawn) when off.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from sitl_sim.dynamics.plant import FloatArray
from sitl_sim.errors import ConfigError

GUST_TAU_S = 2.0
"""Correlation time of the gusts, s (Dryden: length scale over airspeed at low altitude)."""
GPS_NOISE_TAU_S = 3.0
"""Correlation time of the reported-position error, s (a few seconds, as a GNSS fix wanders)."""
MAX_WIND_MPS = 30.0
"""Largest accepted mean wind component, m/s."""
MAX_GUST_MPS = 10.0
"""Largest accepted gust standard deviation, m/s."""
MAX_GPS_NOISE_M = 50.0
"""Largest accepted position-noise standard deviation, m."""
BLOCK_TICKS = 256
"""Normal draws taken at once per random stream (periods)."""
_GUST_STREAM = 1
_GPS_STREAM = 2


@dataclass(frozen=True)
class DisturbanceConfig:
    """What disturbs the simulated vehicles (all off by default); picklable."""

    wind_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """Mean wind, world frame (x east, y north, z up), m/s."""
    gust_mps: float = 0.0
    """Standard deviation of the gusts per axis, m/s."""
    gps_noise_m: float = 0.0
    """Standard deviation of the reported-position error per axis, m."""
    seed: int = 0
    """Seed of the gusts and the noise."""

    def __post_init__(self) -> None:
        if len(self.wind_mps) != 3 or not all(
            math.isfinite(c) and abs(c) <= MAX_WIND_MPS for c in self.wind_mps
        ):
            raise ConfigError(f"wind must be three components within +-{MAX_WIND_MPS:g} m/s")
        if not (math.isfinite(self.gust_mps) and 0.0 <= self.gust_mps <= MAX_GUST_MPS):
            raise ConfigError(f"gust must be in 0..{MAX_GUST_MPS:g} m/s, got {self.gust_mps:g}")
        if not (math.isfinite(self.gps_noise_m) and 0.0 <= self.gps_noise_m <= MAX_GPS_NOISE_M):
            raise ConfigError(
                f"GPS noise must be in 0..{MAX_GPS_NOISE_M:g} m, got {self.gps_noise_m:g}"
            )

    @property
    def active(self) -> bool:
        """True when anything is on."""
        return any(self.wind_mps) or self.gust_mps > 0.0 or self.gps_noise_m > 0.0


class GaussMarkov:
    """First-order Gauss-Markov processes, 3 axes per vehicle, one random stream each.

    The normal draws of each stream are taken ``BLOCK_TICKS`` periods at a time (the same
    numbers, in the same order, as one draw per period) so a step is one vectorised update.
    """

    def __init__(
        self, sigma: float, tau_s: float, dt_s: float, seed: int, sysids: Sequence[int], stream: int
    ) -> None:
        self.sigma = float(sigma)
        self.decay = math.exp(-dt_s / tau_s)
        self._drive = self.sigma * math.sqrt(1.0 - self.decay * self.decay)
        self.value = np.zeros((len(sysids), 3))
        self._rngs = [np.random.default_rng([seed, sid, stream]) for sid in sysids]
        self._block = np.zeros((len(sysids), 0, 3))
        self._next = 0
        if self.sigma > 0.0:  # start stationary: the first sample already has the right spread
            for i, rng in enumerate(self._rngs):
                self.value[i] = self.sigma * rng.standard_normal(3)

    def step(self) -> FloatArray:
        """Advance one period; the new values (n, 3)."""
        if self.sigma > 0.0:
            if self._next >= self._block.shape[1]:
                self._block = np.stack([r.standard_normal((BLOCK_TICKS, 3)) for r in self._rngs])
                self._next = 0
            self.value *= self.decay
            self.value += self._drive * self._block[:, self._next]
            self._next += 1
        return self.value


class Disturbances:
    """The disturbances of n vehicles (system ids ``sysids``), stepped every ``dt_s``."""

    def __init__(self, config: DisturbanceConfig, sysids: Sequence[int], dt_s: float) -> None:
        self.config = config
        n = len(sysids)
        self._mean = np.broadcast_to(np.asarray(config.wind_mps, dtype=np.float64), (n, 3))
        self._gusts = GaussMarkov(
            config.gust_mps, GUST_TAU_S, dt_s, config.seed, sysids, _GUST_STREAM
        )
        self._noise = GaussMarkov(
            config.gps_noise_m, GPS_NOISE_TAU_S, dt_s, config.seed, sysids, _GPS_STREAM
        )
        self.wind_mps: FloatArray = self._mean + self._gusts.value
        """Wind at each vehicle now (n, 3), m/s."""

    @property
    def has_wind(self) -> bool:
        """True when the plant must be given a wind."""
        return any(self.config.wind_mps) or self.config.gust_mps > 0.0

    @property
    def position_error_m(self) -> FloatArray:
        """Error of each vehicle's reported position now (n, 3), m."""
        return self._noise.value

    def step(self) -> None:
        """Advance gusts and noise by one period."""
        self.wind_mps = self._mean + self._gusts.step()
        self._noise.step()
