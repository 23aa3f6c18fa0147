"""The run folder of one flight, written as the flight goes and never overwritten.

Layout: ``plan.json`` (the ``gcs plan --json`` object), ``<agent>_sys<id>.tlog`` per vehicle,
``events.jsonl`` (one JSON object per core event, flushed line by line), ``missions/``
(each vehicle's mission as .plan and .waypoints), ``state.json`` (the checkpoint that
``gcs fly --resume`` reads, rewritten on every change), ``sim/`` (the embedded simulator's
log), ``report.json`` and ``report.png``.
JSON files are written to a temporary name and renamed, so a crash never leaves half a file.
Every path is built by :func:`gcs.run.safe_path.inside`: no name writes outside the folder.

A full disk: the .tlogs and the journal record the error in :attr:`RunFolder.fault` and stop
writing that file (never raising into a receive thread or an event emitter); state.json
records it and keeps its last complete version; :meth:`RunFolder.write_json` raises
:class:`gcs.run.disk_fault.DiskFullError`. Partial temporary files are removed.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import threading
from collections.abc import Callable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, TextIO

from gcs.core.events import Event
from gcs.errors import GcsError
from gcs.link.connection import TlogFactory
from gcs.link.tlog import TlogWriter
from gcs.run.disk_fault import DiskFault, DiskFullError, describe, is_full
from gcs.run.safe_path import inside

if TYPE_CHECKING:
    from gcs.mission.interchange import Lla
    from gcs.mission.items import MissionItem

STATE_FILE = "state.json"


class RunFolderError(GcsError):
    """The run folder cannot be created or would overwrite an earlier run."""


def json_safe(value: Any) -> Any:
    """Replace non-finite floats with None and tuples with lists, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    return value


class RunFolder:
    """One flight's output folder."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._journal: TextIO | None = None
        self._lock = threading.Lock()
        self.fault = DiskFault()
        """The first write error of any file of this folder (a full disk)."""

    @classmethod
    def create(cls, out: Path | None, base: Path = Path("runs")) -> RunFolder:
        """Make ``out`` (must be absent or empty) or ``base/<UTC timestamp>``."""
        if out is not None:
            if out.exists() and (not out.is_dir() or any(out.iterdir())):
                raise RunFolderError(f"{out} already exists and is not empty: not overwriting it")
            path = out
        else:
            stamp = datetime.now(UTC).strftime("%Y%m%d-%H%M%S")
            path, n = base / stamp, 1
            while path.exists():
                path, n = base / f"{stamp}-{n}", n + 1
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            if is_full(exc):  # not bad input: exit 1 with the disk's reason
                raise DiskFullError(describe(path, exc)) from None
            raise RunFolderError(f"cannot create run folder {path}: {exc.strerror}") from None
        return cls(path)

    @classmethod
    def reopen(cls, path: Path) -> RunFolder:
        """An existing run folder, to go on writing into (``gcs fly --resume``)."""
        if not (path / STATE_FILE).is_file():
            raise RunFolderError(f"{path} is not a run folder to resume: no {STATE_FILE}")
        return cls(path)

    def file(self, *names: str) -> Path:
        """The path of a file of this folder (OutsideFolderError if a name leads out)."""
        return inside(self.path, *names)

    def mission_folder(self, name: str) -> Path:
        """``missions/``, where ``name``.plan and ``name``.waypoints go (OutsideFolderError
        if either would be outside this folder)."""
        for suffix in (".plan", ".waypoints"):
            self.file("missions", name + suffix)
        return self.path / "missions"

    def write_missions(
        self, name: str, items: Sequence[MissionItem], home_lla: Lla, cruise_speed_mps: float
    ) -> list[Path]:
        """``missions/<name>.plan`` and ``.waypoints`` (:mod:`gcs.mission.interchange`); a write
        error is DiskFullError (recorded, taken), and both files are removed (a half-written
        one is never left)."""
        from gcs.mission.interchange import write_mission_files

        folder = self.mission_folder(name)
        try:
            return write_mission_files(folder, name, items, home_lla, cruise_speed_mps)
        except OSError as exc:
            for suffix in (".plan", ".waypoints"):
                with contextlib.suppress(OSError):
                    (folder / (name + suffix)).unlink()
            where = Path(exc.filename) if exc.filename else folder
            self.fault.record(where, exc)
            self.fault.take()
            raise DiskFullError(describe(where, exc)) from None

    def tlog_factory(self, name_of: Callable[[int], str], *, append: bool = False) -> TlogFactory:
        """A factory the link calls for each new vehicle: ``<name>.tlog`` in this folder
        (appended to when resuming). A log that cannot be opened is recorded as a fault
        (the vehicle is then flown without one), never raised into the receive thread."""

        def make(sysid: int) -> TlogWriter | None:
            try:
                path = self.file(f"{name_of(sysid)}.tlog")
                return TlogWriter(path, append=append, on_error=self.fault.record)
            except GcsError as exc:  # LinkError: exists or cannot open; outside the folder
                self.fault.record(self.path, str(exc))
                return None

        return make

    def write_state(self, obj: Any) -> Path | None:
        """Rewrite the checkpoint state.json atomically (the one file that is replaced). A
        write error is recorded in :attr:`fault` (the last complete state.json stays) and
        None returned: it is called from wherever the records change."""
        try:
            return self._write(STATE_FILE, obj, replace=True)
        except OSError as exc:
            self.fault.record(self.path / STATE_FILE, exc)
            return None

    def read_state(self) -> Any:
        """The checkpoint object."""
        try:
            return json.loads((self.path / STATE_FILE).read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise RunFolderError(f"cannot read {self.path / STATE_FILE}: {exc}") from None

    def write_json(self, name: str, obj: Any, *, replace: bool = False) -> Path:
        """Write one JSON file atomically (temporary file, fsync, rename); refuses to
        overwrite unless ``replace``. DiskFullError (recorded, taken) if it cannot be
        written: no temporary file is left."""
        try:
            return self._write(name, obj, replace=replace)
        except OSError as exc:
            self.fault.record(self.path / name, exc)
            self.fault.take()  # raised here: the flight need not raise it again
            raise DiskFullError(describe(self.path / name, exc)) from None

    def _write(self, name: str, obj: Any, *, replace: bool) -> Path:
        target = self.file(*name.split("/"))
        if target.exists() and not replace:
            raise RunFolderError(f"{target} already exists: not overwriting it")
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".tmp")
        try:
            with tmp.open("w", encoding="utf-8") as fh:
                fh.write(json.dumps(json_safe(obj), indent=2) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, target)
        except OSError:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        return target

    def open_journal(self) -> None:
        """Start (or continue) the events journal."""
        path = self.file("events.jsonl")
        try:
            self._journal = path.open("a", encoding="utf-8")
        except OSError as exc:
            self.fault.record(path, exc)
            self.fault.take()
            raise DiskFullError(describe(path, exc)) from None

    def journal(self, event: Event) -> None:
        """Append one event as a JSON line and flush (an EventBus listener). A write error
        is recorded in :attr:`fault` and ends the journal; it never reaches the emitter."""
        with self._lock:
            if self._journal is None or self._journal.closed:
                return
            try:
                self._journal.write(json.dumps(json_safe(event.to_json())) + "\n")
                self._journal.flush()
            except OSError as exc:
                self.fault.record(self.path / "events.jsonl", exc)
                with contextlib.suppress(OSError):  # closing flushes the buffer again
                    self._journal.close()

    def close(self) -> None:
        """Close the journal."""
        with self._lock:
            if self._journal is not None:
                with contextlib.suppress(OSError):
                    self._journal.close()
