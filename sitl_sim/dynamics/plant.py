"""Vehicle dynamics of the simulator: the paper's model, eq. (4), over n vehicles at once.

State ``x = [px, py, pz, vx, vy, vz, roll, pitch]`` in the WORLD frame, ENU (x east,
y north, z up), metres, m/s and radians; yaw is held at 0. Input
``u = [thrust_mps2, roll_ref_rad, pitch_ref_rad]`` with the thrust mass-normalised (m/s^2).

Eq. (4) with ``R = R(psi=0, theta, phi) = Rz(0) Ry(theta) Rx(phi)``::

    p' = v
    v' = R (0, 0, T)^T + (0, 0, -g)^T - diag(Ax, Ay, Az) (v - w)
       = T (cos(phi) sin(theta), -sin(phi), cos(phi) cos(theta))^T - (0, 0, g)^T - A (v - w)
    phi'   = (K_phi   phi_ref   - phi)   / tau_phi
    theta' = (K_theta theta_ref - theta) / tau_theta

``w`` is the wind (world frame, m/s; zero unless given): the linear drag acts on the
velocity relative to the air, so a vehicle holding still in a wind w feels the force A w
(:mod:`sitl_sim.dynamics.disturbance` makes w, mean wind plus gusts).

Sign convention (ENU, yaw 0): a POSITIVE PITCH accelerates towards +x (east); a POSITIVE
ROLL accelerates towards -y (south).

The plant is integrated with classic RK4 at ``rate_hz`` (>= 100 Hz) on arrays of shape
``(n, 8)`` / ``(n, 3)`` so that many vehicles step at once, in compiled loops
(:mod:`sitl_sim.dynamics.plant_kernel`: numpy's call overhead dominates on a few vehicles).
Ground contact: z never goes below a per-vehicle ground height; a vehicle resting on the
ground with thrust below g stays put (landed).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from types import ModuleType

import numpy as np
import numpy.typing as npt

from sitl_sim.errors import ConfigError, RateMismatchError

FloatArray = npt.NDArray[np.float64]

NX = 8
"""Number of states: position (3), velocity (3), roll, pitch."""
NU = 3
"""Number of inputs: thrust (m/s^2), roll reference (rad), pitch reference (rad)."""

# Indices into the state and input vectors.
IX_P = slice(0, 3)
IX_V = slice(3, 6)
IX_Z = 2
IX_VZ = 5
IX_ROLL = 6
IX_PITCH = 7
IU_THRUST = 0
IU_ROLL = 1
IU_PITCH = 2

GRAVITY_MPS2 = 9.81
"""Gravitational acceleration g (m/s^2), the value of the paper's model."""
DRAG_PER_S = (0.1, 0.1, 0.2)
"""Linear drag coefficients (Ax, Ay, Az) of eq. (4), 1/s (values of shared/reference/nmpc.md)."""
ATTITUDE_TAU_S = 0.5
"""Time constant tau of the first-order roll and pitch inner loops, s (nmpc.md)."""
ATTITUDE_GAIN = 1.0
"""Gain K of the roll and pitch inner loops, dimensionless (nmpc.md)."""
MIN_PLANT_RATE_HZ = 100.0
"""Lowest accepted plant integration rate, Hz."""
GROUND_TOLERANCE_M = 1e-6
"""A vehicle within this height of its ground counts as resting on it, m."""


@dataclass(frozen=True)
class PlantParams:
    """Physical constants of eq. (4); defaults are the values nmpc.md timed."""

    gravity_mps2: float = GRAVITY_MPS2
    drag_x_per_s: float = DRAG_PER_S[0]
    drag_y_per_s: float = DRAG_PER_S[1]
    drag_z_per_s: float = DRAG_PER_S[2]
    roll_tau_s: float = ATTITUDE_TAU_S
    pitch_tau_s: float = ATTITUDE_TAU_S
    roll_gain: float = ATTITUDE_GAIN
    pitch_gain: float = ATTITUDE_GAIN

    @property
    def drag_per_s(self) -> tuple[float, float, float]:
        """(Ax, Ay, Az), 1/s."""
        return (self.drag_x_per_s, self.drag_y_per_s, self.drag_z_per_s)


def substeps(plant_rate_hz: float, control_rate_hz: float) -> int:
    """Plant periods per control period; raises RateMismatchError unless it is a whole number."""
    if plant_rate_hz <= 0.0 or control_rate_hz <= 0.0:
        raise RateMismatchError(f"rates must be positive: {plant_rate_hz}, {control_rate_hz}")
    ratio = plant_rate_hz / control_rate_hz
    count = round(ratio)
    if count < 1 or abs(ratio - count) > 1e-9 * max(1.0, ratio):
        raise RateMismatchError(
            f"control rate {control_rate_hz} Hz does not divide plant rate {plant_rate_hz} Hz"
        )
    return int(count)


