"""OpEn (PANOC) backend: opengen generates a Rust crate with Python bindings, built and cached.

Code generation uses opengen with ``with_build_python_bindings()`` and the generate-only flag;
cargo is then run here (release mode, output captured) in the generated
``python_bindings_<name>`` crate, and the resulting ``lib<name>.so`` is copied to
``<cache>/<key>/<name>.so`` and imported from that file. The key hashes the problem
definition, the source of the model and of this module, and the tool versions.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from importlib.metadata import version
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from sitl_sim.errors import SolverBuildError
from sitl_sim.nmpc import model
from sitl_sim.nmpc.base import NmpcSolver, RawSolution
from sitl_sim.nmpc.build_cache import cargo_target_dir, ensure_built
from sitl_sim.nmpc.model import FloatArray, NmpcConfig

OUTPUT_TAIL_CHARS = 4000
"""How much of cargo's output a SolverBuildError carries."""
CARGO_TIMEOUT_S = 1800.0
OPEN_CRATE_VERSION = "0.12.0"
"""Version requirement of the optimization_engine crate (cargo caret: >= 0.12.0, < 0.13)."""
_MODULES: dict[str, ModuleType] = {}


def problem_key(config: NmpcConfig) -> str:
    """Hash of everything the generated solver depends on (weights are runtime parameters)."""
    definition = (
        config.horizon,
        config.ts_s,
        config.rk4_substeps,
        config.plant,
        config.bounds(),
        config.open_tolerance,
        config.open_max_iterations,
        config.open_lbfgs_memory,
        config.open_max_duration_us,
    )
    parts = [
        repr(definition),
        Path(model.__file__).read_text(),
        Path(__file__).read_text(),
        version("opengen"),
        OPEN_CRATE_VERSION,
        version("casadi"),
        sys.implementation.cache_tag,
    ]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def optimizer_name(key: str) -> str:
    """Crate and Python module name of the solver for ``key``."""
    return f"fleet_nmpc_{key}"


def _generate(config: NmpcConfig, build_dir: Path, name: str) -> None:
    import logging

    import opengen as og

    build_dir = build_dir.resolve()
    u, p = model.symbols(config)
    lo, hi = config.bounds()
    problem = og.builder.Problem(u, p, model.cost_expression(u, p, config)).with_constraints(
        og.constraints.Rectangle(lo, hi)
    )
    meta = og.config.OptimizerMeta().with_optimizer_name(name)
    build_config = (
        og.config.BuildConfiguration()
        .with_build_directory(str(build_dir))
        .with_build_mode("release")
        .with_open_version(OPEN_CRATE_VERSION)
        .with_build_python_bindings()
    )
    solver_config = (
        og.config.SolverConfiguration()
        .with_tolerance(config.open_tolerance)
        .with_max_inner_iterations(config.open_max_iterations)
        .with_lbfgs_memory(config.open_lbfgs_memory)
        .with_max_duration_micros(config.open_max_duration_us)
    )
    builder = og.builder.OpEnOptimizerBuilder(problem, meta, build_config, solver_config)
    # CasADi writes its generated C files into the working directory: keep them in the build.
    with contextlib.chdir(build_dir):
        builder.with_verbosity_level(logging.WARNING).with_generate_not_build_flag(True).build()


def _cargo() -> str:
    found = shutil.which("cargo")
    if found:
        return found
    fallback = Path.home() / ".cargo" / "bin" / "cargo"
    if fallback.is_file():
        return str(fallback)
    raise SolverBuildError("cargo not found on PATH nor in ~/.cargo/bin: install Rust")


def run_cargo(crate_dir: Path, target_dir: Path) -> None:
    env = dict(os.environ)
    env["CARGO_TARGET_DIR"] = str(target_dir)
    env["PYO3_PYTHON"] = sys.executable
    cmd = [_cargo(), "build", "--release"]
    try:
        proc = subprocess.run(
            cmd, cwd=crate_dir, env=env, capture_output=True, text=True, timeout=CARGO_TIMEOUT_S
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SolverBuildError(f"cargo build failed to run: {exc}") from exc
    if proc.returncode != 0:
        tail = (proc.stdout + proc.stderr)[-OUTPUT_TAIL_CHARS:]
        raise SolverBuildError(f"cargo build failed (exit {proc.returncode}):\n{tail}")


def compile_generated(out_dir: Path, name: str) -> None:
    """cargo-build the Python bindings opengen generated in ``out_dir/<name>`` and copy the
    library to ``out_dir/<name>.so`` (shared by every OpEn backend)."""
    target_dir = cargo_target_dir()
    run_cargo(out_dir / name / f"python_bindings_{name}", target_dir)
    built = target_dir / "release" / f"lib{name}.so"
    if not built.is_file():
        raise SolverBuildError(f"cargo succeeded but {built} is missing")
    shutil.copyfile(built, out_dir / f"{name}.so")


def load_built(key: str, name: str, build: Callable[[Path], None]) -> ModuleType:
    """The compiled solver module ``name`` of problem ``key``, built by ``build(out_dir)``
    into the cache on first use (shared by every OpEn backend)."""
    if name in _MODULES:
        return _MODULES[name]
    folder = ensure_built(key, build)
    spec = importlib.util.spec_from_file_location(name, folder / f"{name}.so")
    if spec is None or spec.loader is None:
        raise SolverBuildError(f"cannot import the solver {name} from {folder}")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError as exc:
        raise SolverBuildError(f"cannot import the solver {name} from {folder}: {exc}") from exc
    _MODULES[name] = module
    return module


def build_solver(config: NmpcConfig, out_dir: Path, name: str) -> None:
    """Generate and compile the solver into ``out_dir/<name>.so``."""
    _generate(config, out_dir, name)
    compile_generated(out_dir, name)


def load_module(config: NmpcConfig) -> ModuleType:
    """The compiled solver module for ``config``, building it on first use."""
    key = problem_key(config)
    name = optimizer_name(key)
    return load_built(key, name, lambda out: build_solver(config, out, name))


class OpenSolver(NmpcSolver):
    """PANOC solver generated by OpEn for the problem of ``sitl_sim.nmpc.model``."""

    def __init__(self, config: NmpcConfig) -> None:
        super().__init__(config)
        self._engine: Any = load_module(config).solver()

    def _solve_raw(self, p: FloatArray, u_guess: FloatArray) -> RawSolution:
        response = self._engine.run(p.tolist(), u_guess.tolist())
        result = response.get()
        if not response.is_ok():
            return RawSolution(None, False, 0, f"OpEn error {result.code}: {result.message}")
        u_seq = np.asarray(result.solution, dtype=np.float64)
        iterations = int(result.num_inner_iterations)
        exit_status = str(result.exit_status)
        return RawSolution(u_seq, exit_status == "Converged", iterations, exit_status)
