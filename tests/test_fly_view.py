"""What gcs fly prints: a vehicle's repeated STATUSTEXT is folded, not printed per retry."""

from __future__ import annotations

import io

from gcs.core import events as ev
from gcs.fly_view import PlainView, RepeatFilter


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
