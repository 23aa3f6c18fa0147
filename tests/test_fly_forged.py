"""A whole ``gcs fly`` on its embedded simulator while a second local socket floods the
ground station's ports with forgeries for both vehicles' system ids (issue 16: one forged
emergency HEARTBEAT marked a vehicle crashed, a forged GLOBAL_POSITION_INT made one "reach"
a goal and the report read the forged samples back): the flight succeeds, nobody crashed,
the report's tracks are the real ones and no forged STATUSTEXT reaches the event journal."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import threading
from pathlib import Path

import pytest
from fly_support import DATA, ROOT, read_state, tlog_messages, wait_for
from forge_support import FORGED_TEXT, MAV, encoder, forgeries

from gcs.mission.spec import load_mission
from sitl_sim.process.ports import BASE_API_PORT

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MISSION = DATA / "fly_2v2g.toml"
FLOOD_PERIOD_S = 0.05


def _flood(offset: int, stop: threading.Event, sent: list[int]) -> None:
    """Forgeries for system ids 1 and 2 to both API ports until ``stop``."""
    geo = load_mission(MISSION).world.geo_origin
    mavs = [encoder(1), encoder(2)]
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        while not stop.wait(FLOOD_PERIOD_S):
            for mav in mavs:
                for packet in forgeries(mav, geo):
                    for i in range(2):
                        sock.sendto(packet, ("127.0.0.1", BASE_API_PORT + offset + i))
                        sent[0] += 1


def test_gcs_fly_ignores_forgeries_from_another_socket(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "fly", str(MISSION), "--speed", "20",
         "--timeout", "90", "--out", str(out), "--json"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    stop, sent = threading.Event(), [0]
    try:
        wait_for(  # the vehicles were discovered: from now on their routes are pinned
            lambda: (
                read_state(out).get("stage") in ("upload", "go", "fly") or proc.poll() is not None
            ),
            120.0,
            "the vehicles to be connected",
        )
        offset = read_state(out)["options"]["port_offset"]
        flooder = threading.Thread(target=_flood, args=(offset, stop, sent), daemon=True)
        flooder.start()
        stdout, stderr = proc.communicate(timeout=180)
    finally:
        stop.set()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr[-3000:]
    assert sent[0] > 100
    report = json.loads(stdout)
    for v in report["vehicles"]:
        assert not v["crashed"] and not v["lost"] and v["goal_reached"] and v["landed"], v
        assert v["flown_length_m"] < 3.0 * v["planned_route_length_m"], v  # no 200 m jumps
    journal = (out / "events.jsonl").read_text()
    assert FORGED_TEXT not in journal
    kinds = {json.loads(line)["event"] for line in journal.splitlines()}
    assert not kinds & {"vehicle_crashed", "vehicle_lost", "reassigned"}, kinds
    alerts = [
        json.loads(line).get("message", "")
        for line in journal.splitlines()
        if json.loads(line)["event"] == "warning"
    ]
    assert any(a.startswith("link: ") and "other address" in a for a in alerts), alerts
    for tlog in out.glob("*.tlog"):
        msgs = tlog_messages(tlog)
        assert not [m for m in msgs if m.get_type() == "STATUSTEXT" and m.text == FORGED_TEXT]
        assert not [
            m
            for m in msgs
            if m.get_type() == "HEARTBEAT" and m.system_status == MAV.MAV_STATE_EMERGENCY
        ]
