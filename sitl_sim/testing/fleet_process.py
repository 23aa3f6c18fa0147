"""The ``sitl-sim`` process of a :class:`sitl_sim.Fleet`: start, stop, and nothing left behind.

The simulator runs in its own session (process group = its pid), so stopping can always
kill every process it started (workers, multiprocessing's resource tracker). It is started
through ``python -m sitl_sim.testing.fleet_process PARENT_PID DEATHSIG ARGS...``, which (when
started from the main thread) asks Linux to send it SIGTERM when the process that started it
dies (``PR_SET_PDEATHSIG``) and then runs ``sitl_sim.process.cli.main(ARGS)``: even a test process
killed with SIGKILL leaves no simulator.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import signal
import subprocess
import sys
import threading
from collections.abc import Mapping, Sequence
from pathlib import Path

from sitl_sim.process.procgroup import group_pids, kill_group, wait_until

__all__ = ["SimProcess"]

PR_SET_PDEATHSIG = 1
STOP_TIMEOUT_S = 10.0
"""How long the simulator may take to stop after SIGTERM before its group is killed, s."""
GROUP_EXIT_TIMEOUT_S = 3.0
"""How long the processes of the group may take to exit after the supervisor, s."""


class SimProcess:
    """A ``sitl-sim`` child in its own session (see the module docstring)."""

    def __init__(
        self,
        args: Sequence[str],
        log_path: Path,
        env: Mapping[str, str],
        pass_fds: Sequence[int] = (),
    ) -> None:
        # Linux sends PDEATHSIG when the THREAD that started the child ends: only a start
        # from the main thread asks for it (a worker thread may end long before the fleet)
        deathsig = int(threading.current_thread() is threading.main_thread())
        self.args = [
            sys.executable, "-m", "sitl_sim.testing.fleet_process", str(os.getpid()), str(deathsig),
            *args,
        ]  # fmt: skip
        self.log_path = log_path
        self._log = log_path.open("ab")
        try:
            self.proc = subprocess.Popen(
                self.args,
                stdin=subprocess.DEVNULL,
                stdout=self._log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
                pass_fds=tuple(pass_fds),
                env={**os.environ, **env, "PYTHONUNBUFFERED": "1"},
            )
        except OSError:
            self._log.close()
            raise
        self.pid = self.proc.pid
        self.seen_pids: set[int] = {self.pid}

    def alive(self) -> bool:
        """True while the supervisor runs."""
        return self.proc.poll() is None

    def note_group(self) -> None:
        """Remember the group's current processes (to check later that all of them ended)."""
        self.seen_pids.update(group_pids(self.pid))

    def output_tail(self, lines: int = 8) -> str:
        """The last lines the simulator printed."""
        with contextlib.suppress(OSError):
            text = self.log_path.read_text(encoding="utf-8", errors="replace")
            return " | ".join(text.strip().splitlines()[-lines:])
        return ""

    def stop(self, timeout_s: float = STOP_TIMEOUT_S) -> int | None:
        """SIGTERM (the simulator stops its workers and flushes its logs), then SIGKILL of
        the whole group; returns once no process of the group is left (idempotent)."""
        if self.proc.returncode is None:
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGTERM)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(timeout_s)
        # workers and the resource tracker exiting by themselves
        wait_until(lambda: not group_pids(self.pid), GROUP_EXIT_TIMEOUT_S)
        for _ in range(50):
            if self.proc.poll() is not None and not group_pids(self.pid):
                break
            kill_group(self.pid)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(0.1)
        if not self._log.closed:
            self._log.close()
        return self.proc.returncode


def _child_main(argv: list[str]) -> int:
    """``python -m sitl_sim.testing.fleet_process PARENT_PID DEATHSIG ARGS...``."""
    parent, deathsig = int(argv[0]), argv[1] == "1"
    if deathsig:
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent:  # the parent died before prctl
            return 1
    from sitl_sim.process.cli import main

    return main(argv[2:])


if __name__ == "__main__":
    sys.exit(_child_main(sys.argv[1:]))
