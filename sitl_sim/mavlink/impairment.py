"""Link impairment: packet loss, duplication and delay (hence reordering), per vehicle.

``sitl-sim --link-loss P --link-dup P --link-delay-ms A:B --seed S`` gives every vehicle an
``ImpairedLink`` (the endpoint's ``PacketFilter`` hook) that impairs each datagram in both
directions, to and from the vehicle, independently:

- dropped with probability ``loss``;
- otherwise delivered once, or twice with probability ``dup``;
- each copy delayed by a uniform random ``A..B`` milliseconds of WALL time (a link is a
  physical thing: ``--speed`` does not shorten it). Copies with different delays overtake
  each other, so delays reorder packets. Delayed packets are released at the vehicle's next
  socket event or control tick (every 50 ms / speed), which is the delay's resolution.

Reproducible: each vehicle and direction has its own random stream, seeded from
``(seed, sysid, direction)``, so the n-th packet a vehicle sends meets the same fate in every
run with the same seed whatever the other vehicles do. The link-loss failure
(``sitl_sim.mavlink.failures``) mutes a link through ``muted``: nothing leaves the vehicle.
"""

from __future__ import annotations

import random
from collections.abc import Sequence
from dataclasses import dataclass

from sitl_sim.errors import ConfigError

MAX_DELAY_MS = 60_000.0
"""Largest accepted link delay, ms."""


@dataclass(frozen=True)
class LinkImpairment:
    """Loss and duplication probabilities and the delay range of every link."""

    loss: float = 0.0
    dup: float = 0.0
    delay_min_ms: float = 0.0
    delay_max_ms: float = 0.0

    def __post_init__(self) -> None:
        for flag, p in (("--link-loss", self.loss), ("--link-dup", self.dup)):
            if not 0.0 <= p < 1.0:
                raise ConfigError(f"{flag} must be a probability in [0, 1), got {p}")
        lo, hi = self.delay_min_ms, self.delay_max_ms
        if not 0.0 <= lo <= hi <= MAX_DELAY_MS:
            raise ConfigError(
                f"--link-delay-ms {lo:g}:{hi:g}: need 0 <= A <= B <= {MAX_DELAY_MS:g}"
            )

    @property
    def active(self) -> bool:
        """True when anything is impaired."""
        return self.loss > 0.0 or self.dup > 0.0 or self.delay_max_ms > 0.0


def parse_delay_ms(text: str) -> tuple[float, float]:
    """``A:B`` (or a single ``A``) in milliseconds; ConfigError when malformed."""
    parts = text.split(":")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ConfigError(f"--link-delay-ms {text!r}: expected A:B in milliseconds") from None
    if len(values) == 1:
        values = values * 2
    if len(values) != 2:
        raise ConfigError(f"--link-delay-ms {text!r}: expected A:B in milliseconds")
    return (values[0], values[1])


class ImpairedLink:
    """The ``PacketFilter`` of one vehicle: impairs both directions, can be muted."""

    def __init__(self, impairment: LinkImpairment, seed: int, sysid: int) -> None:
        self.impairment = impairment
        self.muted = False
        """While True nothing the vehicle sends leaves it (injected link loss)."""
        self._out = random.Random(f"sitl-link:{seed}:{sysid}:out")
        self._in = random.Random(f"sitl-link:{seed}:{sysid}:in")
        self.dropped = 0
        self.duplicated = 0

    def outgoing(self, data: bytes) -> Sequence[tuple[float, bytes]]:
        """What becomes of a datagram the vehicle sends."""
        if self.muted:
            return ()
        return self._impair(self._out, data)

    def incoming(self, data: bytes) -> Sequence[tuple[float, bytes]]:
        """What becomes of a datagram sent to the vehicle."""
        return self._impair(self._in, data)

    def _impair(self, rng: random.Random, data: bytes) -> Sequence[tuple[float, bytes]]:
        imp = self.impairment
        if not imp.active:
            return ((0.0, data),)
        if imp.loss > 0.0 and rng.random() < imp.loss:
            self.dropped += 1
            return ()
        copies = 1
        if imp.dup > 0.0 and rng.random() < imp.dup:
            copies = 2
            self.duplicated += 1
        return tuple((self._delay_s(rng), data) for _ in range(copies))

    def _delay_s(self, rng: random.Random) -> float:
        lo, hi = self.impairment.delay_min_ms, self.impairment.delay_max_ms
        if hi <= 0.0:
            return 0.0
        return rng.uniform(lo, hi) / 1000.0
