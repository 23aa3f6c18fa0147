"""Starts ``sitl-sim`` for a mission (the embedded default of ``gcs fly``) and stops it.

The simulator runs in its own session (process group), so Ctrl-C in the terminal reaches the
ground station only: it then lands the vehicles while the simulator still runs, and stops it
last. Its output is copied to ``sitl-sim.log`` and relayed line by line (the first start
may build the NMPC solver for about a minute, and says so).
"""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path
from types import TracebackType

from gcs.errors import GcsError
from gcs.mission import Mission

LineCallback = Callable[[str], None]


class SimLaunchError(GcsError):
    """The simulator could not be started or died."""


def sitl_sim_command() -> list[str]:
    """The ``sitl-sim`` console script next to this Python, else on PATH."""
    local = Path(sys.executable).parent / "sitl-sim"
    if local.is_file():
        return [str(local)]
    found = shutil.which("sitl-sim")
    if found:
        return [found]
    return [sys.executable, "-m", "sitl_sim.cli"]


def api_urls(n_vehicles: int, port_offset: int) -> list[str]:
    """Per-vehicle udpin URLs (PX4's API port 14540 + K + i) the ground station listens on."""
    return [f"udpin:127.0.0.1:{14540 + port_offset + i}" for i in range(n_vehicles)]


class SimProcess:
    """A running ``sitl-sim``; a context manager that always stops it."""

    def __init__(
        self,
        mission_path: Path,
        *,
        speed: float = 1.0,
        port_offset: int = 0,
        log_dir: Path | None = None,
        on_line: LineCallback | None = None,
        extra_args: list[str] | None = None,
    ) -> None:
        self.args = [
            *sitl_sim_command(),
            "--mission",
            str(mission_path),
            "--speed",
            f"{speed:g}",
            "--port-offset",
            str(port_offset),
        ]
        if log_dir is not None:
            self.args += ["--log-dir", str(log_dir)]
        self.args += extra_args or []
        self.urls: list[str] = []
        """The API-port URLs of the vehicles (set by start_simulator)."""
        self._on_line = on_line
        self._log_path = (log_dir / "sitl-sim.log") if log_dir is not None else None
        self._proc: subprocess.Popen[str] | None = None
        self._reader: threading.Thread | None = None
        self.lines: list[str] = []

    def start(self) -> SimProcess:
        """Start the process and the thread relaying its output."""
        try:
            self._proc = subprocess.Popen(
                self.args,
                stdout=subprocess.PIPE,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                text=True,
                bufsize=1,
                start_new_session=True,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        except OSError as exc:
            raise SimLaunchError(f"cannot start sitl-sim ({self.args[0]}): {exc}") from None
        self._reader = threading.Thread(target=self._relay, daemon=True, name="sitl-sim-out")
        self._reader.start()
        return self

    def _relay(self) -> None:
        assert self._proc is not None and self._proc.stdout is not None
        log = self._log_path.open("a", encoding="utf-8") if self._log_path else None
        try:
            for raw in self._proc.stdout:
                line = raw.rstrip("\n")
                self.lines.append(line)
                if log is not None:
                    log.write(line + "\n")
                    log.flush()
                if self._on_line is not None:
                    self._on_line(line)
        finally:
            if log is not None:
                log.close()

    def check_alive(self) -> None:
        """Raise SimLaunchError (with its last output) if the simulator has exited."""
        if self._proc is not None and self._proc.poll() is not None:
            if self._reader is not None:
                self._reader.join(timeout=1.0)
            tail = " | ".join(self.lines[-5:]) or "no output"
            raise SimLaunchError(f"sitl-sim exited with code {self._proc.returncode}: {tail}")

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT to the simulator (it stops its workers), then SIGTERM, then SIGKILL of its
        process group; returns the exit code."""
        proc = self._proc
        if proc is None:
            return None
        for sig, wait_s in ((signal.SIGINT, timeout_s), (signal.SIGTERM, 3.0)):
            if proc.poll() is not None:
                break
            proc.send_signal(sig)
            try:
                proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        if proc.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5.0)
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        return proc.returncode

    def __enter__(self) -> SimProcess:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()


def start_simulator(
    mission: Mission,
    *,
    speed: float = 1.0,
    port_offset: int = 0,
    log_dir: Path | None = None,
    on_line: LineCallback | None = None,
) -> SimProcess:
    """Start sitl-sim for every agent of a mission; ``.urls`` are the links to listen on."""
    sim = SimProcess(
        mission.path, speed=speed, port_offset=port_offset, log_dir=log_dir, on_line=on_line
    )
    sim.urls = api_urls(len(mission.agents), port_offset)
    return sim.start()
