"""The paper's NMPC problem, eq. (4) to (6), in CasADi: shared by every backend.

Decision variables: the input sequence ``u = [u_0, ..., u_{N-1}]`` (3 N values, stage-major),
single shooting from x0 with the RK4 discretisation (5) of eq. (4) over Ts.

Cost (``||e||_Q^2 = e^T Q e`` with diagonal Q)::

    J = sum_{j=0}^{N-1} ||x_ref_j - x_{j+1}||_Qx^2 + ||u_ref - u_j||_Qu^2 + ||u_j - u_{j-1}||_Qdu^2

with ``u_{-1}`` the previously applied input. The paper's state term runs over x_0..x_{N-1};
x_0 is fixed, so that term is a constant: we weight x_1..x_N instead, i.e. row j of the
reference is the wanted state at t + (j + 1) Ts (the end of the horizon is weighted too).

PARAMETER VECTOR LAYOUT (the one place it is defined, see ``ParamLayout``)::

    [ x0 (8) | u_prev (3) | x_ref (N x 8, row-major, row j = state at t+(j+1)Ts)
      | u_ref (3) | qx diag (8) | qu diag (3) | qdu diag (3) ]

For N = 20 that is 8 + 3 + 160 + 3 + 8 + 3 + 3 = 188 values.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import casadi as cs
import numpy as np
import numpy.typing as npt

from sitl_sim.dynamics.plant import NU, NX, PlantParams
from sitl_sim.errors import ConfigError

FloatArray = npt.NDArray[np.float64]

PAPER_HORIZON = 20
"""Prediction horizon N of the paper, Section IV."""
PAPER_TS_S = 0.05
"""Sampling time Ts of the paper, Section IV, s."""
PAPER_QX = (6.0, 6.0, 40.0, 2.0, 2.0, 3.0, 8.0, 8.0)
"""State weight diag(Qx) of the paper, Section IV."""
PAPER_QU = (3.0, 10.0, 10.0)
"""Input weight diag(Qu) of the paper, Section IV."""
PAPER_QDU = (3.0, 15.0, 15.0)
"""Input-change weight diag(Q_du) of the paper, Section IV."""
MODEL_RK4_SUBSTEPS = 1
"""RK4 sub-steps per Ts in the prediction model (5). One step is enough here: the fastest
time constant is tau = 0.5 s = 10 Ts, so RK4's local error is ~(Ts/tau)^5/120 ~ 1e-7 relative;
2 sub-steps gave the same closed loop (RMS 0.0422 m on the smooth flight) at ~1.6x the
solve time (bench/nmpc.py)."""
ANGLE_LIMIT_RAD = 0.5
"""Bound on |roll_ref| and |pitch_ref|, rad (nmpc.md)."""
THRUST_MAX_G = 2.0
"""Upper thrust bound in multiples of g (nmpc.md)."""


@dataclass(frozen=True)
class NmpcWeights:
    """Diagonals of Qx (8), Qu (3) and Q_du (3): runtime parameters of every solver."""

    qx: tuple[float, ...] = PAPER_QX
    qu: tuple[float, ...] = PAPER_QU
    qdu: tuple[float, ...] = PAPER_QDU

    def __post_init__(self) -> None:
        for name, values, size in (("qx", self.qx, NX), ("qu", self.qu, NU), ("qdu", self.qdu, NU)):
            if len(values) != size:
                raise ConfigError(f"{name} needs {size} values, got {len(values)}")
            if not all(np.isfinite(v) and v >= 0.0 for v in values):
                raise ConfigError(f"{name} weights must be finite and >= 0: {values}")


@dataclass(frozen=True)
class NmpcConfig:
    """Problem definition (what a generated solver is built for) and default weights."""

    horizon: int = PAPER_HORIZON
    ts_s: float = PAPER_TS_S
    rk4_substeps: int = MODEL_RK4_SUBSTEPS
    plant: PlantParams = field(default_factory=PlantParams)
    weights: NmpcWeights = field(default_factory=NmpcWeights)
    thrust_min_mps2: float = 0.0
    thrust_max_mps2: float = THRUST_MAX_G * PlantParams().gravity_mps2
    angle_max_rad: float = ANGLE_LIMIT_RAD
    open_tolerance: float = 1e-4
    """PANOC fixed-point-residual tolerance of the OpEn backend."""
    open_max_iterations: int = 500
    open_lbfgs_memory: int = 10
    open_max_duration_us: int = 20_000
    ipopt_tolerance: float = 1e-10

    @property
    def u_hover(self) -> FloatArray:
        """Hover input [g, 0, 0], the paper's u_ref (a new array on each call)."""
        return np.array([self.plant.gravity_mps2, 0.0, 0.0])

    def bounds(self) -> tuple[list[float], list[float]]:
        """Lower and upper bounds on the stacked input sequence (3 N values)."""
        lo = [self.thrust_min_mps2, -self.angle_max_rad, -self.angle_max_rad]
        hi = [self.thrust_max_mps2, self.angle_max_rad, self.angle_max_rad]
        return lo * self.horizon, hi * self.horizon


