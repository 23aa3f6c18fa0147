"""Helpers of the nothing-left-running tests: start a real ``gcs fly``, wait for its state,
and count the processes of a simulator's process group."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

from fly_support import ROOT, read_state

from sitl_sim.process.ports import holds_lock, lock_path, lock_steps
from sitl_sim.process.procgroup import group_pids


def start_fly(mission: Path, out: Path, *extra: str, sim_args: str = "") -> subprocess.Popen[str]:
    """``gcs fly MISSION --out OUT ...`` in a child process (``sim_args``: more sitl-sim
    arguments of its embedded simulator, through GCS_SITL_SIM_ARGS)."""
    env = {**os.environ, "GCS_SITL_SIM_ARGS": sim_args}
    return subprocess.Popen(
        [sys.executable, "-m", "gcs", "fly", str(mission), "--out", str(out), *extra],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip


def all_airborne(out: Path) -> bool:
    """state.json says every vehicle is in the air and none reached its goal yet."""
    runs = read_state(out).get("runs", {})
    return bool(runs) and all(r["airborne"] and not r["goal_reached"] for r in runs.values())


def sim_group(out: Path) -> tuple[int, list[int]]:
    """The embedded simulator's pid (state.json) and the live processes of its group."""
    pid = int(read_state(out)["sim"]["pid"])
    return pid, group_pids(pid)


def lock_holders(offset: int, n_vehicles: int, run_dir: Path | None = None) -> set[int]:
    """The processes that hold a lock of the port block at ``offset`` themselves; with
    ``run_dir`` only those whose command line names that run folder (a freed block may be
    taken again at once by a test running next to this one)."""
    holders = set()
    for proc in Path("/proc").glob("[0-9]*"):
        pid = int(proc.name)
        if not any(holds_lock(pid, lock_path(step)) for step in lock_steps(offset, n_vehicles)):
            continue
        try:
            cmdline = (proc / "cmdline").read_bytes().decode(errors="replace")
        except OSError:
            continue
        if run_dir is None or str(run_dir) in cmdline:
            holders.add(pid)
    return holders


def vehicle_log(out: Path, sysid: int) -> list[dict[str, Any]]:
    """The embedded simulator's run log of one vehicle (run/sim/vehicle-N.log)."""
    path = out / "sim" / f"vehicle-{sysid}.log"
    if not path.exists():
        return []
    lines = []
    for text in path.read_text().splitlines():
        try:
            lines.append(json.loads(text))
        except ValueError:  # the line being written
            continue
    return lines


def stop(proc: subprocess.Popen[str]) -> None:
    """Kill a child left running by a failed test."""
    if proc.poll() is None:
        proc.kill()
        proc.communicate()
