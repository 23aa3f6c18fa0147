"""The ``sitl-sim`` console script: simulated PX4-like vehicles on loopback UDP.

``sitl-sim --mission MISSION.toml`` starts one vehicle per agent at its start position (the
mission's world is used for crash checks); ``sitl-sim --vehicles N [--start-m X,Y,Z ...]``
starts N vehicles without a world (default starts: 2 m apart along x). Vehicle i (from 0)
has system id i + 1 (or the agent's sysid), listens on 127.0.0.1:14580 + K + i and sends
to 127.0.0.1:14540 + K + i and 127.0.0.1:14550 + K, K being ``--port-offset``. As with PX4
SITL, vehicle 10's API port is the ground-station port (14550 + K): with more than ten
vehicles, clients reach vehicles 10+ with ``udpout`` to their own port, or use ``--gcs-port``.
Bad arguments print one line and exit 2.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from gcs.arg_parser import OneLineArgumentParser
from gcs.errors import GcsError
from gcs.mission.spec import DEFAULT_ORIGIN_LLA, FlightSpec, load_mission
from sitl_sim.autopilot.params import DEFAULT_ENDURANCE_S
from sitl_sim.dynamics.clock import Rates
from sitl_sim.errors import ConfigError, SimError
from sitl_sim.mavlink import fault_config
from sitl_sim.mavlink.vehicle import VehicleSpec
from sitl_sim.process import disturbance_args, lifetime
from sitl_sim.process.runner import SimConfig, Supervisor, default_workers

HOST = "127.0.0.1"
BASE_LISTEN_PORT = 14580
BASE_API_PORT = 14540
GCS_PORT = 14550
MAX_VEHICLES = 200
DEFAULT_SPACING_M = 2.0


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of sitl-sim."""
    p = OneLineArgumentParser(
        prog="sitl-sim",
        description="PX4-like simulated UAVs that speak MAVLink on loopback UDP and fly the "
        "paper's NMPC onboard.",
    )
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--mission", type=Path, help="mission TOML: one vehicle per agent")
    src.add_argument("--vehicles", type=int, help="number of vehicles without a mission")
    p.add_argument(
        "--start-m",
        action="append",
        default=[],
        metavar="X,Y,Z",
        help="start position of the next vehicle, world metres (repeat per vehicle)",
    )
    p.add_argument("--speed", type=float, default=1.0, help="simulated time per wall second")
    p.add_argument(
        "--seed",
        type=int,
        default=None,
        help="random seed of link impairment, gusts and position noise (default: the "
        "mission's [sim] seed, else 0)",
    )
    p.add_argument("--port-offset", type=int, default=0, help="shift every UDP port by K")
    p.add_argument("--gcs-port", type=int, default=None, help="ground-station port (14550 + K)")
    p.add_argument("--log-dir", type=Path, default=None, help="per-vehicle run logs and tlogs")
    p.add_argument("--workers", type=int, default=None, help="worker processes (min(2, cores, N))")
    p.add_argument(
        "--nmpc-backend", choices=("open", "ipopt"), default="open", help="NMPC solver backend"
    )
    fault_config.add_arguments(p)
    disturbance_args.add_arguments(p)
    lifetime.add_arguments(p)
    return p


def _parse_start(text: str) -> tuple[float, float, float]:
    parts = text.split(",")
    try:
        values = [float(v) for v in parts]
    except ValueError:
        raise ConfigError(f"--start-m {text!r}: expected X,Y,Z numbers") from None
    if len(values) != 3 or not all(abs(v) < 1e6 for v in values):
        raise ConfigError(f"--start-m {text!r}: expected three finite numbers X,Y,Z")
    return (values[0], values[1], values[2])


def _check_ports(offset: int, n: int, gcs_port: int) -> None:
    """Every vehicle port in 1024..65535 (else --port-offset is wrong), the GCS port a port."""
    top = BASE_LISTEN_PORT + offset + n - 1
    if BASE_API_PORT + offset < 1024 or top > 65535:
        raise ConfigError(f"--port-offset {offset} puts ports outside 1024..65535")
    if not 1 <= gcs_port <= 65535:
        raise ConfigError(f"--gcs-port must be in 1..65535, got {gcs_port}")


