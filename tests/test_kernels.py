"""The ahead-of-time built kernels (gcs.planning.aot_build) against numba's JIT kernels.

Both are compiled from the same functions, so every result must be bit for bit the same;
a fresh ``gcs plan`` process with the extension must not import numba at all (that is the
cold start it saves), and ``GCS_KERNELS=aot`` without a build is refused, never silently
slow.
"""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np
import pytest

from gcs.mission.spec import PlannerSpec
from gcs.planning import aot_build, kernels
from gcs.planning.citymap import generate_city
from gcs.planning.search import NO_BALLS, voxel_ids

ROOT = Path(__file__).resolve().parent.parent
pytestmark = [
    pytest.mark.sitl,  # starts processes (the extension build)
    pytest.mark.timeout(900),  # the first test may build the extension (about a minute)
]


@pytest.fixture(scope="module")
def aot() -> ModuleType:
    """The extension of the current sources (built here once if the cache has none)."""
    aot_build.build()
    module = kernels._load_aot()
    assert module is not None
    return module


def jit(name: str) -> Any:
    mod, fn, _ = kernels.EXPORTS[name]
    return getattr(importlib.import_module(f"gcs.planning.{mod}"), fn)


def _same(a: Any, b: Any) -> None:
    if isinstance(a, tuple):
        assert isinstance(b, tuple) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    else:
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_aot_kernels_equal_jit_kernels_bit_for_bit(aot: ModuleType) -> None:
    city = generate_city((30, 30, 10), 1.0, seed=5, n_agents=6, n_goals=6)
    occ = np.ascontiguousarray(city.world.occupancy, dtype=np.int8)
    occupied = np.ascontiguousarray(occ == 1)
    u = PlannerSpec().unknown_cost
    for name, args in (
        ("cell_costs", (occ, 2, u, np.inf)),
        ("risk_layer", (occupied, 2, u)),
        ("edt", (occupied, 0.4)),
    ):
        _same(getattr(aot, name)(*args), jit(name)(*args))
    cost = jit("cell_costs")(occ, 2, u, np.inf)
    flat, shape = cost.reshape(-1), np.asarray(cost.shape, np.int64)
    starts = voxel_ids(cost.shape, np.array([city.world.voxel_of(p) for p in city.starts_m]))
    goals = np.unique(
        voxel_ids(cost.shape, np.array([city.world.voxel_of(p) for p in city.goals_m]))
    )
    results = []
    for call in (lambda name: getattr(aot, name), jit):
        n = len(flat)
        g, stamp, pos = np.empty(n), np.zeros(n, np.int16), np.empty(n, np.int32)
        heap = (np.empty(16), np.empty(16), np.empty(16, np.int32))  # small: grows in-kernel
        balls, *heap = call("balls")(flat, shape, goals, 4096, g, stamp, pos, 1, *heap)
        gen = 1 + len(goals)
        hf, hg, hn, expanded, size = call("search")(
            flat, shape, int(starts[0]), goals, True, balls, g, stamp, pos, gen, *heap
        )
        got = call("settled")(g, stamp, pos, gen, goals)
        path = call("trace")(flat, shape, g, stamp, pos, gen, int(starts[0]), int(goals[0]))
        tail = 0.5 * (flat[goals] - 1.0)
        bound = call("frontier_bounds")(hg, hn, size, shape, goals, tail)
        plain = call("search")(
            flat, shape, int(starts[1]), goals, False, NO_BALLS, g, stamp, pos, gen + 1, hf, hg, hn
        )
        vox = np.stack(np.unravel_index(path, cost.shape), axis=1).astype(np.int64)
        clear = jit("edt")(occupied, 1.0)
        ok = [
            call("segment_ok")(cost, clear, vox[0], vox[q], 0.0, np.unique(path))
            for q in range(len(vox))
        ]
        results.append((balls, got, path, bound, int(expanded), int(size), int(plain[3]), ok))
    assert results[0][1].min() < np.inf and len(results[0][2]) > 2
    for a, b in zip(results[0], results[1], strict=True):
        _same(a, b)


def _fresh_plan(env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    code = (
        "import sys, io, contextlib, runpy\n"
        "sys.argv = ['gcs', 'plan', 'missions/paper_4uav.toml', '--json']\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n"
        "    try:\n"
        "        runpy.run_module('gcs', run_name='__main__')\n"
        "    except SystemExit as exc:\n"
        "        assert not exc.code, exc.code\n"
        "from gcs.planning.kernels import backend\n"
        "print(backend(), 'numba' in sys.modules)\n"
    )
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env={**os.environ, **env},
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_fresh_gcs_plan_with_the_extension_never_imports_numba(aot: ModuleType) -> None:
    done = _fresh_plan({"GCS_KERNELS": "auto"})
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["aot", "False"]


def test_aot_mode_without_a_build_is_refused(tmp_path: Path) -> None:
    done = _fresh_plan({"GCS_KERNELS": "aot", "XDG_CACHE_HOME": str(tmp_path)})
    assert done.returncode != 0
    assert "python -m gcs.planning.aot_build" in done.stderr


def test_a_changed_kernel_source_changes_the_tag(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    tag = kernels.source_tag()
    for name in kernels.KERNEL_SOURCES:
        (tmp_path / name).write_bytes((kernels._HERE / name).read_bytes())
    monkeypatch.setattr(kernels, "_HERE", tmp_path)
    assert kernels.source_tag() == tag
    with open(tmp_path / "search_kernel.py", "a") as fh:
        fh.write("# edited\n")
    assert kernels.source_tag() != tag
