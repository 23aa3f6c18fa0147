"""The pure core never imports the UI (textual) or the MAVLink layer (pymavlink).

Each module is imported in a fresh interpreter of its own, so one module's imports cannot
hide another's. Every listed module must exist: a rename fails here instead of silently
dropping the check.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

GCS_CORE = [
    "gcs.mission",
    "gcs.mission_parse",
    "gcs.world",
    "gcs.costmodel",
    "gcs.search",
    "gcs.costmatrix",
    "gcs.assign",
    "gcs.simplify",
    "gcs.plan",
    "gcs.plan_types",
    "gcs.frames",
    "gcs.octomap_io",
    "gcs.clearance",
    "gcs.citymap",
    "gcs.signing_key",
    "gcs.signing_check",
    "gcs.body_clearance",
    "gcs.deconflict.predict",
    "gcs.deconflict.resolve",
    "gcs.deconflict.schedule",
    "gcs.core.outcome",
    "gcs.core.separation",
    "gcs.interchange",
    "gcs.core.items",
    "gcs.core.monitor",
    "gcs.core.mission_build",
    "gcs.track",
    "gcs.report",
    "gcs.report_plot",
]
SIM_CORE = [
    "sitl_sim.plant",
    "sitl_sim.nmpc",
    "sitl_sim.reference",
    "sitl_sim.autopilot",
    "sitl_sim.autopilot_codes",
    "sitl_sim.auto_mission",
    "sitl_sim.offboard",
    "sitl_sim.task_plan",
    "sitl_sim.flight_tasks",
    "sitl_sim.land_detector",
    "sitl_sim.guidance",
    "sitl_sim.ground",
    "sitl_sim.crash_check",
    "sitl_sim.modes",
    "sitl_sim.clock",
]

SCRIPT = """
import importlib, sys
importlib.import_module(sys.argv[1])
bad = sorted(m for m in sys.modules if m.split(".")[0] in ("textual", "pymavlink"))
print("BAD", ",".join(bad))
"""


@pytest.mark.parametrize("module", GCS_CORE + SIM_CORE)
def test_core_module_imports_neither_textual_nor_pymavlink(module: str) -> None:
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT, module], capture_output=True, text=True, check=True
    ).stdout
    last = out.strip().splitlines()[-1]
    assert last.startswith("BAD"), out
    assert last.removeprefix("BAD").strip() == "", f"{module} loads UI or MAVLink: {last}"
