"""Wind and sensor models: seeded, reproducible, pure (time and an ``np.random.Generator`` are arguments).

Every random process here is an Ornstein–Uhlenbeck (first-order Gauss–Markov) process advanced with its
**exact** discretisation, so the statistics do not depend on the step::

    X(t + dt) = μ + (X(t) - μ) e^(-dt/τ) + σ sqrt(1 - e^(-2 dt/τ)) ξ,    ξ ~ N(0, 1)

with σ the stationary standard deviation and τ the correlation time (the autocorrelation is e^(-|Δt|/τ)).
Initial values are drawn from the stationary law, so a run has the same statistics from its first second.
A sigma of 0 gives exact values (the normal draws are still taken, so the random stream, and thus the other
processes' realisations, do not change when one sigma is switched off).

Wind (:class:`WindModel`): the speed is the mean plus a fleet-wide gust process plus an optional per-boat
local process, clipped at 0; the direction (ψ, where the wind blows **toward**, radians from East CCW) is the
mean plus a steady rotation rate plus a fleet-wide slow OU wander plus an optional per-boat local offset.

Sensors (:class:`SensorNoise`): GPS position error as an OU process per axis (a GPS error is correlated over
tens of seconds, not white); compass, vane and anemometer errors white; GPS velocity error white per axis
(it gives the noisy speed and course over ground; at low speed the course is then rightly erratic).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np
from numpy.typing import NDArray

from common.errors import InvalidArgumentError
from common.frames import wrap_pi_array_unchecked
from common.validate import check_fields, finite_array, finite_float

__all__ = [
    "SensorNoise",
    "SensorReadings",
    "SensorState",
    "Truth",
    "WindModel",
    "WindState",
    "ou_step",
]

Array = NDArray[np.float64]


def _non_negative(name: str, value: object) -> float:
    out = finite_float(name, value)
    if out < 0.0:
        raise InvalidArgumentError(name, f"must be >= 0, got {out!r}")
    return out


def _dt(dt_s: object) -> float:
    return _non_negative("dt_s", dt_s)


def _n(n_boats: object) -> int:
    if isinstance(n_boats, bool) or not isinstance(n_boats, int | np.integer) or int(n_boats) < 1:
        raise InvalidArgumentError("n_boats", f"must be an integer >= 1, got {n_boats!r}")
    return int(n_boats)


def ou_step(x: Array | float, *, mean: float, sigma: float, tau_s: float, dt_s: float, noise: Array | float) -> Array:
    """One exact step of an OU process: ``mean + (x - mean) e^(-dt/τ) + σ sqrt(1 - e^(-2dt/τ)) noise``.

    ``noise`` are standard normal draws of x's shape. ``tau_s = inf`` keeps x (a constant offset);
    ``tau_s = 0`` gives white noise (fresh stationary draws). Units are those of x, sigma and mean.
    Unvalidated: the callers in this module validate their fields once.
    """
    if tau_s == 0.0:
        return np.asarray(mean + sigma * np.asarray(noise), dtype=np.float64)
    decay = math.exp(-dt_s / tau_s)
    # -expm1(-2 dt/τ) = 1 - e^(-2 dt/τ) without cancellation for small dt.
    spread = sigma * math.sqrt(-math.expm1(-2.0 * dt_s / tau_s))
    return np.asarray(mean + (np.asarray(x) - mean) * decay + spread * np.asarray(noise), dtype=np.float64)


def _ou_scalar(x: float, sigma: float, tau_s: float, dt_s: float, noise: float) -> float:
    # ou_step with mean 0 on floats (math, not numpy: the fleet-wide processes advance at every step).
    decay = math.exp(-dt_s / tau_s)
    return x * decay + sigma * math.sqrt(-math.expm1(-2.0 * dt_s / tau_s)) * noise


# ------------------------------------------------------------------------------------------------- wind


@dataclass(frozen=True, slots=True)
class WindState:
    """The wind at time ``t_s`` for N boats: what the model integrates with.

    Attributes:
        t_s: time in seconds since the start of the run.
        speed_mps: (N,) true wind speed at each boat, >= 0.
        psi_rad: (N,) direction each boat's wind blows toward, radians from East CCW (unwrapped).
        gust_mps, wander_rad: the fleet-wide OU deviations of speed and direction (scalars).
        local_gust_mps, local_wander_rad: (N,) the per-boat deviations.
    """

    t_s: float
    speed_mps: Array
    psi_rad: Array
    gust_mps: float
    wander_rad: float
    local_gust_mps: Array
    local_wander_rad: Array


@dataclass(frozen=True, kw_only=True)
class WindModel:
    """The true wind: mean, gusts (OU on the speed), slow direction changes (OU wander plus a steady shift).

    Attributes:
        mean_speed_mps: mean true wind speed, >= 0.
        psi_rad: mean direction the wind blows toward at t = 0, radians from East CCW (the paper's ψ).
        gust_sigma_mps, gust_tau_s: stationary std and correlation time of the fleet-wide speed deviation.
        direction_sigma_deg, direction_tau_s: the same for the direction's slow wander.
        shift_radps: steady rotation of the mean direction, rad/s (> 0 backing, i.e. counter-clockwise).
        local_sigma_mps, local_tau_s: per-boat speed deviation (independent between boats; 0 = off).
        local_direction_sigma_deg, local_direction_tau_s: per-boat direction deviation (0 = off).

    Raises:
        InvalidArgumentError: naming the field, for a non-finite value, a negative sigma or speed, or a
            correlation time that is not > 0.
    """

    mean_speed_mps: float = 5.0
    psi_rad: float = 0.0
    gust_sigma_mps: float = 0.0
    gust_tau_s: float = 30.0
    direction_sigma_deg: float = 0.0
    direction_tau_s: float = 600.0
    shift_radps: float = 0.0
    local_sigma_mps: float = 0.0
    local_tau_s: float = 60.0
    local_direction_sigma_deg: float = 0.0
    local_direction_tau_s: float = 600.0

    def __post_init__(self) -> None:
        names = [f.name for f in fields(self) if f.name not in {"psi_rad", "shift_radps"}]
        check_fields(
            self,
            positive=[n for n in names if n.endswith("_tau_s")],
            non_negative=[n for n in names if not n.endswith("_tau_s")],
            finite=("psi_rad", "shift_radps"),
            store=True,
        )

    def _compose(self, t_s: float, gust: float, wander: float, local_gust: Array, local_wander: Array) -> WindState:
        speed = np.maximum(self.mean_speed_mps + gust + local_gust, 0.0)
        psi = self.psi_rad + self.shift_radps * t_s + wander + local_wander
        return WindState(t_s, speed, psi, gust, wander, local_gust, local_wander)

    def initial(self, n_boats: int, rng: np.random.Generator, *, t_s: float = 0.0) -> WindState:
        """The wind at ``t_s`` for ``n_boats`` boats, each process drawn from its stationary law."""
        n = _n(n_boats)
        t = finite_float("t_s", t_s)
        g = rng.standard_normal(2)
        lg = rng.standard_normal(n) if self.local_sigma_mps > 0.0 else np.zeros(n)
        lw = rng.standard_normal(n) if self.local_direction_sigma_deg > 0.0 else np.zeros(n)
        return self._compose(
            t,
            self.gust_sigma_mps * float(g[0]),
            math.radians(self.direction_sigma_deg) * float(g[1]),
            self.local_sigma_mps * lg,
            math.radians(self.local_direction_sigma_deg) * lw,
        )

    def advance(self, state: WindState, dt_s: float, rng: np.random.Generator) -> WindState:
        """The wind ``dt_s`` seconds after ``state`` (exact OU steps; any dt_s >= 0)."""
        dt = _dt(dt_s)
        n = state.speed_mps.shape[0]
        g = rng.standard_normal(2)
        g0, g1 = (float(x) for x in g)
        gust = _ou_scalar(state.gust_mps, self.gust_sigma_mps, self.gust_tau_s, dt, g0)
        wander = _ou_scalar(state.wander_rad, math.radians(self.direction_sigma_deg), self.direction_tau_s, dt, g1)
        # Per-boat draws only when switched on: N normals per step would dominate a 10,000-boat fleet.
        local_gust = state.local_gust_mps
        if self.local_sigma_mps > 0.0:
            draws = rng.standard_normal(n)
            local_gust = ou_step(
                local_gust, mean=0.0, sigma=self.local_sigma_mps, tau_s=self.local_tau_s, dt_s=dt, noise=draws
            )
        local_wander = state.local_wander_rad
        if self.local_direction_sigma_deg > 0.0:
            sigma = math.radians(self.local_direction_sigma_deg)
            draws = rng.standard_normal(n)
            local_wander = ou_step(
                local_wander, mean=0.0, sigma=sigma, tau_s=self.local_direction_tau_s, dt_s=dt, noise=draws
            )
        return self._compose(state.t_s + dt, gust, wander, local_gust, local_wander)


# ---------------------------------------------------------------------------------------------- sensors


@dataclass(frozen=True, slots=True)
class Truth:
    """The exact quantities the sensors observe, arrays of shape (N,) in the paper's frame.

    ``vx_mps``/``vy_mps`` the velocity over ground (East, North), ``psi_rad`` the true wind's direction
    (toward), ``theta_rad`` the heading.
    """

    x_m: Array
    y_m: Array
    theta_rad: Array
    vx_mps: Array
    vy_mps: Array
    wind_speed_mps: Array
    psi_rad: Array


@dataclass(frozen=True, slots=True)
class SensorReadings:
    """Noisy sensor values of N boats, arrays of shape (N,), in the paper's frame (local ENU metres, radians
    from East CCW, ψ the direction the wind blows toward).

    ``x_m``/``y_m`` the GPS fix; ``theta_rad`` the compass in (-π, π]; ``psi_rad`` in (-π, π] and
    ``wind_speed_mps`` (>= 0) from the vane and anemometer (the true wind, as the paper's sensor gives it);
    ``vx_mps``/``vy_mps`` the GPS velocity over ground, ``sog_mps`` its norm and ``cog_rad`` its angle in
    (-π, π] (0 when the velocity is exactly zero).
    """

    x_m: Array
    y_m: Array
    theta_rad: Array
    psi_rad: Array
    wind_speed_mps: Array
    vx_mps: Array
    vy_mps: Array
    sog_mps: Array
    cog_rad: Array


@dataclass(frozen=True, slots=True)
class SensorState:
    """The correlated part of the sensor errors: the GPS position error (N, 2) in metres at ``t_s``."""

    t_s: float
    gps_error_m: Array


@dataclass(frozen=True, kw_only=True)
class SensorNoise:
    """Sensor error levels (standard deviations); every 0 means exact readings.

    Attributes:
        gps_sigma_m: stationary std of the GPS position error per axis, metres (a few metres for a GPS).
        gps_tau_s: its correlation time, seconds (0 = white noise).
        compass_sigma_deg: white compass error, degrees.
        vane_sigma_deg: white wind-direction error, degrees.
        anemometer_sigma_mps: white wind-speed error, m/s (readings are clipped at 0).
        velocity_sigma_mps: white GPS velocity error per axis, m/s (feeds sog and cog).

    Raises:
        InvalidArgumentError: naming the field, for a negative or non-finite value.
    """

    gps_sigma_m: float = 0.0
    gps_tau_s: float = 60.0
    compass_sigma_deg: float = 0.0
    vane_sigma_deg: float = 0.0
    anemometer_sigma_mps: float = 0.0
    velocity_sigma_mps: float = 0.0

    def __post_init__(self) -> None:
        check_fields(self, non_negative=[f.name for f in fields(self)], store=True)

    def initial(self, n_boats: int, rng: np.random.Generator, *, t_s: float = 0.0) -> SensorState:
        """The GPS error at ``t_s`` for ``n_boats`` boats, drawn from its stationary law."""
        n = _n(n_boats)
        return SensorState(finite_float("t_s", t_s), self.gps_sigma_m * rng.standard_normal((n, 2)))

    def advance(self, state: SensorState, t_s: float, rng: np.random.Generator) -> SensorState:
        """The GPS error at time ``t_s`` (>= ``state.t_s``), an exact OU step over the elapsed time."""
        t = finite_float("t_s", t_s)
        if t < state.t_s:
            raise InvalidArgumentError("t_s", f"must not go back in time ({t!r} < {state.t_s!r})")
        draws = rng.standard_normal(state.gps_error_m.shape)
        error = ou_step(
            state.gps_error_m, mean=0.0, sigma=self.gps_sigma_m, tau_s=self.gps_tau_s, dt_s=t - state.t_s, noise=draws
        )
        return SensorState(t, error)

    def measure(
        self, truth: Truth, state: SensorState, t_s: float, rng: np.random.Generator, *, check: bool = True
    ) -> tuple[SensorReadings, SensorState]:
        """Readings of the sensors at time ``t_s`` and the advanced error state.

        ``check=False`` skips the validation of ``truth`` (for a caller whose truth is its own exact state).

        Raises:
            InvalidArgumentError: ``t_s`` before ``state.t_s``, or a truth array of the wrong shape or not finite.
        """
        n = state.gps_error_m.shape[0]
        if check:
            arrays = {f: finite_array(f"truth.{f}", getattr(truth, f)) for f in Truth.__dataclass_fields__}
            for name, arr in arrays.items():
                if arr.shape != (n,):
                    raise InvalidArgumentError(f"truth.{name}", f"expected shape ({n},), got {arr.shape}")
        else:
            arrays = {f: getattr(truth, f) for f in Truth.__dataclass_fields__}
        new_state = self.advance(state, t_s, rng)
        white = rng.standard_normal((5, n))
        vx = arrays["vx_mps"] + self.velocity_sigma_mps * white[3]
        vy = arrays["vy_mps"] + self.velocity_sigma_mps * white[4]
        readings = SensorReadings(
            x_m=arrays["x_m"] + new_state.gps_error_m[:, 0],
            y_m=arrays["y_m"] + new_state.gps_error_m[:, 1],
            theta_rad=wrap_pi_array_unchecked(arrays["theta_rad"] + math.radians(self.compass_sigma_deg) * white[0]),
            psi_rad=wrap_pi_array_unchecked(arrays["psi_rad"] + math.radians(self.vane_sigma_deg) * white[1]),
            wind_speed_mps=np.maximum(arrays["wind_speed_mps"] + self.anemometer_sigma_mps * white[2], 0.0),
            vx_mps=vx,
            vy_mps=vy,
            sog_mps=np.hypot(vx, vy),
            cog_rad=wrap_pi_array_unchecked(np.arctan2(vy, vx)),
        )
        return readings, new_state
