"""Output files of a run (issue 16, section 3), in-process: every path stays inside its folder
(a crafted name is refused), and a write error (ENOSPC, from /dev/full or a failing fsync) is
recorded once and never raised into a receive thread or an event emitter."""

from __future__ import annotations

import errno
import os
from pathlib import Path

import pytest

from gcs.core.events import Info
from gcs.link.tlog import TlogWriter
from gcs.mission.items import MissionItem
from gcs.run.disk_fault import DiskFault, DiskFullError
from gcs.run.folder import RunFolder
from gcs.run.safe_path import OutsideFolderError, inside
from sitl_sim.mavlink.log_guard import write_log

DEV_FULL = Path("/dev/full")
needs_dev_full = pytest.mark.skipif(not DEV_FULL.exists(), reason="no /dev/full here")


@pytest.mark.parametrize(
    "names",
    [("../x.tlog",), ("/tmp/x.tlog",), ("a/../../x.plan",), ("missions", "../../x"), ("..",)],
)
def test_a_name_that_leads_out_of_the_folder_is_refused(tmp_path: Path, names: tuple) -> None:
    with pytest.raises(OutsideFolderError, match="not a file name inside"):
        inside(tmp_path / "run", *names)


def test_a_planted_symbolic_link_is_not_followed_out(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "missions").symlink_to(tmp_path)
    with pytest.raises(OutsideFolderError):
        RunFolder(run).mission_folder("A1")
    assert inside(run, "A1_sys1.tlog") == run / "A1_sys1.tlog"


def test_the_tlog_factory_never_writes_outside(tmp_path: Path) -> None:
    folder = RunFolder.create(tmp_path / "run")
    make = folder.tlog_factory(lambda sysid: f"../evil_sys{sysid}")
    assert make(1) is None  # refused, recorded, not raised into the receive thread
    assert not (tmp_path / "evil_sys1.tlog").exists()
    assert folder.fault.error is not None and "not a file name inside" in str(folder.fault.error)
    with pytest.raises(OutsideFolderError):
        folder.write_json("../report.json", {})


@needs_dev_full
def test_a_tlog_write_error_is_recorded_once_and_the_writer_stops() -> None:
    told: list[tuple[Path, OSError]] = []
    tlog = TlogWriter(DEV_FULL, append=True, on_error=lambda p, e: told.append((p, e)))
    for _ in range(3):
        tlog.write(b"\xfd" * 40)  # never raises
    assert tlog.error is not None and tlog.error.errno == errno.ENOSPC
    assert len(told) == 1 and tlog.packets == 0
    tlog.close()


def test_a_full_disk_leaves_no_tmp_file_and_says_which(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = RunFolder.create(tmp_path / "run")
    folder.write_state({"n": 1})

    def no_space(fd: int) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(os, "fsync", no_space)
    assert folder.write_state({"n": 2}) is None  # recorded, not raised; the last one stays
    with pytest.raises(DiskFullError, match=r"disk full: .*report\.json: No space left"):
        folder.write_json("report.json", {"x": 1})
    assert sorted(p.name for p in folder.path.iterdir()) == ["state.json"]
    assert folder.read_state() == {"n": 1}
    fault = folder.fault
    assert "state.json: No space left on device" in str(fault.error)
    assert fault.take() is None  # write_json raised it already: the flight is not told twice


def test_a_pending_fault_is_raised_once() -> None:
    fault = DiskFault()
    fault.raise_pending()
    fault.record(Path("/run/a.tlog"), OSError(errno.ENOSPC, "No space left on device"))
    fault.record(Path("/run/b.tlog"), OSError(errno.EIO, "Input/output error"))
    with pytest.raises(DiskFullError, match=r"^disk full: /run/a\.tlog: No space left"):
        fault.raise_pending()
    fault.raise_pending()  # the flight ends on it once; holding and landing go on


@needs_dev_full
def test_a_journal_write_error_ends_the_journal_not_the_emitter(tmp_path: Path) -> None:
    folder = RunFolder.create(tmp_path / "run")
    folder._journal = DEV_FULL.open("a", encoding="utf-8")
    folder.journal(Info(message="x"))
    folder.journal(Info(message="y"))
    assert "events.jsonl: No space left on device" in str(folder.fault.error)
    folder.close()


@needs_dev_full
def test_the_simulator_drops_a_log_it_cannot_write(capsys: pytest.CaptureFixture[str]) -> None:
    with DEV_FULL.open("ab") as fh:
        assert not write_log(fh, b"x" * 10)
    assert capsys.readouterr().err.count("No space left on device: no longer written") == 1


def test_a_mission_export_that_fills_the_disk_leaves_no_half_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    folder = RunFolder.create(tmp_path / "run")
    real = Path.write_text

    def half_then_full(self: Path, data: str, *args: object, **kwargs: object) -> int:
        if self.suffix == ".waypoints":
            real(self, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return real(self, data, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(Path, "write_text", half_then_full)
    items = [MissionItem(0, 22, lat_e7=473977420, lon_e7=85455940, alt_m=2.0)]
    with pytest.raises(DiskFullError, match=r"disk full: .*: No space left on device"):
        folder.write_missions("A1", items, (47.397742, 8.545594, 488.0), 1.0)
    assert list((folder.path / "missions").iterdir()) == []


def test_gcs_export_on_a_full_disk_exits_1_and_leaves_no_half_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from gcs.cli.main import main

    real = Path.write_text

    def half_then_full(self: Path, data: str, *args: object, **kwargs: object) -> int:
        real(self, data[: len(data) // 2])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(Path, "write_text", half_then_full)
    paper = Path(__file__).resolve().parents[1] / "missions" / "paper_4uav.toml"
    assert main(["export", str(paper), "--out", str(tmp_path)]) == 1
    assert "disk full: " in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []
