"""A disk that fills during a flight (issue 16, section 3): ``gcs fly --out`` on a small tmpfs,
filled once every vehicle is in the air. The link keeps running, the flight holds and lands
the vehicles, and ``gcs fly`` exits 1 naming the disk (not 2, the bad-input code), without a
traceback, without partial .tmp files, and without leaving its simulator running.

Ground truth (``sitl_sim.process.truth``, over loopback UDP) says where the vehicles really are: the
run folder cannot be read for that, its disk is full.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from fly_support import DATA, ROOT, read_state, wait_for
from lifecycle_support import all_airborne

from gcs.mission.spec import load_mission
from sitl_sim.process.procgroup import pid_alive
from sitl_sim.process.truth import ENV_PORT, TruthListener

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

DISK_SIZE = "8m"


@contextlib.contextmanager
def small_disk(path: Path) -> Iterator[Path]:
    """A tmpfs of DISK_SIZE mounted at ``path`` (skips the test where mounting is refused)."""
    path.mkdir()
    mount = shutil.which("mount")
    if mount is None or not hasattr(os, "geteuid") or os.geteuid() != 0:
        pytest.skip("mounting a small tmpfs needs root (and mount): no disk to fill")
    done = subprocess.run(
        [mount, "-t", "tmpfs", "-o", f"size={DISK_SIZE}", "tmpfs", str(path)],
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs: {done.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def fill(disk: Path) -> None:
    """Write zeros to ``disk`` until it is full."""
    chunk = bytes(64 * 1024)
    with (disk / "filler").open("wb", buffering=0) as fh, contextlib.suppress(OSError):
        while True:
            fh.write(chunk)


def test_full_disk_mid_flight_holds_lands_and_exits_1(tmp_path: Path) -> None:
    with small_disk(tmp_path / "disk") as disk, contextlib.closing(TruthListener()) as truth:
        out = disk / "run"
        proc = subprocess.Popen(
            [sys.executable, "-m", "gcs", "fly", str(DATA / "fly_2v3g.toml"), "--speed", "1",
             "--out", str(out)],
            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, ENV_PORT: str(truth.port)},
        )  # fmt: skip
        try:
            wait_for(lambda: all_airborne(out), 150.0, "every vehicle in the air")
            sim_pid = int(read_state(out)["sim"]["pid"])
            fill(disk)
            stdout, stderr = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        states = [truth.latest(sysid) for sysid in (1, 2)]
        leftovers = sorted(p.name for p in out.rglob("*.tmp"))
    assert "Traceback" not in stderr and "Traceback" not in stdout, stderr
    assert proc.returncode == 1, (stdout[-2000:], stderr)
    assert "gcs: error: disk full: " in stderr, stderr
    assert "No space left on device" in stderr, stderr
    assert "not started" not in stdout + stderr
    mission = load_mission(DATA / "fly_2v3g.toml")
    radius_m = mission.flight.acceptance_radius_m
    for agent, state in zip(("A1", "A2"), states, strict=True):
        # held, then landed short of every goal: none flew on, none vanished mid-air
        assert state is not None and not state.in_air and not state.crashed, state
        gaps = [math.dist(state.position_world_m[:2], g.position_m[:2]) for g in mission.goals]
        assert min(gaps) > radius_m, (agent, state)
        assert f"{agent}: landed" in stdout  # the link kept running: the landing was seen
    assert "not every vehicle landed" not in stdout
    assert leftovers == []
    assert not pid_alive(sim_pid), "the simulator was left running"
