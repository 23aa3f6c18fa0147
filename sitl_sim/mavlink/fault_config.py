"""The fault settings of a simulator run: sitl-sim's fault flags, validated, and their
installation on each vehicle (impaired link, scheduled failures, SYS_FAILURE_EN, signing).

See ``sitl_sim.mavlink.impairment`` (link loss, duplicates, delays), ``sitl_sim.mavlink.failures``
(MAV_CMD_INJECT_FAILURE) and ``sitl_sim.mavlink.signing`` (MAVLink 2 signing).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from gcs.signing.key import SigningKey, load_signing_key
from sitl_sim.errors import ConfigError
from sitl_sim.mavlink.failures import ScheduledFailure, parse_scheduled
from sitl_sim.mavlink.impairment import ImpairedLink, LinkImpairment, parse_delay_ms
from sitl_sim.mavlink.signing import SigningGuard

if TYPE_CHECKING:
    from sitl_sim.mavlink.vehicle import Vehicle


@dataclass(frozen=True)
class FaultConfig:
    """Link impairment, scheduled failures and signing of a whole simulator (picklable)."""

    impairment: LinkImpairment = field(default_factory=LinkImpairment)
    seed: int = 0
    scheduled: tuple[ScheduledFailure, ...] = ()
    allow_injection: bool = False
    signing_key: SigningKey | None = None
    """Never printed: SigningKey's repr leaves the secret out."""


def install(v: Vehicle, config: FaultConfig) -> None:
    """Give a freshly made vehicle its impaired link, schedule, SYS_FAILURE_EN and signing."""
    v.endpoint.packet_filter = ImpairedLink(config.impairment, config.seed, v.sysid)
    v.faults.schedule(list(config.scheduled))
    if config.allow_injection:
        index = v.params.index_of["SYS_FAILURE_EN"]
        v.params.set(index, 1.0)
    if config.signing_key is not None:
        v.faults.signing = SigningGuard(v, config.signing_key)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """The fault flags of sitl-sim (``--seed`` is the simulator's own)."""
    g = p.add_argument_group("faults")
    g.add_argument(
        "--link-loss",
        type=float,
        default=0.0,
        metavar="P",
        help="drop each packet, both directions, with probability P in [0, 1)",
    )
    g.add_argument(
        "--link-dup",
        type=float,
        default=0.0,
        metavar="P",
        help="duplicate each delivered packet with probability P in [0, 1)",
    )
    g.add_argument(
        "--link-delay-ms",
        default="0:0",
        metavar="A:B",
        help="delay each packet copy by uniform A..B wall-clock ms (reorders)",
    )
    g.add_argument(
        "--inject-failure",
        action="append",
        default=[],
        metavar="T_S:SYSID:UNIT:TYPE",
        help="inject MAV_CMD_INJECT_FAILURE's UNIT/TYPE into SYSID at simulated "
        "time T_S (repeatable), e.g. 8.0:2:105:1 (link lost), 9:1:101:1 (motor)",
    )
    g.add_argument(
        "--allow-failure-injection",
        action="store_true",
        help="start with SYS_FAILURE_EN = 1 (MAV_CMD_INJECT_FAILURE accepted)",
    )
    g.add_argument("--signing-key-file", type=str, default=None, metavar="FILE",
                   help="MAVLink 2 signing: 32-byte key or passphrase file (MAVProxy's hash); "
                   "vehicles then accept only correctly signed messages")  # fmt: skip


def config_from_args(args: argparse.Namespace, sysids: list[int]) -> FaultConfig:
    """Validate the fault flags (ConfigError / SigningKeyError, both exit 2)."""
    lo, hi = parse_delay_ms(args.link_delay_ms)
    impairment = LinkImpairment(args.link_loss, args.link_dup, lo, hi)
    scheduled = tuple(parse_scheduled(text) for text in args.inject_failure)
    for f in scheduled:
        if f.sysid not in sysids:
            raise ConfigError(f"--inject-failure: no vehicle with system id {f.sysid}")
    key = load_signing_key(args.signing_key_file) if args.signing_key_file else None
    return FaultConfig(impairment, int(args.seed), scheduled, args.allow_failure_injection, key)
