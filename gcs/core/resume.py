"""``gcs fly --resume RUN_DIR``: go on with a flight whose ground station died.

From the run folder's ``state.json``: reconnect to the same vehicles (the recorded URLs; the
embedded simulator, which outlives the ground station, adopted again by its pid and stopped
at the end), waiting only for the vehicles not recorded lost or crashed (one that answers
again is reported and held, as in a normal flight), download every vehicle's mission and
check it against the recorded one, start the vehicles a kill in the "go" stage left on the
ground, put back goals, progress and re-assignments, and go on monitoring and re-assigning.
A mission that differs is a clear error (:class:`ResumeError`, nothing is re-uploaded behind
the operator's back); a flight that had not started flying yet is uploaded and started again.
The recorded settings are used (options that contradict them are refused, the signing key
file excepted: given, it is used). A failure before monitoring starts leaves the run as it
was (stage, no report, simulator running) to be resumed again. The journal and the .tlogs
are appended to; report.json is written at the end.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from gcs.core import events as ev
from gcs.core.checkpoint import ResumeError, items_of, restore, validate_state
from gcs.core.flight import Flight, FlyOptions
from gcs.core.resume_progress import recognise_unwatched_progress, resume_paused_routes
from gcs.mission.spec import load_mission
from gcs.run.folder import STATE_FILE, RunFolder
from gcs.signing.key import SigningKey, load_signing_key

MISSION_MODE = "AUTO.MISSION"
_SEQ_WAIT_S = 5.0


@dataclass(frozen=True)
class GivenSettings:
    """Settings given on the command line of ``--resume`` (None: not given)."""

    speed: float | None = None
    lost_after_s: float | None = None
    reassign: bool | None = None
    go_on_after_fault: bool | None = None
    allow_partial: bool | None = None
    connect: str | None = None
    port_offset: int | None = None
    mission_file: Path | None = None
    out: Path | None = None


_FLAG_OF = {
    "speed": "--speed", "lost_after_s": "--lost-after", "reassign": "--no-reassign",
    "go_on_after_fault": "--go-on", "allow_partial": "--allow-partial", "connect": "--connect",
    "port_offset": "--port-offset", "mission_file": "--mission-file",
}  # fmt: skip
"""Field of GivenSettings (also its key in the recorded options) -> its flag."""


def check_given(given: GivenSettings, recorded: dict[str, Any], where: Path) -> None:
    """A resumed flight keeps its recorded settings: an option given that says otherwise is a
    one-line ResumeError."""
    for name, flag in _FLAG_OF.items():
        value = getattr(given, name)
        if value is None:
            continue
        want = recorded[name]
        if name == "mission_file":
            same = want is not None and Path(want).resolve() == Path(value).resolve()
        elif isinstance(value, float):
            same = isinstance(want, int | float) and float(want) == value
        else:
            same = value == want
        if not same:
            shown = "" if isinstance(value, bool) else f" {value}"
            raise ResumeError(
                f"{flag}{shown} contradicts the run's recorded setting {name} = {want!r} "
                f"({where}): a resumed flight keeps its settings; leave {flag} out"
            )


def resumed_flight(
    run_dir: Path,
    bus: ev.EventBus,
    options: FlyOptions,
    given: GivenSettings = GivenSettings(),
    signing_key: SigningKey | None = None,
) -> Flight:
    """A Flight that goes on from a run folder (``options``: the timeouts given now;
    ``given``: other settings given now, which must agree with the recorded ones;
    ``signing_key``: the key given now, else the recorded key file is read)."""
    folder = RunFolder.reopen(run_dir)
    where = folder.path / STATE_FILE
    state = validate_state(folder.read_state(), where)
    mission = load_mission(Path(state["mission_path"]))
    if state["stage"] == "ended":
        raise ResumeError(f"{run_dir}: this flight has ended, nothing to resume")
    if not any(rec["items"] for rec in state["runs"].values()):
        raise ResumeError(f"{run_dir}: stopped before a plan was recorded: fly it from a new run")
    if mission.planner.assignment == "routes" and "routes" not in state:
        raise ResumeError(
            f"{where}: a routes run without its routes (missing key 'routes': written by an "
            "older gcs?): fly the goals left from a new run"
        )
    rec = state["options"]
    check_given(given, rec, where)
    if given.out is not None and given.out.resolve() != folder.path.resolve():
        raise ResumeError(
            f"--out {given.out}: a resumed flight writes into {run_dir}; leave --out out"
        )
    key_file = rec["signing_key_file"]
    if signing_key is None and key_file:
        signing_key = load_signing_key(key_file)
    opts = replace(
        options,
        connect=rec["connect"], speed=rec["speed"], port_offset=rec["port_offset"],
        allow_partial=rec["allow_partial"], go_on_after_fault=rec["go_on_after_fault"],
        reassign=rec["reassign"], lost_after_s=rec["lost_after_s"],
        mission_file=Path(rec["mission_file"]) if rec["mission_file"] else None,
        signing_key=signing_key, out=run_dir,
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
        self.resume_hint = f"gcs fly --resume {folder.path}"
        restore(self.core, state, folder.path / STATE_FILE)  # before the first checkpoint
        sim = state.get("sim")
        if sim is not None and sim.get("pid") is not None:
            self._sim = self._adopt(sim, folder.path / STATE_FILE)

    def _adopt(self, sim: dict[str, Any], where: Path) -> Any:
        """The run's simulator, adopted again: only the process that holds the run's port
        lock (a decoy with "sitl_sim" in its command line is refused, and never signalled)."""
        from gcs.run.sim_launcher import AdoptedSim, not_the_simulator, pid_alive

        pid, offset = sim["pid"], self.options.port_offset
        if not isinstance(pid, int) or isinstance(pid, bool) or not 0 < pid < 2**31:  # pid_t
            raise ResumeError(f"{where}: not a checkpoint gcs fly --resume can use: key "
                              f"'sim.pid' is {pid!r}, not a process id")  # fmt: skip
        if not pid_alive(pid):
            raise ResumeError(
                f"{where}: the run's simulator (sim.pid {pid}) is not running any more (it "
                "stops after its resume window without a ground station): fly from a new run"
            )
        why = not_the_simulator(pid, offset, len(self.urls))
        if why is not None:
            raise ResumeError(
                f"{where}: sim.pid {pid} is not this run's simulator ({why}): not adopted, "
                "not signalled"
            )
        return AdoptedSim(
            pid, self.urls, self.folder.path / sim["log"],
            on_line=lambda line: self.bus.emit(ev.Info(message=f"sitl-sim: {line}")),
            port_offset=offset,
        )  # fmt: skip

    def stages(self) -> list[tuple[str, Callable[[], object]]]:
        recorded = self.state["stage"]
        out: list[tuple[str, Callable[[], object]]] = [("connect", self._reconnect)]
        if recorded == "fly":
            out.append(("check", self._check_missions))
        elif recorded == "go":
            out += [("check", self._check_missions), ("go", self._go_rest)]
        else:
            out += [("upload", self.core.upload), ("go", self.core.go)]
        return out

    def recorded_stage(self, step: str) -> str:
        """Reconnecting and checking keep the stage the run recorded (a kill meanwhile
        resumes the same way again)."""
        return self.state["stage"] if step in ("connect", "check") else step

    def _reconnect(self) -> None:
        self.bus.emit(ev.Info(message=f"resuming {self.folder.path} (stage {self.state['stage']})"))
        if self._sim is not None:
            offset = self.options.port_offset
            self.bus.emit(
                ev.Info(message=f"adopted sitl-sim (pid {self._sim.pid}, port offset {offset})")
            )
        timeout_s = self.options.connect_timeout_s or 30.0
        self._connect_required(timeout_s)

    def _connect_required(self, timeout_s: float) -> None:
        """FleetCore.connect, waiting only for the vehicles not recorded lost or crashed."""
        core = self.core
        dropped = {r.sysid: aid for aid, r in core.runs.items() if r.lost or r.crashed}
        for sysid, aid in sorted(dropped.items()):
            what = "lost" if core.runs[aid].lost else "crashed"
            self.bus.emit(ev.Info(message=f"{aid} (system id {sysid}) was {what}: not waiting "
                                  "for it (held if it answers again)"))  # fmt: skip
        self._open_link(self.urls, timeout_s, append=True, optional_sysids=set(dropped))

    def _check_missions(self) -> None:
        """Each vehicle still in contact must hold the mission the run recorded."""
        link = self.core.require_link()
        for aid, run in self.core.runs.items():
            rec = self.state["runs"][aid]
            if rec["items"] is None or run.lost or run.crashed:
                continue
            want = items_of(rec["items"])
            got = link.download_mission(run.sysid)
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
        recognise_unwatched_progress(self.core)  # e.g. finished while nobody watched
        resume_paused_routes(self.core)  # killed while they held for a re-routing

    def _go_rest(self) -> None:
        """After a kill in the "go" stage: arm and start the vehicles that had not started
        (on the ground, not in AUTO.MISSION, at item 0); one found started without a
        recorded start time is taken as started when "go" was recorded."""
        link = self.core.require_link()
        since = self.state.get("updated_unix_s")
        go_at = time.monotonic() - (time.time() - since) if isinstance(since, float) else None
        runs = {
            aid: r for aid, r in self.core.runs.items()
            if r.assigned and not (r.lost or r.crashed)
        }  # fmt: skip
        deadline = time.monotonic() + _SEQ_WAIT_S  # MISSION_CURRENT comes after the heartbeat
        while time.monotonic() < deadline and any(
            link.snapshot(r.sysid).mission_seq < 0 for r in runs.values()
        ):
            time.sleep(0.05)
        todo = []
        for aid, run in runs.items():
            snap = link.snapshot(run.sysid)
            started = (snap.armed and snap.mode == MISSION_MODE) or not snap.on_ground
            if started or snap.mission_seq > 0:
                if run.started_wall_s is None:
                    run.started_wall_s = go_at if go_at is not None else time.monotonic()
                continue
            todo.append(aid)
        if todo:
            self.bus.emit(ev.Info(message=f"starting {', '.join(todo)}: not started before"))
            self.core.go(todo)
        self.core.changed()
