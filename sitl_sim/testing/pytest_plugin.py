"""pytest plugin of sitl_sim (entry point ``pytest11``: active once the package is installed).

Fixtures:

- ``sitl_fleet``: a started :class:`sitl_sim.Fleet`, stopped after the test. Configure it
  with the marker ``@pytest.mark.sitl(mission=..., vehicles=..., start_m=..., speed=...,
  seed=..., extra_args=[...], wait_armable=True)`` (any keyword of ``Fleet``), or with
  ``@pytest.mark.parametrize("sitl_fleet", [{...}], indirect=True)``. Without either: one
  vehicle at ``speed=10``. A relative ``mission`` path is looked up from the rootdir, then
  from the current directory. Logs go to the test's own temporary folder.
- ``sitl_vehicle``: the first vehicle of ``sitl_fleet`` (a :class:`sitl_sim.FleetVehicle`).

When a test that used the fixture fails (setup, call or teardown), its report gets a section
"sitl-sim logs" with each vehicle's run log and ``.tlog`` path and the simulator's last
output lines, and ``user_properties`` entries (``sitl_log_<sysid>``, ``sitl_tlog_<sysid>``)
that ``--junitxml`` writes out. The same goes for every other ``sitl_sim.Fleet`` running in
the test process when the test fails (e.g. a module-scoped fixture's; their names end in
``_pid<PID>`` when there are several).
"""

from __future__ import annotations

import sys
from collections.abc import Generator, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pytest

if TYPE_CHECKING:
    from sitl_sim.testing.fleet import Fleet
    from sitl_sim.testing.fleet_vehicle import FleetVehicle

DEFAULTS: dict[str, Any] = {"speed": 10.0}
"""Fleet keywords used when the marker does not give them."""
MARKER = (
    "sitl(mission=None, vehicles=None, start_m=None, speed=10, seed=0, extra_args=(), "
    "wait_armable=True, ...): configure the sitl_fleet / sitl_vehicle fixtures "
    "(keywords of sitl_sim.Fleet)"
)
_FLEET_KEY = pytest.StashKey["Fleet"]()


__all__ = ["pytest_configure", "pytest_runtest_makereport", "sitl_fleet", "sitl_vehicle"]


def pytest_configure(config: pytest.Config) -> None:
    """Register the ``sitl`` marker."""
    config.addinivalue_line("markers", MARKER)


def _fleet_kwargs(request: pytest.FixtureRequest) -> dict[str, Any]:
    kwargs = dict(DEFAULTS)
    for marker in reversed(list(request.node.iter_markers("sitl"))):
        if marker.args:
            raise pytest.UsageError("@pytest.mark.sitl takes keywords only")
        kwargs.update(marker.kwargs)
    param = getattr(request, "param", None)
    if isinstance(param, dict):
        kwargs.update(param)
    if kwargs.get("mission") is None and kwargs.get("vehicles") is None:
        kwargs["vehicles"] = 1
    if kwargs.get("mission") is not None:
        kwargs["mission"] = _find(Path(kwargs["mission"]), request.config.rootpath)
    return kwargs


def _find(path: Path, root: Path) -> Path:
    if path.is_absolute() or not (root / path).exists():
        return path
    return root / path


@pytest.fixture
def sitl_fleet(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Fleet]:
    """A started sitl_sim.Fleet (configured by ``@pytest.mark.sitl``), stopped afterwards."""
    from sitl_sim.testing.fleet import Fleet

    kwargs = _fleet_kwargs(request)
    kwargs.setdefault("log_dir", tmp_path / "sitl")
    fleet = Fleet(**kwargs)
    request.node.stash[_FLEET_KEY] = fleet
    with fleet:
        yield fleet


@pytest.fixture
def sitl_vehicle(sitl_fleet: Fleet) -> FleetVehicle:
    """The first vehicle of ``sitl_fleet``."""
    return sitl_fleet.vehicles[0]


def _log_lines(fleet: Fleet, tagged: bool) -> list[tuple[str, str]]:
    tag = f"_pid{fleet.pid}" if tagged else ""
    out: list[tuple[str, str]] = []
    for v in fleet.vehicles:
        out.append((f"sitl_log_{v.sysid}{tag}", str(v.log_path)))
        out.append((f"sitl_tlog_{v.sysid}{tag}", str(v.tlog_path)))
    if fleet.sim_log_path is not None:
        out.append((f"sitl_sim_output{tag}", str(fleet.sim_log_path)))
    return out


def _tail(path: Path | None, lines: int = 10) -> str:
    if path is None or not path.is_file():
        return ""
    text = path.read_text(encoding="utf-8", errors="replace")
    return "\n".join(text.rstrip().splitlines()[-lines:])


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(
    item: pytest.Item, call: pytest.CallInfo[None]
) -> Generator[None, Any, None]:
    """On a failure of a test that used ``sitl_fleet``, attach the vehicles' log paths."""
    outcome = yield
    report: pytest.TestReport = outcome.get_result()
    setattr(item, f"sitl_report_{report.when}", report)
    if not report.failed:
        return
    fleets = _fleets_of(item)
    if not fleets:
        return
    entries = [e for fleet in fleets for e in _log_lines(fleet, len(fleets) > 1)]
    for entry in entries:  # junitxml writes the properties of the teardown report
        if entry not in item.user_properties:
            item.user_properties.append(entry)
        if entry not in report.user_properties:
            report.user_properties.append(entry)
    text = "\n".join(f"{name}: {path}" for name, path in entries)
    for fleet in fleets:
        tail = _tail(fleet.sim_log_path)
        if tail:
            text += f"\nlast output of sitl-sim (pid {fleet.pid}):\n{tail}"
    report.sections.append(("sitl-sim logs", text))


def _fleets_of(item: pytest.Item) -> list[Fleet]:
    """The item's sitl_fleet and every other Fleet running in this process (module-scoped
    fixtures that use sitl_sim.Fleet directly)."""
    fleets: list[Fleet] = []
    own = item.stash.get(_FLEET_KEY, None)
    if own is not None:
        fleets.append(own)
    module = sys.modules.get("sitl_sim.testing.fleet")  # never imported: no fleet to report
    if module is not None:
        fleets += [f for f in module.live_fleets() if f is not own]
    return fleets
