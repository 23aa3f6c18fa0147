"""The options of a :class:`sitl_sim.Fleet`, typed and frozen, and the one place they become
``sitl-sim``'s command line.

``FleetOptions`` holds what the Fleet's keyword arguments say (checked when it is made);
``argv`` renders them once; ``run_argv`` adds what each start chooses (the port offset and the
log folder). ``resolve`` reads that same command line with sitl-sim's own parser and
configuration, so the system ids, start positions, world origin and signing key the Fleet uses
are exactly those the simulator derives; the simulator's modules are imported only there, so
``import sitl_sim`` stays light.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

from sitl_sim.errors import ConfigError, SimError

Point = tuple[float, float, float]

INJECTION_FLAG = "--allow-failure-injection"
"""sitl-sim's switch for MAV_CMD_INJECT_FAILURE (PX4's SYS_FAILURE_EN = 1)."""
RESERVED_ARGS = ("--port-offset", "--gcs-port", "--log-dir")
"""sitl-sim options the Fleet sets itself."""


@dataclass(frozen=True)
class ResolvedFleet:
    """What sitl-sim will make of a Fleet's options."""

    vehicles: tuple[tuple[int, Point], ...]
    """(system id, world start position) of each vehicle, in order."""
    origin_lla: Point
    """The world origin (lat_deg, lon_deg, alt_amsl_m)."""
    signing_secret: bytes | None = field(default=None, repr=False)
    """The secret of ``--signing-key-file``: the Fleet signs its side-channel commands with
    it (never printed)."""


@dataclass(frozen=True)
class FleetOptions:
    """A Fleet's simulator options: exactly one of ``mission`` or ``vehicles``."""

    mission: Path | None = None
    vehicles: int | None = None
    start_m: tuple[Point, ...] = ()
    speed: float = 1.0
    seed: int | None = None
    allow_failure_injection: bool = True
    extra_args: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if (self.mission is None) == (self.vehicles is None):
            raise ConfigError("Fleet needs exactly one of mission= or vehicles=")
        for arg in self.extra_args:
            if arg.split("=")[0] in RESERVED_ARGS:
                raise ConfigError(f"extra_args: {arg} is set by the Fleet")

    @classmethod
    def of(
        cls,
        mission: str | Path | None,
        vehicles: int | None,
        start_m: Sequence[Sequence[float]] | None,
        speed: float,
        seed: int | None,
        allow_failure_injection: bool,
        extra_args: Sequence[str],
    ) -> FleetOptions:
        """The options of Fleet's keyword arguments (a mission path made absolute)."""
        starts = []
        for p in start_m or ():
            values = tuple(float(v) for v in p)
            if len(values) != 3:
                raise ConfigError(f"start_m: expected (x, y, z) points, got {tuple(p)!r}")
            starts.append((values[0], values[1], values[2]))
        return cls(
            mission=Path(mission).resolve() if mission is not None else None,
            vehicles=vehicles,
            start_m=tuple(starts),
            speed=float(speed),
            seed=seed,
            allow_failure_injection=allow_failure_injection,
            extra_args=tuple(str(a) for a in extra_args),
        )

    @cached_property
    def argv(self) -> tuple[str, ...]:
        """sitl-sim's command line for these options (without the per-start options)."""
        args = (
            ["--mission", str(self.mission)] if self.mission else ["--vehicles", str(self.vehicles)]
        )
        for p in self.start_m:  # one word: a start like "-5.0,0.0,0.0" is not an option
            args.append("--start-m=" + ",".join(repr(v) for v in p))
        args += ["--speed", repr(self.speed)]
        if self.seed is not None:
            args += ["--seed", str(self.seed)]
        if self.allow_failure_injection:
            args.append(INJECTION_FLAG)
        return (*args, *self.extra_args)

    def run_argv(self, port_offset: int, log_dir: Path) -> list[str]:
        """The command line of one start: ``argv`` with the port offset and log folder."""
        return [*self.argv, "--port-offset", str(port_offset), "--log-dir", str(log_dir)]

    def resolve(self) -> ResolvedFleet:
        """The vehicles, origin and signing key sitl-sim derives from ``argv`` (ConfigError
        when sitl-sim would refuse the options or the mission file)."""
        from gcs.errors import GcsError
        from sitl_sim.process.cli import build_parser, make_config

        try:
            with contextlib.redirect_stderr(io.StringIO()):
                ns = build_parser().parse_args(self.argv)
        except SystemExit:
            raise ConfigError(f"bad sitl-sim arguments: {' '.join(self.argv)}") from None
        try:
            config = make_config(ns)
        except SimError:
            raise
        except GcsError as exc:  # a bad mission or signing-key file
            raise ConfigError(str(exc)) from None
        key = config.faults.signing_key
        return ResolvedFleet(
            vehicles=tuple((s.sysid, s.start_m) for s in config.vehicles),
            origin_lla=config.origin_lla,
            signing_secret=key.secret if key is not None else None,
        )
