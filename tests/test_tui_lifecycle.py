"""The TUI's simulator ends with the TUI: a real ``gcs tui`` on a pseudo-terminal, its
embedded sitl-sim found among its children; after SIGHUP (the terminal closed first, as when
its window is closed), SIGTERM or SIGKILL of the console, no process of the simulator's group
is left (issue 16, section 2)."""

from __future__ import annotations

import fcntl
import os
import pty
import signal
import struct
import subprocess
import sys
import termios
import threading
from pathlib import Path

import pytest
from fly_support import DATA, ROOT, wait_for

from sitl_sim.process.ports import reserve_block
from sitl_sim.process.procgroup import child_pids, group_pids, kill_group

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes


def _sim_of(pid: int) -> int | None:
    """The console's sitl-sim child (None before it started)."""
    for child in child_pids(pid):
        try:
            cmdline = Path(f"/proc/{child}/cmdline").read_bytes()
        except OSError:
            continue
        if b"sitl-sim" in cmdline or b"sitl_sim" in cmdline:
            return child
    return None


def _end(parent: subprocess.Popen[bytes], sim_pid: int | None) -> None:
    """Whatever a test leaves running: the parent killed, the simulator's group too."""
    if parent.poll() is None:
        parent.kill()
        parent.wait()
    if sim_pid is not None and group_pids(sim_pid):
        kill_group(sim_pid, signal.SIGKILL)


def _drain(fd: int, screen: bytearray) -> None:
    """Read the console's screen output until the terminal closes (it must not block)."""
    while True:
        try:
            data = os.read(fd, 65536)
        except OSError:
            return
        if not data:
            return
        screen += data


def _start_tui(tmp_path: Path, screen: bytearray) -> tuple[subprocess.Popen[bytes], int]:
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
    env = {**os.environ, "TERM": "xterm-256color", "HOME": str(tmp_path)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs", "tui", str(DATA / "fly_2v2g.toml")],
        stdin=slave, stdout=slave, stderr=slave, cwd=ROOT, env=env, start_new_session=True,
    )  # fmt: skip
    os.close(slave)
    threading.Thread(target=_drain, args=(master, screen), daemon=True).start()
    return proc, master


@pytest.mark.parametrize("how", ["SIGHUP", "SIGTERM", "SIGKILL"])
def test_the_simulator_ends_with_the_tui(tmp_path: Path, how: str) -> None:
    screen = bytearray()
    proc, master = _start_tui(tmp_path, screen)
    sim_pid = None
    try:
        wait_for(lambda: _sim_of(proc.pid) is not None, 60.0, "the TUI's sitl-sim")
        sim_pid = _sim_of(proc.pid)
        assert sim_pid is not None
        # connected: the simulator has written its start-up lines (a write to the console's
        # pipe after it died would end the simulator too: it stays quiet from here on)
        wait_for(lambda: b"2 vehicles" in screen, 120.0, "the vehicles connected")
        cmdline = Path(f"/proc/{sim_pid}/cmdline").read_bytes().split(b"\0")
        assert b"--exit-with-parent" in cmdline, cmdline  # also ends if the console is killed
        if how == "SIGHUP":  # the window closes: the terminal hangs up, then the signal
            os.close(master)
        proc.send_signal(getattr(signal, how))
        code = proc.wait(timeout=60)
        if how != "SIGKILL":  # handled: the console quits by itself, not killed by it
            assert code == 128 + getattr(signal, how), code
        wait_for(lambda: not group_pids(sim_pid), 30.0, "no simulator process left")
    finally:
        _end(proc, sim_pid)
        if how != "SIGHUP":
            os.close(master)


@pytest.mark.parametrize("flag", [True, False], ids=["exit-with-parent", "without"])
def test_sitl_sim_exit_with_parent_ends_when_its_parent_is_killed(
    tmp_path: Path, flag: bool
) -> None:
    """The last line of defence: a parent that starts sitl-sim (output to a file, not a pipe
    that would break) and is SIGKILLed; with --exit-with-parent the simulator notices and
    stops, without it it runs on (its resume window is 10 minutes)."""
    pid_file = tmp_path / "sim.pid"
    # a free block, kept locked until the simulator has bound its ports: sitl-sim run by hand
    # does not lock, so a released block could be taken by another test's gcs meanwhile
    block = reserve_block(1)
    args = [
        sys.executable,
        "-m",
        "sitl_sim",
        "--vehicles",
        "1",
        "--port-offset",
        str(block.offset),
    ]
    args += ["--exit-with-parent"] if flag else []
    parent = subprocess.Popen(
        [sys.executable, "-c",
         "import subprocess, sys, time\n"
         "log = open(sys.argv[1] + '.log', 'w')\n"
         "p = subprocess.Popen(sys.argv[2:], stdout=log, stderr=log, start_new_session=True)\n"
         "open(sys.argv[1], 'w').write(str(p.pid))\n"
         "time.sleep(120)\n",
         str(pid_file), *args],
        cwd=ROOT,
    )  # fmt: skip
    sim_pid = None
    try:
        wait_for(lambda: pid_file.exists() and pid_file.read_text(), 30.0, "the simulator")
        sim_pid = int(pid_file.read_text())
        log = Path(f"{pid_file}.log")
        wait_for(lambda: "ready" in log.read_text(), 60.0, "the simulator ready")
        block.release()  # its ports are bound: a probe of the block now finds them taken
        parent.kill()
        parent.wait()
        if flag:
            wait_for(lambda: not group_pids(sim_pid), 20.0, "the simulator gone")
            assert "is gone: stopping" in log.read_text()
        else:
            with pytest.raises(AssertionError):
                wait_for(lambda: not group_pids(sim_pid), 3.0, "the simulator gone")
    finally:
        block.release()
        _end(parent, sim_pid)
