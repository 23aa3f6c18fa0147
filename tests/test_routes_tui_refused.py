"""A routes mission flies with ``gcs fly``; ``gcs tui`` refuses it (exit 2, naming the file and
``planner.assignment``) instead of flying one goal per vehicle and leaving the rest unserved.
In-process: the refusal comes before anything starts."""

from __future__ import annotations

from pathlib import Path

import pytest

from gcs.cli.main import main

ROUTES = Path(__file__).resolve().parents[1] / "missions" / "inspection_4uav.toml"


def test_routes_mission_is_refused_by_the_tui(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["tui", str(ROUTES)]) == 2
    err = capsys.readouterr().err
    assert f"{ROUTES}: planner.assignment:" in err
    assert "fly with gcs fly" in err and "Traceback" not in err
