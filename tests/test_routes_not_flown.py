"""A routes mission is planned by ``gcs plan`` but not flown yet: ``gcs fly`` and ``gcs tui``
refuse it (exit 2, naming the file and ``planner.assignment``) instead of flying one goal per
vehicle and leaving the rest unserved. In-process: the refusal comes before anything starts."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli.main import main

ROUTES = Path(__file__).resolve().parents[1] / "missions" / "inspection_4uav.toml"


@pytest.mark.parametrize("command", ["fly", "tui"])
def test_routes_mission_is_refused_by_fly_and_tui(
    command: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main([command, str(ROUTES)]) == 2
    err = capsys.readouterr().err
    assert f"{ROUTES}: planner.assignment:" in err
    assert "not flown yet" in err and "Traceback" not in err
