#!/usr/bin/env bash
# The README's test command: install into .venv, then lint, type-check and run the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
# compiled modules are cached (__pycache__, git-ignored): the suite starts some hundred
# gcs and sitl-sim processes and pytest rewrites every module of the package, each of
# which would otherwise compile its sources again
export PYTHONDONTWRITEBYTECODE=
python3 -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e '.[dev]'
# on the core the linters leave idle: the planner's kernels built ahead of time
# (gcs.planning.aot_build; without them every gcs process of the suite pays numba's
# start-up before it plans) and the simulator's plant kernels compiled into numba's cache
# (else the first simulators of the suite compile them); both are no-ops once cached
{
    .venv/bin/python -m gcs.planning.aot_build >/dev/null
    .venv/bin/python -c 'from sitl_sim.dynamics.plant import Plant; Plant().warm()'
} &
aot_build=$!
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
.venv/bin/lint-imports
wait "$aot_build"
.venv/bin/pytest -n 2 --durations=15 "$@"