def make_config(args: argparse.Namespace) -> SimConfig:
    """Validate the arguments into a SimConfig (raises SimError / GcsError)."""
    if not args.speed > 0 or args.speed > 1e6:
        raise ConfigError(f"--speed must be in (0, 1e6], got {args.speed}")
    origin = DEFAULT_ORIGIN_LLA
    flight = FlightSpec()
    floor = None
    mission_path = None
    sim = None
    sysids: list[int]
    if args.mission is not None:
        mission = load_mission(args.mission)
        if args.start_m:
            raise ConfigError("--start-m cannot be combined with --mission")
        starts = [a.start_m for a in mission.agents]
        endurances = [a.endurance_s for a in mission.agents]
        sysids = [a.sysid if a.sysid is not None else i + 1 for i, a in enumerate(mission.agents)]
        origin, flight, floor = (
            mission.world.origin_lla,
            mission.flight,
            mission.world.bounds_min_m[2],
        )
        mission_path = str(args.mission)
        sim = mission.sim
    else:
        n = args.vehicles
        if not 1 <= n <= MAX_VEHICLES:
            raise ConfigError(f"--vehicles must be in 1..{MAX_VEHICLES}, got {n}")
        starts = [_parse_start(s) for s in args.start_m]
        if starts and len(starts) != n:
            raise ConfigError(f"--start-m given {len(starts)} times for {n} vehicles")
        starts = starts or [(DEFAULT_SPACING_M * i, 0.0, 0.0) for i in range(n)]
        endurances = [math.inf] * n
        sysids = [i + 1 for i in range(n)]
    n = len(starts)
    offset = args.port_offset
    gcs_port = args.gcs_port if args.gcs_port is not None else GCS_PORT + offset
    _check_ports(offset, n, gcs_port)
    specs = tuple(
        VehicleSpec(
            index=i,
            sysid=sysids[i],
            start_m=starts[i],
            listen=(HOST, BASE_LISTEN_PORT + offset + i),
            destinations=((HOST, BASE_API_PORT + offset + i), (HOST, gcs_port)),
            log_dir=str(args.log_dir) if args.log_dir else None,
            endurance_s=endurances[i] if math.isfinite(endurances[i]) else DEFAULT_ENDURANCE_S,
        )
        for i in range(n)
    )
    if floor is None:
        floor = min(s[2] for s in starts)
    args.seed = disturbance_args.resolve_seed(args, sim)  # the fault flags read it too
    return SimConfig(
        vehicles=specs,
        origin_lla=origin,
        floor_z_m=floor,
        flight=flight,
        mission_path=mission_path,
        speed=args.speed,
        seed=args.seed,
        rates=Rates(),
        backend=args.nmpc_backend,
        log_dir=str(args.log_dir) if args.log_dir else None,
        faults=fault_config.config_from_args(args, sysids),
        disturbances=disturbance_args.config_from_args(args, sim, args.seed),
        params=lifetime.mission_params(sim) + lifetime.parse_params(args.param, flight),
        resume_window_s=lifetime.resume_window_s(args.resume_window_s),
        exit_with_parent=args.exit_with_parent,
    )


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point."""
    args = build_parser().parse_args(argv)
    try:
        config = make_config(args)
        workers = (
            args.workers if args.workers is not None else default_workers(len(config.vehicles))
        )
        if not 1 <= workers <= len(config.vehicles):
            raise ConfigError(f"--workers must be in 1..{len(config.vehicles)}, got {workers}")
        if args.log_dir is not None:
            args.log_dir.mkdir(parents=True, exist_ok=True)
    except (SimError, GcsError, OSError) as exc:
        print(f"sitl-sim: error: {exc}", file=sys.stderr)
        return 2
    return Supervisor(config, workers).run()


if __name__ == "__main__":
    sys.exit(main())
