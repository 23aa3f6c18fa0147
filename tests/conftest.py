"""Test order for a short wall time under ``pytest -n 2``: the slowest modules first.

Most of the suite's time is in a few dozen modules that fly sitl-sim vehicles (up to a minute
each). When one of them is dispatched last, one xdist worker runs it alone while the other is
idle. So the collected items are ordered by module, the modules by their recorded wall time
(``tests/data/durations.json``, longest first); tests keep their order inside a module, so
module-scoped fixtures are still set up once per worker. Under xdist, tests are then handed
out one by one (``--maxschedchunk 1`` unless given): the default hands each worker a quarter
of the collection up front, which would give one worker all the slow modules.

``pytest --store-durations`` writes the modules of the run into the file (the seconds of
setup, call and teardown of their tests, summed per module; other modules keep theirs). A
module missing from the file counts as ``DEFAULT_SITL_S`` if it starts processes (marker
``sitl``), else 0.
"""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import pytest

DURATIONS = Path(__file__).resolve().parent / "data" / "durations.json"
DEFAULT_SITL_S = 10.0
"""Recorded seconds assumed for a module that is not in the file and starts processes."""
_TOTALS: defaultdict[str, float] = defaultdict(float)
"""Seconds of this run per module (setup, call and teardown of its tests)."""


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--store-durations",
        action="store_true",
        help=f"write each test module's wall time of this run to {DURATIONS.name}",
    )


def pytest_configure(config: pytest.Config) -> None:
    if hasattr(config.option, "maxschedchunk") and config.option.maxschedchunk is None:
        config.option.maxschedchunk = 1


def _module(nodeid: str) -> str:
    return nodeid.split("::", 1)[0]


def _recorded() -> dict[str, float]:
    try:
        data = json.loads(DURATIONS.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}
    return {str(k): float(v) for k, v in data.items()}


@pytest.hookimpl(trylast=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    recorded = _recorded()
    first_index: dict[str, int] = {}
    cost: dict[str, float] = {}
    for i, item in enumerate(items):
        module = _module(item.nodeid)
        if module in first_index:
            continue
        first_index[module] = i
        default = DEFAULT_SITL_S if item.get_closest_marker("sitl") else 0.0
        cost[module] = recorded.get(module, default)
    # stable: equal costs keep the collection order, and so does every module's own order
    items.sort(key=lambda it: (-cost[_module(it.nodeid)], first_index[_module(it.nodeid)]))


def pytest_runtest_logreport(report: pytest.TestReport) -> None:
    # under xdist the controller sees every worker's reports too
    _TOTALS[_module(report.nodeid)] += report.duration


def pytest_sessionfinish(session: pytest.Session) -> None:
    config = session.config
    if not config.getoption("store_durations") or hasattr(config, "workerinput"):
        return
    totals = {**_recorded(), **_TOTALS}  # modules this run did not collect keep their time
    data = {m: round(s, 1) for m, s in sorted(totals.items(), key=lambda kv: (-kv[1], kv[0]))}
    DURATIONS.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
