"""A UDP relay between one sitl-sim vehicle and the ground station that drops, duplicates and
delays (hence reorders) packets in both directions (seeded), to test the link layer's
retries on a lossy radio. ``loss`` may be changed while it runs (1.0: the link goes silent)."""

from __future__ import annotations

import heapq
import random
import select
import socket
import threading
import time
from types import TracebackType


class LossyRelay:
    """vehicle (sends to ``vehicle_out_port``) <-> relay <-> ground station on ``gcs_port``."""

    def __init__(
        self,
        vehicle_out_port: int,
        vehicle_in_port: int,
        gcs_port: int,
        *,
        loss: float,
        dup: float = 0.0,
        delay_ms: tuple[float, float] = (0.0, 0.0),
        seed: int = 1,
    ) -> None:
        self._rng = random.Random(seed)
        self.loss, self.dup = loss, dup
        self.delay_s = (delay_ms[0] / 1000.0, delay_ms[1] / 1000.0)
        self._due: list[tuple[float, int, socket.socket, bytes, tuple[str, int]]] = []
        self._n = 0
        self._vehicle_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._vehicle_side.bind(("127.0.0.1", vehicle_out_port))
        self._gcs_side = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._gcs_side.bind(("127.0.0.1", 0))
        self._vehicle_addr = ("127.0.0.1", vehicle_in_port)
        self._gcs_addr = ("127.0.0.1", gcs_port)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self.dropped = 0
        self.forwarded = 0

    def _forward(self, sock: socket.socket, data: bytes, addr: tuple[str, int]) -> None:
        if self._rng.random() < self.loss:
            self.dropped += 1
            return
        copies = 2 if self._rng.random() < self.dup else 1
        for _ in range(copies):
            lo, hi = self.delay_s
            if hi <= 0.0:
                sock.sendto(data, addr)
            else:
                self._n += 1
                due = time.monotonic() + self._rng.uniform(lo, hi)
                heapq.heappush(self._due, (due, self._n, sock, data, addr))
            self.forwarded += 1

    def _flush_due(self) -> float:
        now = time.monotonic()
        while self._due and self._due[0][0] <= now:
            _t, _n, sock, data, addr = heapq.heappop(self._due)
            sock.sendto(data, addr)
        return min(0.1, max(0.0, self._due[0][0] - now)) if self._due else 0.1

    def _loop(self) -> None:
        socks = [self._vehicle_side, self._gcs_side]
        while not self._stop.is_set():
            ready, _, _ = select.select(socks, [], [], self._flush_due())
            for sock in ready:
                data, _addr = sock.recvfrom(65535)
                if sock is self._vehicle_side:
                    self._forward(self._gcs_side, data, self._gcs_addr)
                else:
                    self._forward(self._vehicle_side, data, self._vehicle_addr)

    def __enter__(self) -> LossyRelay:
        self._thread.start()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self._stop.set()
        self._thread.join()
        self._vehicle_side.close()
        self._gcs_side.close()
