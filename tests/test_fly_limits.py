"""The largest fleet ``gcs fly`` flies (issue 16, section 3): derived from sitl_sim's port
layout and MAVLink's system ids, checked when the mission is read, exit 2 naming the limit,
before any simulator, socket or thread is started."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from fly_support import ROOT, assert_no_traceback

from gcs.link.connection import GCS_SYSTEM_ID
from gcs.run.fly_limits import MAX_FLEET, max_fleet
from sitl_sim.process.ports import BASE_API_PORT, BASE_LISTEN_PORT

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


def fleet_mission(path: Path, n_agents: int) -> Path:
    """A mission of ``n_agents`` on a grid of pads in an empty world, and one goal."""
    side = int(n_agents**0.5) + 1
    lines = [
        'name = "large fleet"', "[world]", "bounds_min_m = [0.0, 0.0, -1.0]",
        f"bounds_max_m = [{side * 2.0 + 2}, {side * 2.0 + 2}, 4.0]", "resolution_m = 1.0",
    ]  # fmt: skip
    for i in range(n_agents):
        x, y = 1.0 + 2.0 * (i % side), 1.0 + 2.0 * (i // side)
        lines += ["[[agents]]", f'id = "A{i}"', f"start_m = [{x}, {y}, 0.0]"]
    lines += ["[[goals]]", 'id = "T1"', "position_m = [1.0, 1.0, 2.0]"]
    path.write_text("\n".join(lines) + "\n")
    return path


def fly(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcs", "fly", *args],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip


def test_the_limits_follow_the_port_layout_and_the_system_ids() -> None:
    most = max_fleet(embedded=True)
    api = lambda n: {BASE_API_PORT + i for i in range(n)}  # noqa: E731
    listen = lambda n: {BASE_LISTEN_PORT + i for i in range(n)}  # noqa: E731
    assert not api(most) & listen(most)  # the ground station's ports and the simulator's
    assert api(most + 1) & listen(most + 1)
    assert MAX_FLEET == max_fleet(embedded=False) == GCS_SYSTEM_ID - 1


def test_an_embedded_fleet_past_the_port_layout_is_refused_at_once(tmp_path: Path) -> None:
    n = max_fleet(embedded=True) + 1
    proc = fly(str(fleet_mission(tmp_path / "m.toml", n)), "--out", str(tmp_path / "run"))
    assert_no_traceback(proc)
    assert proc.returncode == 2, proc.stderr
    assert f"agents: {n} agents: the embedded simulator flies at most {n - 1}" in proc.stderr
    assert "--connect" in proc.stderr and "starting sitl-sim" not in proc.stdout
    assert not (tmp_path / "run").exists()


def test_ten_thousand_agents_are_refused_at_once(tmp_path: Path) -> None:
    mission = str(fleet_mission(tmp_path / "m.toml", 10_000))
    for extra in ([], ["--connect", "udpin:127.0.0.1:9"]):
        proc = fly(mission, "--out", str(tmp_path / "run"), *extra)
        assert_no_traceback(proc)
        assert proc.returncode == 2, proc.stderr
        assert "10000 agents:" in proc.stderr and "at most" in proc.stderr
    assert f"at most {MAX_FLEET} vehicles (MAVLink system ids" in proc.stderr
    assert not (tmp_path / "run").exists()
