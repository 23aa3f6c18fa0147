"""OpEn backend of the avoiding NMPC: PANOC on the smooth-penalty cost (or inside OpEn's
penalty method or augmented Lagrangian), built and cached.

Built exactly as :mod:`sitl_sim.nmpc.open_backend` builds the base problem (opengen generates
the crate with Python bindings, cargo builds it, the module is cached under a hash of the
problem), with the distance term of :mod:`sitl_sim.nmpc.avoid_model`: in the cost ("smooth"),
or as penalty ("pm") or augmented Lagrangian ("alm") constraints. For those, the penalty
weight of a solve warm-starts the next one (divided by the update factor, never below the
initial weight), so a constraint that stays active costs few outer iterations.
"""

from __future__ import annotations

import contextlib
import hashlib
import sys
from importlib.metadata import version
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from sitl_sim.nmpc import avoid_model, model, open_backend
from sitl_sim.nmpc.avoid_model import AvoidConfig
from sitl_sim.nmpc.avoid_solver import AvoidingSolver
from sitl_sim.nmpc.base import RawSolution
from sitl_sim.nmpc.model import FloatArray

ALM_MAX_MULTIPLIER = 1e8
"""Bound of the augmented Lagrangian's multipliers (OpEn needs a compact set Y)."""


def problem_key(config: AvoidConfig) -> str:
    """Hash of everything the generated avoiding solver depends on."""
    base = config.base
    definition = (
        "avoid",
        base.horizon,
        base.ts_s,
        base.rk4_substeps,
        base.plant,
        base.bounds(),
        base.open_tolerance,
        base.open_max_iterations,
        base.open_lbfgs_memory,
        config,
    )
    parts = [
        repr(definition),
        Path(model.__file__).read_text(),
        Path(avoid_model.__file__).read_text(),
        Path(__file__).read_text(),
        version("opengen"),
        open_backend.OPEN_CRATE_VERSION,
        version("casadi"),
        sys.implementation.cache_tag,
    ]
    return hashlib.sha256("\n".join(parts).encode()).hexdigest()[:16]


def optimizer_name(key: str) -> str:
    """Crate and Python module name of the avoiding solver for ``key``."""
    return f"fleet_nmpc_avoid_{key}"


def _generate(config: AvoidConfig, build_dir: Path, name: str) -> None:
    import logging

    import opengen as og

    build_dir = build_dir.resolve()
    u, p = avoid_model.symbols(config)
    cost, positions = avoid_model.rollout(u, p, config.base)
    lo, hi = config.base.bounds()
    if config.method == "smooth":
        cost = cost + avoid_model.smooth_penalty(positions, p, config)
    problem = og.builder.Problem(u, p, cost).with_constraints(og.constraints.Rectangle(lo, hi))
    if config.method == "alm":
        rows = config.neighbours * config.base.horizon
        problem.with_aug_lagrangian_constraints(
            avoid_model.alm_rows(positions, p, config),
            og.constraints.Rectangle(None, [0.0] * rows),
            og.constraints.Rectangle([0.0] * rows, [ALM_MAX_MULTIPLIER] * rows),
        )
    elif config.method == "pm":
        problem.with_penalty_constraints(avoid_model.penalty_rows(positions, p, config))
    meta = og.config.OptimizerMeta().with_optimizer_name(name)
    build_config = (
        og.config.BuildConfiguration()
        .with_build_directory(str(build_dir))
        .with_build_mode("release")
        .with_open_version(open_backend.OPEN_CRATE_VERSION)
        .with_build_python_bindings()
    )
    solver_config = (
        og.config.SolverConfiguration()
        .with_tolerance(config.base.open_tolerance)
        .with_initial_tolerance(config.initial_tolerance)
        .with_max_inner_iterations(config.base.open_max_iterations)
        .with_lbfgs_memory(config.base.open_lbfgs_memory)
        .with_delta_tolerance(config.delta_tolerance)
        .with_initial_penalty(config.initial_penalty)
        .with_penalty_weight_update_factor(config.penalty_update_factor)
        .with_max_outer_iterations(config.max_outer_iterations)
        .with_max_duration_micros(config.max_duration_us)
    )
    builder = og.builder.OpEnOptimizerBuilder(problem, meta, build_config, solver_config)
    # CasADi writes its generated C files into the working directory: keep them in the build.
    with contextlib.chdir(build_dir):
        builder.with_verbosity_level(logging.WARNING).with_generate_not_build_flag(True).build()


def build_solver(config: AvoidConfig, out_dir: Path, name: str) -> None:
    """Generate and compile the avoiding solver into ``out_dir/<name>.so``."""
    _generate(config, out_dir, name)
    open_backend.compile_generated(out_dir, name)


def load_module(config: AvoidConfig) -> ModuleType:
    """The compiled avoiding solver module for ``config``, building it on first use."""
    key = problem_key(config)
    name = optimizer_name(key)
    return open_backend.load_built(key, name, lambda out: build_solver(config, out, name))


class AvoidOpenSolver(AvoidingSolver):
    """OpEn's PANOC for the avoiding problem (the method of its :class:`AvoidConfig`)."""

    def __init__(self, config: AvoidConfig | None = None) -> None:
        super().__init__(config if config is not None else AvoidConfig())
        self._engine: Any = load_module(self.avoid).solver()
        self._penalty = self.avoid.initial_penalty
        self._multipliers: list[float] | None = None
        self.last_f2_norm = 0.0
        """Norm of the separation rows' violation after the last solve, m^2."""
        self.last_outer_iterations = 0

    def reset(self) -> None:
        super().reset()
        self._penalty = self.avoid.initial_penalty
        self._multipliers = None

    def _solve_raw(self, p: FloatArray, u_guess: FloatArray) -> RawSolution:
        full = self.full_parameters(p)
        response = self._engine.run(
            full.tolist(), u_guess.tolist(), self._multipliers, self._penalty
        )
        result = response.get()
        if not response.is_ok():
            return RawSolution(None, False, 0, f"OpEn error {result.code}: {result.message}")
        u_seq = np.asarray(result.solution, dtype=np.float64)
        self.last_f2_norm = float(result.f2_norm)
        self.last_cost = float(result.cost)
        self.last_outer_iterations = int(result.num_outer_iterations)
        cfg = self.avoid
        penalty = float(result.penalty) / cfg.penalty_update_factor
        self._penalty = min(cfg.max_warm_penalty, max(cfg.initial_penalty, penalty))
        if cfg.method == "alm":
            self._multipliers = [float(y) for y in result.lagrange_multipliers]
        exit_status = str(result.exit_status)
        violation = {"alm": float(result.f1_infeasibility), "pm": self.last_f2_norm}.get(
            cfg.method, 0.0
        )
        self.last_f2_norm = violation
        converged = exit_status == "Converged" and violation <= cfg.delta_tolerance
        return RawSolution(u_seq, converged, int(result.num_inner_iterations), exit_status)
