"""When a simulator stops by itself, and the parameters its vehicles start with.

``sitl-sim --resume-window-s S`` (default 10 minutes): a simulator that no ground station
heartbeats for S wall seconds stops and releases its ports (``gcs fly`` keeps its embedded
simulator running after it died, for ``--resume``: this bounds how long). ``--exit-with-parent``:
it stops when the process that started it is gone (the TUI's simulator). ``--param NAME=VALUE``:
every vehicle starts with that parameter value (``gcs fly`` gives NAV_DLL_ACT=3, land on
data-link loss). The workers report the newest GCS heartbeat their vehicles heard into a
shared array that the supervisor reads.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from collections.abc import Sequence
from typing import Any

from gcs.mission.spec import FlightSpec, SimSpec
from sitl_sim.autopilot.params import ParamStore, default_definitions
from sitl_sim.errors import ConfigError

DEFAULT_RESUME_WINDOW_S = 600.0
REPORT_EVERY_TICKS = 5
"""A worker reports its newest GCS heartbeat every this many control ticks."""


def add_arguments(p: argparse.ArgumentParser) -> None:
    """--param, --resume-window-s and --exit-with-parent."""
    p.add_argument(
        "--param", action="append", default=[], metavar="NAME=VALUE",
        help="start every vehicle with this parameter value (repeat), e.g. NAV_DLL_ACT=3",
    )  # fmt: skip
    p.add_argument(
        "--resume-window-s", type=float, default=DEFAULT_RESUME_WINDOW_S, metavar="S",
        help="stop after S wall seconds without any ground-station HEARTBEAT, releasing the "
        f"ports (default {DEFAULT_RESUME_WINDOW_S:g}; 0: never)",
    )  # fmt: skip
    p.add_argument(
        "--exit-with-parent", action="store_true",
        help="stop when the process that started the simulator exits",
    )  # fmt: skip


def parse_params(texts: Sequence[str], flight: FlightSpec) -> tuple[tuple[str, float], ...]:
    """``--param NAME=VALUE`` values, checked against the parameter table (ConfigError)."""
    store = ParamStore(default_definitions(1, flight))
    out = []
    for text in texts:
        name, sep, raw = text.partition("=")
        name = name.strip().upper()
        if not sep or name not in store.index_of:
            raise ConfigError(f"--param {text!r}: expected NAME=VALUE with a known parameter")
        try:
            value = float(raw)
        except ValueError:
            raise ConfigError(f"--param {text!r}: {raw!r} is not a number") from None
        problem = store.set(store.index_of[name], value)
        if problem is not None:
            raise ConfigError(f"--param {text!r}: {problem}")
        out.append((name, store.get(name)))
    return tuple(out)


def mission_params(sim: SimSpec | None) -> tuple[tuple[str, float], ...]:
    """Parameters a mission's ``[sim]`` table sets (``--param`` values come after them and
    win): ``avoidance = true`` is CA_ENABLE = 1."""
    return (("CA_ENABLE", 1.0),) if sim is not None and sim.avoidance else ()


def resume_window_s(value: float) -> float:
    """A valid --resume-window-s (ConfigError otherwise)."""
    if not (math.isfinite(value) and value >= 0):
        raise ConfigError(f"--resume-window-s must be a finite number >= 0, got {value}")
    return value


def apply_params(vehicles: Sequence[Any], params: Sequence[tuple[str, float]]) -> None:
    """Give every vehicle the start-up parameter values (already validated)."""
    for v in vehicles:
        for name, value in params:
            v.params.set(v.params.index_of[name], value)


def report_heard(vehicles: Sequence[Any], tick: int, heard: Any, worker_id: int) -> None:
    """A worker's share of the resume window: its vehicles' newest GCS heartbeat."""
    if heard is None or tick % REPORT_EVERY_TICKS:
        return
    newest = max((v.datalink.last_gcs_wall_s or 0.0 for v in vehicles), default=0.0)
    if newest > heard[worker_id]:
        heard[worker_id] = newest


class Lifetime:
    """The supervisor's side: decides when nobody is left to fly for."""

    def __init__(self, ctx: Any, n_workers: int, window_s: float, with_parent: bool) -> None:
        self.window_s = window_s
        self.with_parent = with_parent
        self.parent_pid = os.getppid()
        self.gcs_heard: Any = ctx.Array("d", [time.monotonic()] * n_workers)
        """Per worker: the newest ground-station HEARTBEAT (monotonic s; start time before)."""

    def reason_to_stop(self) -> str | None:
        """Why the simulator should stop by itself now (None: it goes on)."""
        if self.with_parent and os.getppid() != self.parent_pid:
            return f"the process that started it (pid {self.parent_pid}) is gone"
        if self.window_s > 0:
            silent_s = time.monotonic() - max(self.gcs_heard[:])
            if silent_s > self.window_s:
                return f"no ground-station heartbeat for {silent_s:.0f} s (resume window)"
        return None
