"""The data-link-loss failsafe in-process (PX4's NAV_DLL_ACT / COM_DL_LOSS_T), the start-up
parameters and the port-lock ownership check; the real-process tests are in
test_fly_kept_sim.py."""

from __future__ import annotations

import contextlib
import fcntl
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from gcs.frames import GeoOrigin
from gcs.mission.spec import DEFAULT_ORIGIN_LLA, FlightSpec
from sitl_sim.autopilot.commander import LANDED_IN_AIR, Autopilot
from sitl_sim.autopilot.datalink_loss import MAV_TYPE_GCS, DatalinkLoss
from sitl_sim.autopilot.modes import FlightMode
from sitl_sim.autopilot.params import ParamStore, default_definitions
from sitl_sim.dynamics.ground import GroundModel
from sitl_sim.errors import ConfigError
from sitl_sim.process.lifetime import parse_params
from sitl_sim.process.ports import holds_lock

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MAV_TYPE_QUADROTOR = 2


def _in_flight(action: int | None) -> tuple[Autopilot, DatalinkLoss]:
    """An armed autopilot in AUTO.MISSION, 1 m up, with NAV_DLL_ACT = ``action``."""
    store = ParamStore(default_definitions(1, FlightSpec()))
    if action is not None:
        store.set(store.index_of["NAV_DLL_ACT"], action)
    ap = Autopilot(store, GeoOrigin(*DEFAULT_ORIGIN_LLA), np.zeros(3), GroundModel(0.0, []))
    ap.armed, ap.landed_state, ap.mode = True, LANDED_IN_AIR, FlightMode.MISSION
    ap.control(0.0, 0.0, np.array([0.0, 0.0, 1.0, 0, 0, 0, 0, 0]), 20, 0.05)
    return ap, DatalinkLoss(ap, store)


def _texts(ap: Autopilot) -> list[str]:
    out = [e.text for e in ap.events if e.kind == "text"]
    ap.events.clear()
    return out


def test_px4_defaults_disabled_after_10_s() -> None:
    store = ParamStore(default_definitions(1, FlightSpec()))
    assert store.get("NAV_DLL_ACT") == 0 and store.get("COM_DL_LOSS_T") == 10.0
    ap, dl = _in_flight(None)
    dl.heard(MAV_TYPE_GCS, 100.0)
    dl.check(1.0, 110.0)
    assert not dl.lost
    dl.check(1.0, 110.1)
    assert dl.lost and ap.mode is FlightMode.MISSION and dl.actions == 0
    assert _texts(ap) == ["Connection to ground station lost"]


@pytest.mark.parametrize(
    ("action", "mode"), [(1, FlightMode.HOLD), (2, FlightMode.RTL), (3, FlightMode.LAND)]
)
def test_action_is_taken_once_and_the_link_comes_back(action: int, mode: FlightMode) -> None:
    ap, dl = _in_flight(action)
    dl.heard(MAV_TYPE_GCS, 0.0)
    dl.check(1.0, 10.5)
    assert dl.lost and ap.mode is mode and dl.actions == 1
    assert _texts(ap) == [f"Connection to ground station lost: failsafe {mode.label}"]
    dl.check(2.0, 30.0)  # still lost: nothing more
    assert dl.actions == 1 and _texts(ap) == []
    dl.heard(MAV_TYPE_GCS, 31.0)  # back in control: its commands count again
    assert not dl.lost and _texts(ap) == ["Data link regained"]
    assert ap.mode is mode  # stays in the failsafe mode until the operator says otherwise
    assert ap.set_mode(3.0, 31.0, FlightMode.HOLD) == 0 and ap.mode is FlightMode.HOLD


def test_only_a_ground_station_heartbeat_counts() -> None:
    ap, dl = _in_flight(3)
    dl.heard(MAV_TYPE_QUADROTOR, 0.0)  # another vehicle: no ground station ever heard
    dl.check(1.0, 1000.0)
    assert not dl.lost and ap.mode is FlightMode.MISSION
    dl.heard(MAV_TYPE_GCS, 1000.0)
    dl.heard(MAV_TYPE_QUADROTOR, 1009.0)
    dl.check(1.0, 1010.5)
    assert dl.lost and ap.mode is FlightMode.LAND


def test_no_action_on_the_ground() -> None:
    ap, dl = _in_flight(3)
    ap.armed = False
    dl.heard(MAV_TYPE_GCS, 0.0)
    dl.check(1.0, 11.0)
    assert dl.lost and dl.actions == 0 and ap.mode is FlightMode.MISSION


def test_start_up_parameters_are_checked() -> None:
    flight = FlightSpec()
    assert parse_params(["nav_dll_act=3", "COM_DL_LOSS_T=5"], flight) == (
        ("NAV_DLL_ACT", 3.0), ("COM_DL_LOSS_T", 5.0),
    )  # fmt: skip
    bad_ones = [
        ("NAV_DLL_ACT=5", "outside"), ("NOPE=1", "known parameter"),
        ("COM_DL_LOSS_T=x", "not a number"), ("MAV_SYS_ID=3", "read-only"),
    ]  # fmt: skip
    for bad, why in bad_ones:
        with pytest.raises(ConfigError, match=why):
            parse_params([bad], flight)


def _open_files(pid: int) -> set[str]:
    """The files process ``pid`` has open now (a descriptor closed while listing is skipped)."""
    names = set()
    for n in os.listdir(f"/proc/{pid}/fd"):
        with contextlib.suppress(FileNotFoundError):
            names.add(os.readlink(f"/proc/{pid}/fd/{n}"))
    return names


def test_lock_ownership_cannot_be_faked_by_opening_the_file(tmp_path: Path) -> None:
    path = tmp_path / "100.lock"
    fd = os.open(path, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    wait = "import os, sys, time; fd = os.open(sys.argv[1], os.O_RDWR); time.sleep(60)"
    owner = subprocess.Popen(["sleep", "60"], pass_fds=(fd,))
    decoy = subprocess.Popen([sys.executable, "-c", wait, str(path)])
    os.close(fd)
    try:
        deadline = time.monotonic() + 20.0
        while str(path) not in _open_files(decoy.pid):
            assert time.monotonic() < deadline, "the decoy never opened the lock file"
            time.sleep(0.02)
        assert holds_lock(owner.pid, path)
        assert not holds_lock(decoy.pid, path)
        assert not holds_lock(os.getpid(), path)
    finally:
        for p in (owner, decoy):
            p.kill()
            p.wait()