@lru_cache(maxsize=64)
def param_vector(params: PlantParams) -> FloatArray:
    """The constants as the kernels take them (:mod:`sitl_sim.dynamics.plant_kernel`)."""
    return np.array(
        [
            params.gravity_mps2,
            *params.drag_per_s,
            params.roll_gain,
            params.roll_tau_s,
            params.pitch_gain,
            params.pitch_tau_s,
        ],
        dtype=np.float64,
    )


def kernels() -> ModuleType:
    """:mod:`sitl_sim.dynamics.plant_kernel`, imported on first use: numba's start-up is
    paid by the processes that integrate (the workers), not by every importer of the
    constants here (the simulator's parent process, the ground station's tests)."""
    from sitl_sim.dynamics import plant_kernel

    return plant_kernel


def _rows(a: FloatArray | None, n: int, width: int) -> FloatArray:
    """A fresh C-ordered, writable (n, width) copy: the one array type the kernels are
    compiled for (a read-only view would be another type, compiled again)."""
    if a is None:
        return np.zeros((n, width))
    return np.array(np.broadcast_to(np.asarray(a, dtype=np.float64), (n, width)), order="C")


def dynamics(
    x: FloatArray, u: FloatArray, params: PlantParams, wind_mps: FloatArray | None = None
) -> FloatArray:
    """Time derivative of eq. (4) for states (n, 8), inputs (n, 3), winds (n, 3) or None."""
    xs = np.array(x, dtype=np.float64, order="C")
    n = len(xs)
    out: FloatArray = kernels().deriv_rows(
        xs, _rows(u, n, NU), _rows(wind_mps, n, 3), param_vector(params)
    )
    return out


def rk4_step(
    x: FloatArray,
    u: FloatArray,
    params: PlantParams,
    dt_s: float,
    wind_mps: FloatArray | None = None,
) -> FloatArray:
    """One classic RK4 step of eq. (4) over dt_s with input and wind held (zero-order hold)."""
    xs = np.array(x, dtype=np.float64, order="C")
    n = len(xs)
    out: FloatArray = kernels().rk4_rows(
        xs, _rows(u, n, NU), _rows(wind_mps, n, 3), param_vector(params), float(dt_s)
    )
    return out


class Plant:
    """RK4 integrator of eq. (4) for n vehicles at once, with ground contact."""

    def __init__(self, params: PlantParams | None = None, rate_hz: float = 200.0) -> None:
        if rate_hz < MIN_PLANT_RATE_HZ:
            raise ConfigError(f"plant rate {rate_hz} Hz is below {MIN_PLANT_RATE_HZ} Hz")
        self.params = params if params is not None else PlantParams()
        self.rate_hz = float(rate_hz)
        self.dt_s = 1.0 / self.rate_hz

    def substeps_for(self, control_rate_hz: float) -> int:
        """Plant periods per control period (raises RateMismatchError on a mismatch)."""
        return substeps(self.rate_hz, control_rate_hz)

    def step(
        self,
        x: FloatArray,
        u: FloatArray,
        ground_z_m: FloatArray | float = 0.0,
        wind_mps: FloatArray | None = None,
        periods: int = 1,
    ) -> FloatArray:
        """State after ``periods`` plant periods for states (n, 8), inputs (n, 3), ground
        heights (n,) and winds (n, 3) (None: still air), input and wind held. A vehicle
        resting on the ground with thrust below g stays put (landed)."""
        xs = np.array(x, dtype=np.float64, order="C")
        n = len(xs)
        ground = _rows(np.asarray(ground_z_m, dtype=np.float64).reshape(-1, 1), n, 1)[:, 0]
        out: FloatArray = kernels().plant_steps(
            xs,
            _rows(u, n, NU),
            ground,
            _rows(wind_mps, n, 3),
            param_vector(self.params),
            self.dt_s,
            int(periods),
            GROUND_TOLERANCE_M,
        )
        return out

    def warm(self) -> None:
        """Load the compiled kernels now (numba's start-up, once per process; on the first
        run after an install or an edit, their compilation), rather than on the first
        period flown: a step of one hovering vehicle and a one-stage broadcast rollout."""
        u = hover_input(1, self.params)
        self.step(np.zeros((1, NX)), u, 0.0)
        kernels().rollout_positions(
            np.zeros((1, NX)), u[:, None, :].copy(), param_vector(self.params), self.dt_s, 1
        )

    def run(
        self, x: FloatArray, u: FloatArray, steps: int, ground_z_m: FloatArray | float = 0.0
    ) -> FloatArray:
        """State after ``steps`` plant periods with the input held."""
        return self.step(x, u, ground_z_m, periods=steps)


def hover_input(n: int, params: PlantParams | None = None) -> FloatArray:
    """Hover inputs (n, 3): thrust g, level attitude."""
    g = (params or PlantParams()).gravity_mps2
    u = np.zeros((n, NU))
    u[:, IU_THRUST] = g
    return u
