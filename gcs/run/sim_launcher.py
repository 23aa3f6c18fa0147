"""Starts ``sitl-sim`` for a mission (the embedded default of ``gcs fly``) and stops it.

The simulator runs in its own session (process group), so Ctrl-C in the terminal reaches the
ground station only: it then lands the vehicles while the simulator still runs, and stops it
last. With a log folder its output goes straight to ``sitl-sim.log`` (not through a pipe), so
the simulator outlives a ground station that is killed, and ``gcs fly --resume`` adopts it
again by pid (:class:`AdoptedSim`). The output is relayed line by line (the first start may
build the NMPC solver for about a minute, and says so).

Ports: a free, locked block of :mod:`sitl_sim.process.ports` (``reserve_ports``: PX4 SITL's layout
shifted by an offset K; K = 0, PX4 SITL's own, only when asked for). The block's lock file
descriptors are passed to the simulator, so the block stays locked for as long as the
simulator lives (also after the ground station died); the ground station's own copies are
closed once it has started.

Nothing is left running for ever. A simulator that outlives its ground station (the default
with a log folder: ``gcs fly``) is started with PX4's data-link-loss failsafe set to land
(``--param NAV_DLL_ACT=3``: PX4's default 0 would keep the vehicles flying their missions
with nobody watching; COM_DL_LOSS_T keeps PX4's 10 s) and stops after a resume window
without any ground-station heartbeat (``--resume-window-s``, 10 minutes), releasing its
ports. One that must not outlive it (the TUI's) gets ``--exit-with-parent``. The environment
variable ``GCS_SITL_SIM_ARGS`` appends arguments to every embedded simulator (tests shorten
the windows with it). :class:`AdoptedSim` takes over only a process that holds the run's
port-block lock itself (``/proc/PID/fdinfo``), which no other process can fake while the
simulator lives; it never signals one that does not.
"""

from __future__ import annotations

import os
import shlex
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from types import TracebackType

from gcs.errors import GcsError
from gcs.mission.spec import Mission, load_mission
from sitl_sim.process.ports import (
    BASE_API_PORT,
    BASE_LISTEN_PORT,
    PortBlock,
    PortsUnavailable,
    reserve_block,
    unheld_lock,
)
from sitl_sim.process.procgroup import pid_alive, stop_process_group

__all__ = [
    "AdoptedSim", "SimLaunchError", "SimProcess", "api_urls", "not_the_simulator", "pid_alive",
    "reserve_ports", "start_simulator",
]  # fmt: skip

LineCallback = Callable[[str], None]
MAX_VEHICLES = BASE_LISTEN_PORT - BASE_API_PORT
"""The most vehicles of one embedded simulator: the ground station listens on the API ports
14540 + K + i, which must stay below the simulator's listening ports 14580 + K + i."""
RESUME_WINDOW_S = 600.0
"""How long a simulator kept for ``gcs fly --resume`` waits for a ground station, s."""
KEEP_FOR_RESUME_ARGS = ["--param", "NAV_DLL_ACT=3", "--resume-window-s", f"{RESUME_WINDOW_S:g}"]
"""A simulator that outlives its ground station lands on data-link loss, stops in time."""
ENV_EXTRA_ARGS = "GCS_SITL_SIM_ARGS"
"""Environment variable: more sitl-sim arguments for every embedded simulator (shell words)."""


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
    return [sys.executable, "-m", "sitl_sim"]


def api_urls(n_vehicles: int, port_offset: int) -> list[str]:
    """Per-vehicle udpin URLs (PX4's API port 14540 + K + i) the ground station listens on."""
    return [f"udpin:127.0.0.1:{14540 + port_offset + i}" for i in range(n_vehicles)]


def reserve_ports(n_vehicles: int, port_offset: int | None = None) -> PortBlock:
    """A free, locked port block for the simulator: at ``port_offset`` if given (K = 0 is
    PX4 SITL's own block), else the first free one (never 0); SimLaunchError if taken."""
    try:
        return reserve_block(n_vehicles, offset=port_offset)
    except PortsUnavailable:
        if port_offset is None:
            raise SimLaunchError(f"no free UDP port block for {n_vehicles} vehicles") from None
        raise SimLaunchError(
            f"--port-offset {port_offset}: the simulator's UDP ports are in use or locked by "
            "another simulator; use another offset, or auto"
        ) from None


