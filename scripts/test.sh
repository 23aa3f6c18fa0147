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
# beside the linters: the planner's kernels built ahead of time (gcs.planning.aot_build;
# without them every gcs process of the suite pays numba's start-up before it plans), and
# what a simulator's first start compiles (sitl_sim.process.prebuild: the OpEn NMPC solvers,
# whose vehicles refuse to arm until they are built, and the plant's kernels); all cached,
# no-ops once done
.venv/bin/python -m gcs.planning.aot_build >/dev/null &
aot_build=$!
.venv/bin/python -m sitl_sim.process.prebuild &
prebuild=$!
.venv/bin/ruff check .
.venv/bin/ruff format --check .
.venv/bin/mypy
.venv/bin/lint-imports
wait "$aot_build"
wait "$prebuild"
.venv/bin/pytest -n 2 --durations=15 "$@"
