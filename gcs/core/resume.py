"""``gcs fly --resume RUN_DIR``: go on with a flight whose ground station died.

From the run folder's ``state.json``: reconnect to the same vehicles (the recorded URLs; the
embedded simulator, which outlives the ground station, adopted again by its pid and stopped
at the end), download every vehicle's mission and check it against the recorded one, put
back goals, progress and re-assignments, and go on monitoring and re-assigning. A mission
that differs is a clear error (:class:`ResumeError`, nothing is re-uploaded behind the
operator's back); a flight that had not started flying yet is uploaded and started again.
The journal and the .tlogs are appended to; report.json is written at the end.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

from gcs.core import events as ev
from gcs.core.checkpoint import ResumeError, items_of, restore
from gcs.core.flight import Flight, FlyOptions
from gcs.link.mission_upload import download_mission
from gcs.mission import load_mission
from gcs.run_folder import RunFolder
from gcs.signing_key import load_signing_key


def resumed_flight(run_dir: Path, bus: ev.EventBus, options: FlyOptions) -> Flight:
    """A Flight that goes on from a run folder (``options``: the timeouts given now)."""
    folder = RunFolder.reopen(run_dir)
    state = folder.read_state()
    if state.get("stage") == "ended":
        raise ResumeError(f"{run_dir}: this flight has ended, nothing to resume")
    mission = load_mission(Path(state["mission_path"]))
    rec = state["options"]
    key_file = rec.get("signing_key_file")
    opts = replace(
        options,
        connect=rec["connect"], speed=rec["speed"], port_offset=rec["port_offset"],
        allow_partial=rec["allow_partial"], go_on_after_fault=rec["go_on_after_fault"],
        reassign=rec["reassign"], lost_after_s=rec["lost_after_s"],
        signing_key=load_signing_key(key_file) if key_file else None, out=run_dir,
    )  # fmt: skip
    return ResumedFlight(mission, opts, bus, folder, state)


class ResumedFlight(Flight):
    """The stages of a resumed flight: reconnect, check (or upload and go), fly."""

    def __init__(self, mission: Any, options: FlyOptions, bus: ev.EventBus,
                 folder: RunFolder, state: dict[str, Any]) -> None:  # fmt: skip
        super().__init__(mission, options, bus, folder)
        self.state = state
        self.urls = list(state["urls"])
        self.stage = state["stage"]
        self.report_from_tlogs = True
        restore(self.core, state)  # before the first checkpoint rewrites state.json
        sim = state.get("sim")
        if sim is not None and sim.get("pid") is not None:
            from gcs.sim_launcher import AdoptedSim

            self._sim = AdoptedSim(
                int(sim["pid"]), self.urls, folder.path / sim["log"],
                on_line=lambda line: self.bus.emit(ev.Info(message=f"sitl-sim: {line}")),
            )  # fmt: skip

    def stages(self) -> list[tuple[str, Callable[[], None]]]:
        started = self.state["stage"] in ("go", "fly")
        out: list[tuple[str, Callable[[], None]]] = [("connect", self._reconnect)]
        if started:
            out.append(("fly", self._check_missions))
        else:
            out += [("upload", self.core.upload), ("go", self.core.go)]
        return out

    def _reconnect(self) -> None:
        self.bus.emit(ev.Info(message=f"resuming {self.folder.path} (stage {self.state['stage']})"))
        if self._sim is not None:
            offset = self.options.port_offset
            self.bus.emit(
                ev.Info(message=f"adopted sitl-sim (pid {self._sim.pid}, port offset {offset})")
            )
        timeout_s = self.options.connect_timeout_s or 30.0
        self._open_link(self.urls, timeout_s, append=True)

    def _check_missions(self) -> None:
        """Each vehicle still in contact must hold the mission the run recorded."""
        link = self.core._link()
        for aid, run in self.core.runs.items():
            rec = self.state["runs"][aid]
            if rec["items"] is None or run.lost or run.crashed:
                continue
            want = items_of(rec["items"])
            got = download_mission(link, run.sysid)
            bad = [w.seq for w, g in zip(want, got, strict=False) if not w.same_content(g)]
            if len(got) != len(want) or bad:
                where = f"item {bad[0]} differs" if bad else f"{len(got)} items, not {len(want)}"
                raise ResumeError(
                    f"{aid} (system id {run.sysid}) holds another mission than this run recorded "
                    f"({where}): not resuming; land it, or fly it from a new run"
                )
            self.bus.emit(
                ev.Info(message=f"{aid}: mission on board matches the run ({len(got)} items)")
            )