def env_extra_args() -> list[str]:
    """The sitl-sim arguments in GCS_SITL_SIM_ARGS (shell words; SimLaunchError if bad)."""
    try:
        return shlex.split(os.environ.get(ENV_EXTRA_ARGS, ""))
    except ValueError as exc:
        raise SimLaunchError(f"{ENV_EXTRA_ARGS}: {exc}") from None


class SimProcess:
    """A running ``sitl-sim``; a context manager that always stops it."""

    def __init__(
        self,
        mission_path: Path,
        *,
        speed: float = 1.0,
        port_offset: int | None = None,
        ports: PortBlock | None = None,
        log_dir: Path | None = None,
        on_line: LineCallback | None = None,
        extra_args: list[str] | None = None,
        outlive: bool | None = None,
    ) -> None:
        """``ports``: a reserved block (its locks go to the simulator); None reserves one at
        ``port_offset`` (None: a free one) for the mission's agents. ``outlive``: the
        simulator goes on after this process (for ``--resume``; None: when there is a log
        folder), else it exits with it."""
        if ports is None:
            ports = reserve_ports(len(load_mission(mission_path).agents), port_offset)
        self.ports = ports
        self.port_offset = ports.offset
        """The offset K of the simulator's ports."""
        self.args = [
            *sitl_sim_command(),
            "--mission",
            str(mission_path),
            "--speed",
            f"{speed:g}",
            "--port-offset",
            str(ports.offset),
        ]
        if log_dir is not None:
            self.args += ["--log-dir", str(log_dir)]
        keep = log_dir is not None if outlive is None else outlive
        self.args += KEEP_FOR_RESUME_ARGS if keep else ["--exit-with-parent"]
        self.args += env_extra_args()
        self.args += extra_args or []
        self.urls = api_urls(ports.n_vehicles, ports.offset)
        """The API-port URLs of the vehicles (the ground station listens there: udpin)."""
        self._on_line = on_line
        self._log_path = (log_dir / "sitl-sim.log") if log_dir is not None else None
        self._proc: subprocess.Popen[str] | None = None
        self._reader: threading.Thread | None = None
        self.lines: list[str] = []

    @property
    def pid(self) -> int | None:
        """Process id (None before start)."""
        return self._proc.pid if self._proc is not None else None

    def start(self) -> SimProcess:
        """Start the process and the thread relaying its output."""
        out: int | object = subprocess.PIPE
        if self._log_path is not None:
            out = self._log_file = self._log_path.open("a", encoding="utf-8")
        try:
            self._proc = subprocess.Popen(
                self.args,
                stdout=out,  # type: ignore[arg-type]
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                text=True,
                bufsize=1,
                start_new_session=True,
                pass_fds=tuple(self.ports.lock_fds),  # the simulator keeps the block locked
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
        except OSError as exc:
            raise SimLaunchError(f"cannot start sitl-sim ({self.args[0]}): {exc}") from None
        finally:
            self.ports.release()  # this process's copies of the locks
        self._reader = threading.Thread(target=self._relay, daemon=True, name="sitl-sim-out")
        self._reader.start()
        return self

    def _relay(self) -> None:
        assert self._proc is not None
        if self._proc.stdout is None:  # output goes to the log file: follow it
            assert self._log_path is not None
            for line in follow_file(
                self._log_path, lambda: self._proc is not None and self._proc.poll() is None
            ):
                self._take(line)
            return
        for raw in self._proc.stdout:
            self._take(raw.rstrip("\n"))

    def _take(self, line: str) -> None:
        self.lines.append(line)
        del self.lines[:-200]
        if self._on_line is not None:
            self._on_line(line)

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
            self.ports.release()  # never started
            return None
        stop_process_group(proc.pid, timeout_s)
        proc.wait(timeout=5.0)
        if self._reader is not None:
            self._reader.join(timeout=2.0)
        if getattr(self, "_log_file", None) is not None:
            self._log_file.close()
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


def follow_file(path: Path, alive: Callable[[], bool], skip: int = 0) -> Iterator[str]:
    """Yield the lines appended to a file while ``alive()`` (and what is left after)."""
    with path.open("r", encoding="utf-8", errors="replace") as fh:
        fh.seek(skip)
        buf = ""
        while True:
            chunk = fh.readline()
            if chunk:
                buf += chunk
                if buf.endswith("\n"):
                    yield buf.rstrip("\n")
                    buf = ""
                continue
            if not alive():
                if buf:
                    yield buf
                return
            time.sleep(0.1)


def is_sitl_sim(pid: int) -> bool:
    """True if the process's command line runs sitl-sim (a first check only: anyone can
    name a process so)."""
    try:
        cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ")
    except OSError:
        return False
    return b"sitl-sim" in cmdline or b"sitl_sim" in cmdline


def not_the_simulator(pid: int, port_offset: int | None, n_vehicles: int) -> str | None:
    """Why process ``pid`` is not the simulator of the port block at ``port_offset`` (None:
    it is): it must be alive, run sitl-sim and hold every lock of the block itself."""
    if not pid_alive(pid):
        return f"process {pid} is not running any more"
    if not is_sitl_sim(pid):
        return f"process {pid} does not run sitl-sim"
    if port_offset is None:
        return "no port offset recorded to check it against"
    missing = unheld_lock(pid, port_offset, n_vehicles)
    if missing is not None:
        return f"process {pid} does not hold the port lock {missing} of offset {port_offset}"
    return None


class AdoptedSim:
    """A sitl-sim started by an earlier ground-station process (``gcs fly --resume``): only
    a process that holds the run's port-block lock (:func:`not_the_simulator`)."""

    def __init__(
        self,
        pid: int,
        urls: list[str],
        log_path: Path | None = None,
        on_line: LineCallback | None = None,
        port_offset: int | None = None,
    ) -> None:
        why = not_the_simulator(pid, port_offset, len(urls))
        if why is not None:
            raise SimLaunchError(f"sitl-sim of this run (pid {pid}) not adopted: {why}")
        self.pid = pid
        self.port_offset = port_offset
        self.urls = urls
        self.lines: list[str] = []
        self._reader: threading.Thread | None = None
        if log_path is not None and log_path.is_file() and on_line is not None:
            size = log_path.stat().st_size
            lines = follow_file(log_path, lambda: pid_alive(pid), skip=size)
            self._reader = threading.Thread(
                target=lambda: [on_line(x) for x in lines], daemon=True, name="sitl-sim-log"
            )
            self._reader.start()

    def check_alive(self) -> None:
        """Raise SimLaunchError if the simulator has exited."""
        if not pid_alive(self.pid):
            raise SimLaunchError(f"sitl-sim (pid {self.pid}) exited")

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGINT, then SIGTERM, then SIGKILL of its process group, if the process is still
        the simulator (checked again: its pid may have been reused); no exit code (None)."""
        if not_the_simulator(self.pid, self.port_offset, len(self.urls)) is None:
            stop_process_group(self.pid, timeout_s)
        return None


def start_simulator(
    mission: Mission,
    *,
    speed: float = 1.0,
    port_offset: int | None = None,
    ports: PortBlock | None = None,
    log_dir: Path | None = None,
    on_line: LineCallback | None = None,
    extra_args: list[str] | None = None,
    outlive: bool | None = None,
) -> SimProcess:
    """Start sitl-sim for every agent of a mission on ``ports`` (None: a block reserved at
    ``port_offset``, None: a free one); ``.urls`` are the links to listen on. ``outlive``:
    see :class:`SimProcess`."""
    if ports is None:
        ports = reserve_ports(len(mission.agents), port_offset)
    sim = SimProcess(
        mission.path, speed=speed, ports=ports, log_dir=log_dir, on_line=on_line,
        extra_args=extra_args, outlive=outlive,
    )  # fmt: skip
    return sim.start()
