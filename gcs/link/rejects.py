"""Packets the link dropped: counted per vehicle and reason, reported at a limited rate.

The ground station drops a packet that is not correctly signed (with a key; the reasons of
:mod:`gcs.signing.check`) or that claims a known vehicle's system id from another address
than the one the vehicle was discovered at (``OTHER_ADDRESS``). A flood of them must neither
flood the operator nor hide: the first drop of a (vehicle, reason) is reported at once, the
ones after it as one line with their count per ``REPORT_PERIOD_S``; a spray over many system
ids gives at most ``MAX_LINES`` lines per period (the rest summed up in the last one).
"""

from __future__ import annotations

import threading
import time
from collections import Counter
from collections.abc import Callable

OTHER_ADDRESS = "other address"
"""The packet claims a known vehicle's system id but comes from another address."""
REPORT_PERIOD_S = 10.0
"""At most one warning per vehicle and reason per this many seconds."""
MAX_LINES = 5
"""At most this many warning lines per REPORT_PERIOD_S, whatever the number of vehicles."""

Warn = Callable[[str], None]


class RejectLog:
    """Counts dropped packets by (system id, reason) and reports them, rate-limited.

    Thread-safe; ``on_warning`` is called outside the lock, in the calling thread."""

    def __init__(
        self,
        on_warning: Warn | None = None,
        *,
        period_s: float = REPORT_PERIOD_S,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._warn = on_warning
        self._period_s = period_s
        self._clock = clock
        self._lock = threading.Lock()
        self._counts: Counter[tuple[int, str]] = Counter()
        self._unreported: Counter[tuple[int, str]] = Counter()
        self._sources: dict[tuple[int, str], str] = {}
        self._last_report: dict[tuple[int, str], float] = {}
        self._window_start = -float("inf")
        self._window_lines = 0

    def drop(self, sysid: int, reason: str, source: tuple[str, int]) -> None:
        """Count one dropped packet (and report it if its (vehicle, reason) is due)."""
        key = (sysid, reason)
        with self._lock:
            self._counts[key] += 1
            self._unreported[key] += 1
            self._sources[key] = f"{source[0]}:{source[1]}"
        self.flush()

    def flush(self) -> None:
        """Report every (vehicle, reason) with unreported drops whose period has passed,
        within the budget of ``MAX_LINES`` lines per period (the rest summed up)."""
        now = self._clock()
        lines: list[str] = []
        with self._lock:
            if now - self._window_start >= self._period_s:
                self._window_start, self._window_lines = now, 0
            due = [
                key
                for key in self._unreported
                if now - self._last_report.get(key, -float("inf")) >= self._period_s
            ]
            free = MAX_LINES - self._window_lines
            if not due or free <= 0:
                return
            shown = due if len(due) <= free else due[: free - 1]
            for sysid, reason in shown:
                key = (sysid, reason)
                lines.append(
                    f"link: dropped {self._unreported[key]} packet(s) claiming system id "
                    f"{sysid}: {reason} (last from {self._sources[key]}; "
                    f"{self._counts[key]} in total)"
                )
            rest = due[len(shown) :]
            if rest:
                packets = sum(self._unreported[key] for key in rest)
                lines.append(
                    f"link: also dropped {packets} packet(s) claiming {len(rest)} other "
                    "(system id, reason) pairs"
                )
            for key in due:
                self._last_report[key] = now
                del self._unreported[key]
            self._window_lines += len(lines)
        if self._warn is not None:
            for line in lines:
                self._warn(line)

    def counts(self, sysid: int | None = None) -> dict[str, int]:
        """Dropped packets so far by reason, of one system id or of all."""
        out: Counter[str] = Counter()
        with self._lock:
            for (sid, reason), n in self._counts.items():
                if sysid is None or sid == sysid:
                    out[reason] += n
        return dict(out)

    def by_vehicle(self) -> dict[int, dict[str, int]]:
        """Dropped packets so far: system id -> reason -> count."""
        out: dict[int, dict[str, int]] = {}
        with self._lock:
            for (sid, reason), n in sorted(self._counts.items()):
                out.setdefault(sid, {})[reason] = n
        return out
