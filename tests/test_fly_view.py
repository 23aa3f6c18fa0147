"""What gcs fly prints: a vehicle's repeated STATUSTEXT is folded, not printed per retry."""

from __future__ import annotations

import io

import pytest

from gcs.cli.fly_view import PlainView, RepeatFilter
from gcs.core import events as ev


def test_identical_statustexts_are_folded_within_the_window() -> None:
    f = RepeatFilter(window_s=10.0)
    deny = ev.StatusText(sysid=1, severity=4, text="Arming denied: NMPC solver not ready")
    assert f.line(deny, 0.0) == "sys1: Arming denied: NMPC solver not ready"
    assert all(f.line(deny, t / 10) is None for t in range(1, 50))
    other = ev.StatusText(sysid=2, severity=4, text="Arming denied: NMPC solver not ready")
    assert f.line(other, 5.0) is not None  # another vehicle is not a repeat
    again = f.line(deny, 11.0)
    assert again is not None and "49 more" in again
    new = ev.StatusText(sysid=1, severity=6, text="Armed by external command")
    assert f.line(new, 11.5) == "sys1: Armed by external command"


def test_plain_view_prints_a_retry_storm_once() -> None:
    out = io.StringIO()
    view = PlainView(out)
    for _ in range(200):
        view(ev.StatusText(sysid=3, severity=4, text="Arming denied: NMPC solver not ready"))
    view(ev.StatusText(sysid=3, severity=6, text="Armed by external command"))
    lines = out.getvalue().splitlines()
    assert lines == [
        "sys3: Arming denied: NMPC solver not ready",
        "sys3: Armed by external command",
    ]


def test_plain_view_prints_a_progress_line_only_when_it_changed(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import gcs.cli.fly_view as fly_view

    clock = [100.0]
    monkeypatch.setattr(fly_view.time, "monotonic", lambda: clock[0])  # a test clock
    out = io.StringIO()
    view = PlainView(out)

    def progress(to_go_m: float) -> ev.Progress:
        return ev.Progress(agent="A1", sysid=1, mode="AUTO.MISSION", armed=True,
                           landed_state="IN_AIR", mission_seq=1, distance_to_go_m=to_go_m,
                           p_world_m=None)  # fmt: skip

    for t, to_go in [(0, 5.0), (1, 4.0), (2.5, 3.0), (5, 0.0), (7.5, 0.0), (10, 0.0)]:
        clock[0] = 100.0 + t
        view(progress(to_go))
    assert out.getvalue().splitlines() == [
        "A1: AUTO.MISSION, 5.00 m to go",  # 1 s later: too soon
        "A1: AUTO.MISSION, 3.00 m to go",
        "A1: AUTO.MISSION, 0.00 m to go",  # then the same line again: not repeated
    ]


def test_a_reassignment_line_names_a_failed_upload() -> None:
    from gcs.cli.fly_view import describe

    event = ev.Reassigned(
        reason="A1 lost", t_sim_s=12.0, old_assignment={"A1": "T1", "A2": "T2"},
        new_assignment={"A2": "T2"}, costs={"A2": 3.0}, total_cost=3.0, unserved_goals=("T1",),
        plan_s=0.05, uploaded={"A2": True, "A3": False}, failed={"A3": "T1: no answer"},
    )  # fmt: skip
    assert describe(event) == (
        "RE-ASSIGNED (A1 lost): A2 -> T2; unserved T1; A3 failed (T1: no answer), held "
        "(planned in 0.05 s)"
    )


def test_the_console_log_line_of_a_reassignment_names_a_failed_upload() -> None:
    from gcs.tui.core_events import entry_of

    event = ev.Reassigned(
        reason="A1 lost", t_sim_s=None, old_assignment={"A1": "T1"}, new_assignment={},
        costs={}, total_cost=0.0, unserved_goals=("T1",), plan_s=0.01,
        uploaded={"A3": False}, failed={"A3": "T1: denied"},
    )  # fmt: skip
    entry = entry_of(event)
    assert entry is not None and entry.text.endswith("; A3 failed (T1: denied), held")
