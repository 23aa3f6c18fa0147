"""A routes flight whose ground station is killed (SIGKILL) mid-route is resumed with ``gcs fly
--resume``: the checkpoint holds every route's stops and the goals served so far; the new
process adopts the simulator, checks the missions on board, counts the goals passed while
nobody watched, and flies on until every goal is served. The goals served before the kill
keep who served them and when."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from fly_support import DATA, assert_no_traceback, gcs, read_state, reaped, wait_for

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

ROUTES = DATA / "routes_3v9g.toml"


def _served(out: Path) -> dict[str, dict[str, object]]:
    routes = read_state(out).get("routes")
    return dict(routes["served"]) if routes else {}


def test_a_routes_flight_killed_mid_route_is_resumed_and_every_goal_served(
    tmp_path: Path,
) -> None:
    out = tmp_path / "run"
    # speed 2: the kill comes after two goals and the resumed process still sees its first
    # stops passed unwatched and most goals served live (about 25 s; speed 1 took 47 s)
    args = [sys.executable, "-m", "gcs", "fly", str(ROUTES), "--speed", "2", "--out", str(out)]
    first = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_for(lambda: len(_served(out)) >= 2, 150.0, "two goals served")
    finally:
        first.send_signal(signal.SIGKILL)
        first.wait()
    state = read_state(out)
    before = state["routes"]["served"]
    assert 2 <= len(before) < 9, before
    sim_pid = state["sim"]["pid"]
    with reaped(sim_pid):
        proc = gcs("fly", "--resume", str(out), "--json", timeout_s=240.0)
    assert_no_traceback(proc)
    assert proc.returncode == 0, proc.stderr[-3000:]
    report = json.loads(proc.stdout)
    goals = report["goals"]
    assert all(g["served_by"] is not None for g in goals.values()), goals
    for g, rec in before.items():  # what was served before the kill is kept as it was
        assert goals[g]["served_by"] == rec["agent"]
        assert goals[g]["t_served_s"] == pytest.approx(rec["t_served_s"])
    assert "matches the run" in proc.stderr
    assert all(v["landed"] for v in report["vehicles"]), report["vehicles"]
    assert read_state(out)["stage"] == "ended"
    # a routes checkpoint without its routes (an older gcs wrote it) is refused in one line
    old = {**read_state(out), "stage": "fly"}
    del old["routes"]
    (out / "state.json").write_text(json.dumps(old))
    refused = gcs("fly", "--resume", str(out))
    assert_no_traceback(refused)
    assert refused.returncode == 2 and "missing key 'routes'" in refused.stderr, refused.stderr
