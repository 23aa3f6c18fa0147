"""sitl_sim.Fleet's options: typed and frozen, rendered to sitl-sim's command line once, read
back with sitl-sim's own parser (in-process, nothing starts); and a refused injection's
MAV_RESULT as a value (one real simulator)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

import sitl_sim
from sitl_sim.errors import ConfigError, SimError
from sitl_sim.process.cli import build_parser
from sitl_sim.testing.fleet_mavlink import FailureInjectionUnavailable, InjectionRefused, refusal
from sitl_sim.testing.fleet_options import FleetOptions

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "missions" / "paper_4uav.toml"


def test_options_render_sitl_sims_command_line_once() -> None:
    opts = FleetOptions.of(None, 2, [(-5, 0, 1.5), (5, 0, 0)], 10, 3, True, ["--workers", "1"])
    assert opts.argv is opts.argv  # rendered once
    ns = build_parser().parse_args(opts.run_argv(7, Path("/tmp/x")))
    assert (ns.vehicles, ns.speed, ns.seed, ns.workers) == (2, 10.0, 3, 1)
    assert ns.start_m == ["-5.0,0.0,1.5", "5.0,0.0,0.0"]  # a negative start is not an option
    assert ns.allow_failure_injection and ns.port_offset == 7 and ns.log_dir == Path("/tmp/x")
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.speed = 2.0  # type: ignore[misc]


def test_options_resolve_as_sitl_sim_derives_them(tmp_path: Path) -> None:
    opts = FleetOptions.of(None, 2, [(-5, 0, 0), (5, 0, 0)], 1, None, False, [])
    resolved = opts.resolve()
    assert resolved.vehicles == ((1, (-5.0, 0.0, 0.0)), (2, (5.0, 0.0, 0.0)))
    assert resolved.signing_secret is None
    fleet = sitl_sim.Fleet(mission=PAPER, speed=10)  # configured only: nothing starts
    assert [sysid for sysid, _ in fleet.options.resolve().vehicles] == [1, 2, 3, 4]
    assert fleet.options.mission == PAPER.resolve() and fleet.pid is None


def test_the_signing_secret_comes_from_sitl_sims_own_config(tmp_path: Path) -> None:
    key_file = tmp_path / "fleet.key"
    key_file.write_text("a passphrase\n")
    opts = FleetOptions.of(None, 1, None, 1, None, True, ["--signing-key-file", str(key_file)])
    resolved = opts.resolve()
    assert resolved.signing_secret is not None and len(resolved.signing_secret) == 32
    assert "passphrase" not in repr(resolved) and str(resolved.signing_secret) not in repr(resolved)


@pytest.mark.parametrize(
    ("kwargs", "why"),
    [
        ({}, "exactly one"),
        ({"vehicles": 1, "extra_args": ["--log-dir=/tmp"]}, "set by the Fleet"),
        ({"vehicles": 1, "start_m": [(1.0, 2.0)]}, "x, y, z"),
        ({"vehicles": 1, "extra_args": ["--no-such-flag"]}, "bad sitl-sim arguments"),
        ({"vehicles": 2, "start_m": [(0, 0, 0)]}, "--start-m given 1 times"),
    ],
)
def test_bad_options_are_config_errors(kwargs: dict[str, object], why: str) -> None:
    with pytest.raises(ConfigError, match=why):
        sitl_sim.Fleet(**kwargs)  # type: ignore[arg-type]


def test_a_refusal_carries_its_mav_result() -> None:
    denied = refusal(3, "motor", mavlink2.MAV_RESULT_DENIED)
    assert type(denied) is InjectionRefused and isinstance(denied, SimError)
    assert (denied.sysid, denied.failure, denied.result) == (3, "motor", 2)
    assert "SYS_FAILURE_EN = 0" in str(denied)
    unsupported = refusal(3, "gps", mavlink2.MAV_RESULT_UNSUPPORTED)
    assert isinstance(unsupported, FailureInjectionUnavailable)
    assert unsupported.result == mavlink2.MAV_RESULT_UNSUPPORTED


@pytest.mark.sitl  # starts a simulator
def test_inject_without_failure_injection_raises_denied_as_a_value() -> None:
    with sitl_sim.Fleet(vehicles=1, speed=10, allow_failure_injection=False) as fleet:
        with pytest.raises(InjectionRefused) as refused:
            fleet.inject(1, "motor")
        assert refused.value.result == mavlink2.MAV_RESULT_DENIED  # SYS_FAILURE_EN = 0
