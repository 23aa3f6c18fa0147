"""Tests written as another team would write them: only the public API (the ``sitl_vehicle``
fixture of the installed pytest plugin, ``sitl_sim.FleetVehicle``) plus MAVSDK or pymavlink.

The README's "Test your own MAVLink code" block is run exactly as printed, as a fresh project's
test file.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

pytestmark = pytest.mark.sitl  # starts simulator or gcs processes

CASES = Path(__file__).parent / "data" / "sitl_parallel_cases.py"


# --- the README's examples, run exactly as printed ----------------------------------------
def test_the_readme_examples_pass_as_printed(tmp_path: Path) -> None:
    """The README's "Test your own MAVLink code" block, saved as a test file of a fresh
    project and run by pytest (only the installed plugin): its MAVSDK and pymavlink tests
    fly their missions and pass."""
    readme = (Path(__file__).parents[1] / "README.md").read_text(encoding="utf-8")
    section = readme.split("## Test your own MAVLink code", 1)[1]
    block = section.split("```python\n", 1)[1].split("```", 1)[0]
    (tmp_path / "test_readme.py").write_text(block, encoding="utf-8")
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-p", "no:cacheprovider", "-q", "test_readme.py"],
        cwd=tmp_path, capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    assert proc.returncode == 0 and "2 passed" in proc.stdout, proc.stdout[-3000:]


# --- the same kind of test, four in parallel under pytest-xdist -----------------------------
def test_four_outside_tests_in_parallel_under_xdist(tmp_path: Path) -> None:
    """pytest -n 4 on a fresh project (only the installed plugin): four MAVSDK tests pass on
    four fleets with four different port blocks, and a failing test's report names the
    vehicle's log and tlog (in the terminal and in the JUnit XML)."""
    shutil.copy(CASES, tmp_path / "test_cases.py")
    out = tmp_path / "out"
    out.mkdir()
    proc = subprocess.run(
        [sys.executable, "-m", "pytest", "-n", "4", "-p", "no:cacheprovider", "-q",
         "--junitxml", str(tmp_path / "junit.xml"), "test_cases.py"],
        cwd=tmp_path, capture_output=True, text=True, timeout=240,
        env={**os.environ, "SITL_CASES_OUT": str(out)},
    )  # fmt: skip
    assert "1 failed, 4 passed" in proc.stdout, proc.stdout[-3000:] + proc.stderr[-2000:]
    records = [json.loads(p.read_text()) for p in sorted(out.glob("*.json"))]
    assert len(records) == 4
    assert len({r["port_offset"] for r in records}) == 4  # no two fleets shared ports
    assert len({r["worker"] for r in records}) > 1  # really in parallel
    assert all(r["port_offset"] != 0 for r in records)  # PX4 SITL's own block stays free
    assert "sitl-sim logs" in proc.stdout and "sitl_tlog_1" in proc.stdout
    props = {
        p.get("name"): p.get("value")
        for case in ET.parse(tmp_path / "junit.xml").getroot().iter("testcase")
        if case.get("name") == "test_failing_test_reports_its_logs"
        for p in case.iter("property")
    }
    assert Path(props["sitl_tlog_1"]).name == "vehicle-1.tlog"
    assert Path(props["sitl_tlog_1"]).stat().st_size > 0
    assert Path(props["sitl_log_1"]).is_file()