@dataclass(frozen=True)
class ParamLayout:
    """Offsets of each block of the parameter vector (see the module docstring)."""

    horizon: int

    @cached_property
    def x0(self) -> slice:
        return slice(0, NX)

    @cached_property
    def u_prev(self) -> slice:
        return slice(NX, NX + NU)

    @cached_property
    def x_ref(self) -> slice:
        start = NX + NU
        return slice(start, start + NX * self.horizon)

    @cached_property
    def u_ref(self) -> slice:
        start = self.x_ref.stop
        return slice(start, start + NU)

    @cached_property
    def qx(self) -> slice:
        start = self.u_ref.stop
        return slice(start, start + NX)

    @cached_property
    def qu(self) -> slice:
        start = self.qx.stop
        return slice(start, start + NU)

    @cached_property
    def qdu(self) -> slice:
        start = self.qu.stop
        return slice(start, start + NU)

    @cached_property
    def size(self) -> int:
        return int(self.qdu.stop)

    def pack(
        self,
        x0: FloatArray,
        u_prev: FloatArray,
        x_ref: FloatArray,
        u_ref: FloatArray,
        weights: NmpcWeights,
    ) -> FloatArray:
        """The parameter vector for one solve."""
        p = np.empty(self.size)
        p[self.x0] = x0
        p[self.u_prev] = u_prev
        p[self.x_ref] = np.asarray(x_ref, dtype=np.float64).reshape(-1)
        p[self.u_ref] = u_ref
        p[self.qx] = weights.qx
        p[self.qu] = weights.qu
        p[self.qdu] = weights.qdu
        return p


def continuous_dynamics(x: cs.SX, u: cs.SX, params: PlantParams) -> cs.SX:
    """Eq. (4) symbolically: the same model as ``sitl_sim.dynamics.plant.dynamics``."""
    roll, pitch, thrust = x[6], x[7], u[0]
    thrust_cos_roll = thrust * cs.cos(roll)
    acc = cs.vertcat(
        thrust_cos_roll * cs.sin(pitch) - params.drag_x_per_s * x[3],
        -thrust * cs.sin(roll) - params.drag_y_per_s * x[4],
        thrust_cos_roll * cs.cos(pitch) - params.gravity_mps2 - params.drag_z_per_s * x[5],
    )
    att = cs.vertcat(
        (params.roll_gain * u[1] - roll) / params.roll_tau_s,
        (params.pitch_gain * u[2] - pitch) / params.pitch_tau_s,
    )
    return cs.vertcat(x[3:6], acc, att)


def discrete_dynamics(x: cs.SX, u: cs.SX, config: NmpcConfig) -> cs.SX:
    """Eq. (5): RK4 over Ts with ``config.rk4_substeps`` sub-steps, input held."""
    h = config.ts_s / config.rk4_substeps
    for _ in range(config.rk4_substeps):
        k1 = continuous_dynamics(x, u, config.plant)
        k2 = continuous_dynamics(x + 0.5 * h * k1, u, config.plant)
        k3 = continuous_dynamics(x + 0.5 * h * k2, u, config.plant)
        k4 = continuous_dynamics(x + h * k3, u, config.plant)
        x = x + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def _weighted_sq(e: cs.SX, q: cs.SX) -> cs.SX:
    return cs.dot(q, e * e)


def cost_expression(u: cs.SX, p: cs.SX, config: NmpcConfig) -> cs.SX:
    """Cost (6) of the stacked input sequence u (3 N) given the parameter vector p."""
    lay = ParamLayout(config.horizon)
    x = p[lay.x0]
    u_last = p[lay.u_prev]
    u_ref, qx, qu, qdu = p[lay.u_ref], p[lay.qx], p[lay.qu], p[lay.qdu]
    x_ref = p[lay.x_ref]
    cost = cs.SX(0)
    for j in range(config.horizon):
        u_j = u[NU * j : NU * (j + 1)]
        x = discrete_dynamics(x, u_j, config)
        cost += _weighted_sq(x_ref[NX * j : NX * (j + 1)] - x, qx)
        cost += _weighted_sq(u_ref - u_j, qu) + _weighted_sq(u_j - u_last, qdu)
        u_last = u_j
    return cost


def symbols(config: NmpcConfig) -> tuple[cs.SX, cs.SX]:
    """Symbolic decision vector u (3 N) and parameter vector p."""
    u = cs.SX.sym("u", NU * config.horizon)
    p = cs.SX.sym("p", ParamLayout(config.horizon).size)
    return u, p


def step_function(config: NmpcConfig) -> cs.Function:
    """Numeric x_{k+1} = f(x_k, u_k) of eq. (5) as a CasADi function."""
    x_sym = cs.SX.sym("x", NX)
    u_sym = cs.SX.sym("u", NU)
    return cs.Function("f", [x_sym, u_sym], [discrete_dynamics(x_sym, u_sym, config)])


def predict(
    x0: FloatArray, u_seq: FloatArray, config: NmpcConfig, f: cs.Function | None = None
) -> FloatArray:
    """Predicted states x_1..x_N (N, 8) of the model (5) for inputs u_seq (N, 3)."""
    step = f if f is not None else step_function(config)
    x = np.asarray(x0, dtype=np.float64)
    out = np.empty((len(u_seq), NX))
    for j, u_j in enumerate(u_seq):
        x = np.asarray(step(x, u_j)).reshape(-1)
        out[j] = x
    return out
