"""A fleet of N sailboats in one wind, with noisy sensors: the world that the controllers sail in.

:class:`FleetSimulation` holds the exact state of N boats (:mod:`common.sailboat`, local ENU frame in metres
around an origin chosen by the caller: x East, y North), the wind (:class:`common.environment.WindModel`) and
the sensor error processes (:class:`common.environment.SensorNoise`), all driven by one
``np.random.Generator`` passed in. Time is simulation seconds, advanced only by :meth:`FleetSimulation.step`.

Step. ``step(dt_s, rudder, sail_max)`` holds the actuators over ``dt_s`` and cuts it into equal internal
steps of at most ``max_step_s`` (default :data:`common.sailboat.DEFAULT_MAX_STEP_S` = 0.1 s, see there why).
The wind is held over equal chunks of at most :data:`WIND_HOLD_S` (1 s; one chunk for the usual 0.1 s step),
sampled at the start of each chunk and advanced by an exact OU step after it, so a long ``dt_s`` still sees
the gusts. The boom side is carried from step to step so that a
boat running dead downwind keeps its boom where it was (``common.sailboat`` explains the sign(0) rule). The
heading in the state is wrapped to (-π, π] after every step (the dynamics depend on it only through cos and
sin).

Reproducibility: the same seed, the same sequence of ``step`` calls (same dt_s) and ``readings`` calls give the
same numbers; the random stream is consumed in a fixed order (wind per internal step, sensors per reading).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from common import sailboat
from common.environment import SensorNoise, SensorReadings, SensorState, Truth, WindModel, WindState
from common.errors import InvalidArgumentError
from common.frames import wrap_pi_array_unchecked
from common.sailboat import THETA, BoatParams, V, X, Y
from common.validate import finite_array, finite_float

__all__ = ["WIND_HOLD_S", "FleetSimulation"]

# Longest time over which the wind is held constant inside one step, seconds. The wind's processes have
# correlation times of tens of seconds (gusts 20-30 s, wander minutes): holding it for a second changes
# nothing measurable, and it lets the model fold the wind into its per-step coefficients once per second
# instead of once per 0.1 s integration step.
WIND_HOLD_S = 1.0

Array = NDArray[np.float64]


class FleetSimulation:
    """N boats, their wind and their sensors.

    Args:
        n_boats: number of boats, >= 1.
        params: one :class:`BoatParams` for every boat, or a sequence of N (boats with equal parameters are
            integrated together).
        wind: the wind model.
        noise: the sensor error levels.
        rng: the only source of randomness.
        state: initial exact state (N, 5) (columns :data:`common.sailboat.STATE_COLUMNS`); default all zeros
            (every boat at the origin, heading East, at rest).
        t_s: initial simulation time, seconds.
        max_step_s: largest internal integration step, seconds (> 0).

    Raises:
        InvalidArgumentError: naming the argument, for a bad count, shape, value or parameter sequence.
    """

    def __init__(
        self,
        n_boats: int,
        params: BoatParams | Sequence[BoatParams],
        wind: WindModel,
        noise: SensorNoise,
        rng: np.random.Generator,
        *,
        state: Any = None,
        t_s: float = 0.0,
        max_step_s: float = sailboat.DEFAULT_MAX_STEP_S,
    ) -> None:
        if isinstance(n_boats, bool) or not isinstance(n_boats, int | np.integer) or int(n_boats) < 1:
            raise InvalidArgumentError("n_boats", f"must be an integer >= 1, got {n_boats!r}")
        n = int(n_boats)
        if not isinstance(wind, WindModel):
            raise InvalidArgumentError("wind", f"expected a WindModel, got {type(wind).__name__}")
        if not isinstance(noise, SensorNoise):
            raise InvalidArgumentError("noise", f"expected a SensorNoise, got {type(noise).__name__}")
        if not isinstance(rng, np.random.Generator):
            raise InvalidArgumentError("rng", f"expected a numpy.random.Generator, got {type(rng).__name__}")
        self._groups = self._group(params, n)
        self._params: tuple[BoatParams, ...] = (
            (params,) * n if isinstance(params, BoatParams) else tuple(params)  # checked by _group
        )
        self._drift = np.array([p.drift for p in self._params])
        h = finite_float("max_step_s", max_step_s)
        if h <= 0.0:
            raise InvalidArgumentError("max_step_s", f"must be > 0, got {h!r}")
        self._max_step_s = h
        self._n = n
        self._t_s = finite_float("t_s", t_s)
        self._state = self._check_state(np.zeros((n, 5)) if state is None else state)
        self._wind = wind
        self._uniform_wind = wind.local_sigma_mps == 0.0 and wind.local_direction_sigma_deg == 0.0
        self._noise = noise
        self._rng = rng
        self._wind_state: WindState = wind.initial(n, rng, t_s=self._t_s)
        self._sensor_state: SensorState = noise.initial(n, rng, t_s=self._t_s)
        self._boom_side = sailboat.boom_side(self._state, self._wind_state.speed_mps, self._wind_state.psi_rad)
        # Scratch arrays of the integrator, reused at every step (one group: all boats share parameters).
        self._workspace = sailboat.Workspace(n) if len(self._groups) == 1 else None

    # ------------------------------------------------------------------------------------------ helpers

    @staticmethod
    def _group(params: BoatParams | Sequence[BoatParams], n: int) -> list[tuple[BoatParams, Array | None]]:
        if isinstance(params, BoatParams):
            return [(params, None)]
        try:
            items = list(params)
        except TypeError:
            raise InvalidArgumentError("params", "expected a BoatParams or a sequence of N BoatParams") from None
        if len(items) != n:
            raise InvalidArgumentError("params", f"expected {n} BoatParams, got {len(items)}")
        index: dict[BoatParams, list[int]] = {}
        for i, p in enumerate(items):
            if not isinstance(p, BoatParams):
                raise InvalidArgumentError(f"params[{i}]", f"expected a BoatParams, got {type(p).__name__}")
            index.setdefault(p, []).append(i)
        if len(index) == 1:
            return [(items[0], None)]
        return [(p, np.array(ix)) for p, ix in index.items()]

    def _check_state(self, value: Any) -> Array:
        arr = finite_array("state", value, last_dims=(5,))
        if arr.shape != (self._n, 5):
            raise InvalidArgumentError("state", f"expected shape ({self._n}, 5), got {arr.shape}")
        out = arr.astype(np.float64, copy=True)
        out[:, THETA] = wrap_pi_array_unchecked(out[:, THETA])
        return out

    # ------------------------------------------------------------------------------------------- public

    @property
    def n_boats(self) -> int:
        """Number of boats."""
        return self._n

    @property
    def params(self) -> tuple[BoatParams, ...]:
        """The model coefficients of each boat."""
        return self._params

    @property
    def t_s(self) -> float:
        """Simulation time, seconds."""
        return self._t_s

    @property
    def state(self) -> Array:
        """A copy of the exact state, shape (N, 5): x_m, y_m (ENU), theta_rad in (-π, π], v_mps, omega_radps."""
        return self._state.copy()

    @state.setter
    def state(self, value: Any) -> None:
        """Replace the exact state (e.g. to place boats); raises InvalidArgumentError for a bad array."""
        self._state = self._check_state(value)
        self._boom_side = sailboat.boom_side(
            self._state, self._wind_state.speed_mps, self._wind_state.psi_rad, self._boom_side
        )

    @property
    def wind_state(self) -> WindState:
        """The wind now (speed and direction per boat, and its random processes)."""
        return self._wind_state

    def true_wind(self) -> tuple[Array, Array]:
        """The exact true wind now: (speed m/s, ψ radians toward which it blows, in (-π, π]), each (N,)."""
        return self._wind_state.speed_mps.copy(), wrap_pi_array_unchecked(self._wind_state.psi_rad)

    def ground_velocity_mps(self) -> tuple[Array, Array]:
        """The exact velocity over ground (East, North) in m/s, each (N,): ``v (cos θ, sin θ)`` plus the drift."""
        s = self._state
        a, psi = self._wind_state.speed_mps, self._wind_state.psi_rad
        drift = self._drift * a
        return (
            s[:, V] * np.cos(s[:, THETA]) + drift * np.cos(psi),
            s[:, V] * np.sin(s[:, THETA]) + drift * np.sin(psi),
        )

    @property
    def boom_side(self) -> Array:
        """The side of each boat's boom (+1 starboard, -1 port), carried between steps."""
        return self._boom_side.copy()

    def step(self, dt_s: float, rudder_rad: Any, sail_max_rad: Any) -> None:
        """Advance every boat by ``dt_s`` seconds (>= 0) with these actuators held (scalars or shape (N,)).

        Raises:
            InvalidArgumentError: naming the argument, for a negative or non-finite dt_s or a bad actuator
                (rudder beyond ±π/2, sail_max outside [0, π/2]); nothing is changed then.
        """
        dt = finite_float("dt_s", dt_s)
        if dt < 0.0:
            raise InvalidArgumentError("dt_s", f"must be >= 0, got {dt!r}")
        rudder, sail = sailboat.check_actuators(rudder_rad, sail_max_rad, self._n)
        if dt == 0.0:
            return
        # The wind is held over chunks of at most WIND_HOLD_S and advanced between them (module docstring).
        chunks = max(1, math.ceil(dt / WIND_HOLD_S - 1e-9))
        chunk_s = dt / chunks
        state = self._state
        t_end = self._t_s + dt
        for _ in range(chunks):
            wind = self._wind_state
            speed: Array | float = wind.speed_mps
            psi: Array | float = wind.psi_rad
            if self._uniform_wind:  # scalars: the model computes their trigonometry once, not N times
                speed, psi = float(wind.speed_mps[0]), float(wind.psi_rad[0])
            if len(self._groups) == 1:
                state = sailboat.step_unchecked(
                    state,
                    rudder,
                    sail,
                    speed,
                    psi,
                    chunk_s,
                    self._groups[0][0],
                    boom_side=self._boom_side,
                    max_step_s=self._max_step_s,
                    workspace=self._workspace,
                )
            else:
                out = np.empty_like(state)
                for p, ix in self._groups:
                    assert ix is not None
                    out[ix] = sailboat.step_unchecked(
                        state[ix],
                        rudder[ix],
                        sail[ix],
                        speed if self._uniform_wind else wind.speed_mps[ix],
                        psi if self._uniform_wind else wind.psi_rad[ix],
                        chunk_s,
                        p,
                        boom_side=self._boom_side[ix],
                        max_step_s=self._max_step_s,
                    )
                state = out
            self._wind_state = self._wind.advance(wind, chunk_s, self._rng)
        # One addition per step (not one per internal step): fewer rounding errors in the clock.
        self._t_s = t_end
        state[:, THETA] = wrap_pi_array_unchecked(state[:, THETA])
        self._state = state
        # The leeward side where the apparent wind has a side (w_y = a sin(ψ - θ) != 0), else the previous one.
        wy = self._wind_state.speed_mps * np.sin(self._wind_state.psi_rad - state[:, THETA])
        self._boom_side = np.where(wy > 0.0, -1.0, np.where(wy < 0.0, 1.0, self._boom_side))

    def truth(self) -> Truth:
        """The exact quantities the sensors observe now (arrays of shape (N,))."""
        s = self._state
        vx, vy = self.ground_velocity_mps()
        speed, psi = self.true_wind()
        return Truth(
            x_m=s[:, X].copy(),
            y_m=s[:, Y].copy(),
            theta_rad=s[:, THETA].copy(),
            vx_mps=vx,
            vy_mps=vy,
            wind_speed_mps=speed,
            psi_rad=psi,
        )

    def readings(self) -> SensorReadings:
        """Noisy sensor values of every boat now, in the paper's frame (ENU metres, radians from East CCW).

        Each call draws fresh white noise and advances the correlated GPS error to the current time.
        """
        readings, self._sensor_state = self._noise.measure(
            self.truth(), self._sensor_state, self._t_s, self._rng, check=False
        )
        return readings
