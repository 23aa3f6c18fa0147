"""sitl-sim with a world it cannot build stops with exit 2 instead of heartbeating without one."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sitl_sim.process.ports import reserve_block

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

MISSION = """\
[world]
bounds_min_m = [0.0, 0.0, 0.0]
bounds_max_m = [8.0, 8.0, 4.0]
resolution_m = 0.4
map = "bad.bt"
[[agents]]
id = "A1"
start_m = [0.2, 0.2, 0.2]
[[goals]]
id = "T1"
position_m = [3.8, 3.8, 1.0]
"""


def test_unreadable_octomap_stops_the_simulator_with_exit_2(tmp_path: Path) -> None:
    (tmp_path / "bad.bt").write_bytes(b"# Octomap OcTree binary file\ngarbage\n")
    mission = tmp_path / "m.toml"
    mission.write_text(MISSION)
    block = reserve_block(1)  # free ports, locked against other fleets while this runs
    try:
        r = subprocess.run(
            [sys.executable, "-m", "sitl_sim", "--mission", str(mission),
             "--port-offset", str(block.offset)],
            capture_output=True,
            text=True,
            timeout=90,
        )  # fmt: skip
    finally:
        block.release()
    assert r.returncode == 2
    assert "world unavailable" in r.stderr and "bad.bt" in r.stderr
    assert "Traceback" not in r.stderr
