"""Small signal filters for measurements fed to decisions. Pure: time is passed in.

:class:`WindFilter` smooths a wind vane. Why: the controller decides its tack from the wind direction
(Steps 5-7), and a raw 10 Hz vane sample (5 degrees of noise in the demo's scenario) lets one noisy sample
flip a decision that the tack guard then holds for 10 s; the traffic service, likewise, boxes a boat's next
ten minutes from the wind it reports. Real wind shifts are slow (minutes), so a few seconds of smoothing cost
nothing and cut the noise by the square root of the number of samples averaged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from common.errors import InvalidArgumentError
from common.validate import check_fields, finite_float

__all__ = ["WindFilter"]


@dataclass
class WindFilter:
    """Exponential moving average of the wind *vector* direction (a unit vector, so 359 and 1 degrees average
    to 0, not 180) and of its speed, with time constant ``tau_s`` seconds.

    :meth:`update` takes the sample's time ``t_s`` (seconds, any time base), ``psi_rad`` (direction the wind
    blows toward, paper frame) and ``speed_mps``, and returns the filtered ``(psi_rad, speed_mps)``. The first
    sample, a sample after a gap of more than ``reset_after_s`` and a sample dated before the previous one (a
    restarted simulation) start the filter afresh. Samples at the same time are averaged with weight 1/10
    (a burst of frames is not lost, but cannot swing the estimate).

    Raises:
        InvalidArgumentError: a non-finite sample, a negative speed, or ``tau_s <= 0``.
    """

    tau_s: float = 5.0
    reset_after_s: float = 60.0
    _cx: float = 0.0
    _cy: float = 0.0
    _speed: float = 0.0
    _t: float | None = None

    def __post_init__(self) -> None:
        check_fields(self, positive=("tau_s",))

    @property
    def psi_rad(self) -> float | None:
        """The filtered direction, or None before the first sample."""
        return None if self._t is None else math.atan2(self._cy, self._cx)

    @property
    def speed_mps(self) -> float | None:
        """The filtered speed, or None before the first sample."""
        return None if self._t is None else self._speed

    def update(self, t_s: float, psi_rad: float, speed_mps: float) -> tuple[float, float]:
        """Take one sample; returns the filtered ``(psi_rad, speed_mps)`` (see the class)."""
        t = finite_float("t_s", t_s)
        psi = finite_float("psi_rad", psi_rad)
        speed = finite_float("speed_mps", speed_mps)
        if speed < 0:
            raise InvalidArgumentError("speed_mps", f"must be >= 0, got {speed!r}")
        cx, cy = math.cos(psi), math.sin(psi)
        last = self._t
        if last is None or t < last or t - last > self.reset_after_s:
            self._cx, self._cy, self._speed = cx, cy, speed
        else:
            dt = t - last
            alpha = 0.1 if dt == 0.0 else -math.expm1(-dt / self.tau_s)
            self._cx += alpha * (cx - self._cx)
            self._cy += alpha * (cy - self._cy)
            self._speed += alpha * (speed - self._speed)
            if math.hypot(self._cx, self._cy) < 1e-9:  # opposite samples cancelled out: take the new one
                self._cx, self._cy = cx, cy
        self._t = t
        return math.atan2(self._cy, self._cx), self._speed
