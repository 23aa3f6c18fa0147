"""Helpers of the gcs fly tests: run the real CLI, read a run folder, a free UDP port."""

from __future__ import annotations

import fcntl
import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

from sitl_sim.process.ports import lock_dir, reserve_block
from sitl_sim.process.procgroup import group_pids, stop_process_group

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
PAPER = ROOT / "missions" / "paper_4uav.toml"


@contextmanager
def free_udp_port() -> Iterator[int]:
    """A UDP port nothing uses (the API port of a free, locked one-vehicle block), e.g. for
    a MAVSDK listener; the block is released after the ``with``."""
    block = reserve_block(1)
    try:
        yield block.api_port(0)
    finally:
        block.release()


def block_locked(offset: int) -> bool:
    """True if some process holds the lock of the port block at ``offset`` (checked by
    taking it and letting it go at once)."""
    fd = os.open(lock_dir() / f"{offset}.lock", os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    finally:
        os.close(fd)
    return False


def port_offset_of(output: str) -> int:
    """The port offset gcs fly printed ("... port offset K")."""
    (line,) = [x for x in output.splitlines() if "starting sitl-sim for" in x]
    return int(line.rsplit("port offset", 1)[1].split()[0])


def gcs(*args: str, timeout_s: float = 240.0) -> subprocess.CompletedProcess[str]:
    """Run the ``gcs`` command line in a child process."""
    return subprocess.run(
        [sys.executable, "-m", "gcs", *args],
        capture_output=True,
        text=True,
        timeout=timeout_s,
        cwd=ROOT,
    )


def tlog_messages(path: Path) -> list[Any]:
    """Every message of a .tlog (gcs.link.tlog.iter_tlog, checked against pymavlink's
    mavlogfile in test_tlog_read), with pymavlink's ``_timestamp`` set. A tlog read while it
    is being written ends in a partial record: the read stops before it."""
    from gcs.link.tlog import iter_tlog

    out = []
    for t_unix_s, msg in iter_tlog(path, None):
        msg._timestamp = t_unix_s
        out.append(msg)
    return out


def load_run(run_dir: Path) -> dict[str, Any]:
    """report.json, plan.json and the events journal of a run folder."""
    events = [json.loads(line) for line in (run_dir / "events.jsonl").read_text().splitlines()]
    return {
        "report": json.loads((run_dir / "report.json").read_text()),
        "plan": json.loads((run_dir / "plan.json").read_text()),
        "events": events,
    }


def assert_no_traceback(proc: subprocess.CompletedProcess[str]) -> None:
    """Bad input and failures print one line, never a traceback."""
    assert "Traceback" not in proc.stderr and "Traceback" not in proc.stdout, proc.stderr


def wait_for(cond: Any, timeout_s: float, what: str = "a condition") -> None:
    """Poll cond() every 0.1 s; AssertionError naming what after timeout_s."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


@contextmanager
def reaped(sim_pid: int) -> Iterator[None]:
    """On the way out, stop the simulator process group ``sim_pid`` if any of it still runs
    (a resume that failed, or a test that failed, would leave it behind)."""
    try:
        yield
    finally:
        if group_pids(sim_pid):
            stop_process_group(sim_pid)


def read_state(run_dir: Path) -> dict[str, Any]:
    """A run folder's state.json ({} while it is missing or half written)."""
    try:
        state: dict[str, Any] = json.loads((run_dir / "state.json").read_text())
        return state
    except (OSError, ValueError):
        return {}


RELAY_PORT_SHIFT = 50
"""A relay hands a vehicle's packets to the ground station 50 ports above the vehicle's API
port: inside the fleet's locked block and used by nothing else for fleets of up to 10
vehicles (from 11 on, API port + 50 is a vehicle's listening port)."""


def relay_fleet(
    stack: ExitStack, fleet: Any, relay_cls: type[Any] | None = None
) -> tuple[list[Any], list[str]]:
    """One relay per vehicle of a started ``sitl_sim.Fleet`` (lossless ``LossyRelay`` unless
    another class is given), closed by ``stack``; returns the relays and the udpin URLs the
    ground station listens on."""
    from lossy_relay import LossyRelay

    assert len(fleet.vehicles) <= 10, "API port + RELAY_PORT_SHIFT would be a listening port"
    cls = relay_cls or LossyRelay
    relays = [
        stack.enter_context(cls(v.api_port, v.listen_port, v.api_port + RELAY_PORT_SHIFT,
                                loss=0.0, seed=i))
        for i, v in enumerate(fleet.vehicles)
    ]  # fmt: skip
    urls = [f"udpin:127.0.0.1:{v.api_port + RELAY_PORT_SHIFT}" for v in fleet.vehicles]
    return relays, urls


def fly_and_act(
    tmp_path: Path,
    args: list[str],
    when: Any,
    act: Any,
    what: str,
    *,
    timeout_s: float = 200.0,
) -> subprocess.CompletedProcess[str]:
    """Run ``python -m gcs`` with ``args`` in a child process (stdout and stderr to files in
    ``tmp_path``); as soon as ``when()`` holds, ``act()`` once (AssertionError naming ``what``
    if the flight ends first); the finished process, checked for a traceback."""
    cmd = [sys.executable, "-m", "gcs", *args]
    out_path, err_path = tmp_path / "stdout.txt", tmp_path / "stderr.txt"
    with out_path.open("w") as out_f, err_path.open("w") as err_f:
        proc = subprocess.Popen(cmd, cwd=ROOT, text=True, stdout=out_f, stderr=err_f)
        try:
            deadline = time.monotonic() + timeout_s
            while time.monotonic() < deadline and proc.poll() is None:
                if when():
                    act()
                    break
                time.sleep(0.02)
            else:
                raise AssertionError(f"{what} never happened (or gcs fly ended first)")
            proc.wait(timeout=timeout_s + 100.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    done = subprocess.CompletedProcess(cmd, proc.returncode, out_path.read_text(),
                                       err_path.read_text())  # fmt: skip
    assert_no_traceback(done)
    return done
