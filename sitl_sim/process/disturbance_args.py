"""sitl-sim's disturbance flags (``--wind-mps VX,VY,VZ``, ``--gust-mps SIGMA``,
``--gps-noise-m SIGMA``), merged with a mission's ``[sim]`` table: a flag given overrides
the file, the file overrides the defaults (all off). ``--seed`` (the simulator's own flag)
overrides ``[sim] seed`` the same way; it seeds the link impairment too."""

from __future__ import annotations

import argparse
import math

from gcs.mission.spec import SimSpec
from sitl_sim.dynamics.disturbance import DisturbanceConfig
from sitl_sim.errors import ConfigError


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The disturbance flags (defaults None: not given)."""
    p.add_argument(
        "--wind-mps",
        default=None,
        metavar="VX,VY,VZ",
        help="mean wind, world frame (x east, y north, z up), m/s (default 0,0,0)",
    )
    p.add_argument(
        "--gust-mps",
        type=float,
        default=None,
        metavar="SIGMA",
        help="standard deviation of the gusts per axis, m/s (default 0: none)",
    )
    p.add_argument(
        "--gps-noise-m",
        type=float,
        default=None,
        metavar="SIGMA",
        help="standard deviation of the noise on the reported position per axis, m (default 0)",
    )


def parse_wind(text: str) -> tuple[float, float, float]:
    """``VX,VY,VZ`` as three finite numbers (raises ConfigError)."""
    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ConfigError(f"--wind-mps {text!r}: expected VX,VY,VZ numbers") from None
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise ConfigError(f"--wind-mps {text!r}: expected three finite numbers VX,VY,VZ")
    return (values[0], values[1], values[2])


def resolve_seed(args: argparse.Namespace, sim: SimSpec | None) -> int:
    """``--seed`` if given, else the mission's ``[sim] seed``, else 0 (raises ConfigError)."""
    if args.seed is None:
        return sim.seed if sim is not None else 0
    if not 0 <= args.seed < 2**32:
        raise ConfigError(f"--seed must be in 0..2**32-1, got {args.seed}")
    return int(args.seed)


def config_from_args(args: argparse.Namespace, sim: SimSpec | None, seed: int) -> DisturbanceConfig:
    """The run's disturbances: flags over the mission's ``[sim]`` table (raises ConfigError,
    naming the flag or the table key that is out of range)."""
    base = sim if sim is not None else SimSpec()
    wind = parse_wind(args.wind_mps) if args.wind_mps is not None else base.wind_mps
    gust = args.gust_mps if args.gust_mps is not None else base.gust_mps
    noise = args.gps_noise_m if args.gps_noise_m is not None else base.gps_noise_m
    try:
        return DisturbanceConfig(tuple(wind), gust, noise, seed)  # type: ignore[arg-type]
    except ConfigError as exc:
        source = {
            "wind": "--wind-mps" if args.wind_mps is not None else "[sim] wind_mps",
            "gust": "--gust-mps" if args.gust_mps is not None else "[sim] gust_mps",
            "GPS noise": "--gps-noise-m" if args.gps_noise_m is not None else "[sim] gps_noise_m",
        }
        what = next(k for k in source if str(exc).startswith(k))
        raise ConfigError(f"{source[what]}: {exc}") from None
