"""The ground station stays in small modules with one job each: no file of gcs over 400
lines, and the fleet core's class (what gcs fly and the TUI drive) under 250."""

from __future__ import annotations

import ast
from pathlib import Path

GCS = Path(__file__).resolve().parent.parent / "gcs"
MAX_FILE_LINES = 400
MAX_FLEET_CORE_LINES = 250


def test_no_file_of_gcs_is_over_400_lines() -> None:
    long = {
        p.relative_to(GCS).as_posix(): n
        for p in sorted(GCS.rglob("*.py"))
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_FILE_LINES
    }
    assert not long, f"over {MAX_FILE_LINES} lines: {long}"


def test_the_fleet_core_class_is_under_250_lines() -> None:
    tree = ast.parse((GCS / "core" / "fleet.py").read_text(encoding="utf-8"))
    (cls,) = [n for n in tree.body if isinstance(n, ast.ClassDef) and n.name == "FleetCore"]
    assert cls.end_lineno is not None
    assert cls.end_lineno - cls.lineno + 1 < MAX_FLEET_CORE_LINES
