"""The simulator's step logic mapped to wire messages; unit-testable without a bus or a clock.

One :class:`SimCore` holds the fleet model (:class:`common.simulation.FleetSimulation`: N boats of the
5-state model with the scenario's wind (gusts, wander) and sensor noise, one seeded generator), the background
traffic, the latest actuator command of every boat and the AIS schedules. Each :meth:`SimCore.tick` advances
simulation time by one sensor period (``1 / sensor_rate_hz``) and returns what the service must publish: one
encoded SensorFrame per boat, the AIS sentences that fell due, and the truth snapshot once per ``truth_period_s``.

Frames. The model works in the scenario's local plane: x East, y North in metres, the azimuthal-equidistant
projection at the scenario origin (:func:`common.geodesy.enu_from_lonlat`), angles from the grid East. On the
wire, positions are lat/lon (:func:`common.geodesy.lonlat_from_enu`) and directions are compass degrees from
the *true* North at the boat. The two Norths differ by the meridian convergence gamma (the grid angle of the
local North minus pi/2; 0.05 deg at 5 km from the origin at 48 deg N, growing linearly with distance), so every
direction is converted as ``compass = theta_to_compass_deg(theta_grid - gamma)`` (and the wind likewise), with
gamma measured numerically by projecting a point 1e-6 rad North of each boat (refreshed every simulated second
for the boats: it changes by ~2e-7 rad per metre travelled). All angle conversions go through :mod:`common.frames`.

Time. Messages carry simulation time ``t`` in seconds from the start of the run (t = 0 at start); AIS
sentences carry its second of the minute. The boats' staleness logic therefore sees frames dated in
simulation seconds, whatever the speed factor.

Commands. The latest valid :class:`common.messages.ActuatorCommand` of each boat is applied until a newer one
arrives. A command is *stale* once it is older than ``command_timeout_s`` of simulation time **and**
``command_timeout_s / speed`` of wall time (the wall clause keeps a catch-up burst, in which simulation time
runs ahead of the wall clock, from flagging commands the boats had no chance to renew). A boat with no command
yet, or a stale one, gets the fail-safe: rudder 0 and the sail eased (``sail_max = pi/2``). Bad commands
(undecodable JSON, schema violations incl. NaN and out-of-range, a ``boat_id`` that does not match the key,
an unknown boat) are counted by kind and dropped; they never raise.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from common import frames
from common.ais.encode import SHIP_TYPE_CARGO, SHIP_TYPE_SAILING, AisSchedule, NmeaEncoder, VesselFix, VesselIdentity
from common.encounters import EncounterParams, EncounterTracker, Fleet, to_event
from common.errors import MessageError
from common.geodesy import enu_from_lonlat, lonlat_from_enu
from common.messages import ActuatorCommand, SensorFrame, SimTruth, TruthBoat, TruthTraffic, decode
from common.scenario import GeoPoint, OffsetPoint, Scenario
from common.simtraffic import TrafficFleet, TrafficVessel
from common.validate import check_fields

__all__ = [
    "FAILSAFE_RUDDER_RAD",
    "FAILSAFE_SAIL_MAX_RAD",
    "CoreOptions",
    "CounterSink",
    "FleetModel",
    "ModelFactory",
    "Readings",
    "ReadingsLike",
    "SimCore",
    "TickOutput",
    "point_xy_m",
]

Array = NDArray[np.float64]

FAILSAFE_RUDDER_RAD = 0.0
FAILSAFE_SAIL_MAX_RAD = math.pi / 2  # sheet fully eased: the sail weathervanes, little drive
_NORTH_STEP_RAD = 1e-6  # ~6.4 m: small enough for a local derivative, far above rounding
_MAX_SOG_MPS = 60.0  # SensorFrame's upper bound; the model never gets near it


class ReadingsLike(Protocol):
    """The sensor readings the core uses (:class:`common.environment.SensorReadings` has them)."""

    @property
    def x_m(self) -> Array: ...
    @property
    def y_m(self) -> Array: ...
    @property
    def theta_rad(self) -> Array: ...
    @property
    def psi_rad(self) -> Array: ...
    @property
    def wind_speed_mps(self) -> Array: ...
    @property
    def vx_mps(self) -> Array: ...
    @property
    def vy_mps(self) -> Array: ...


@dataclass(frozen=True, slots=True)
class Readings:
    """What the boats' sensors read now, arrays of shape (N,), in the model's frame (grid East, CCW).

    ``x_m``/``y_m`` the GPS fix, ``theta_rad`` the compass, ``psi_rad``/``wind_speed_mps`` the vane and
    anemometer (true wind, direction it blows toward), ``vx_mps``/``vy_mps`` the GPS velocity over ground.
    """

    x_m: Array
    y_m: Array
    theta_rad: Array
    psi_rad: Array
    wind_speed_mps: Array
    vx_mps: Array
    vy_mps: Array


class FleetModel(Protocol):
    """What the core needs of the fleet model (an adapter over common.simulation.FleetSimulation)."""

    @property
    def state(self) -> Array:
        """(N, 5) exact state: x_m, y_m, theta_rad, v_mps, omega_radps."""
        ...

    def step(self, dt_s: float, rudder_rad: Array, sail_max_rad: Array) -> None:
        """Advance ``dt_s`` seconds with these actuators (arrays of shape (N,))."""
        ...

    def readings(self) -> ReadingsLike:
        """Noisy sensor readings now."""
        ...

    def ground_velocity_mps(self) -> tuple[Array, Array]:
        """Exact velocity over ground (East, North), each (N,)."""
        ...

    def true_wind(self) -> tuple[Array, Array]:
        """Exact true wind now: (speed m/s, psi rad), each (N,) or scalar-broadcastable."""
        ...


ModelFactory = Callable[[Scenario, Array, Array, Array, int], FleetModel]


class CounterSink(Protocol):
    """Where bad input is counted (:class:`services.runtime.Counters` satisfies it)."""

    def count(self, kind: str, detail: str = "") -> int: ...


class _NullCounters:
    def __init__(self) -> None:
        self.counts: dict[str, int] = {}

    def count(self, kind: str, detail: str = "") -> int:
        self.counts[kind] = self.counts.get(kind, 0) + 1
        return self.counts[kind]


@dataclass(frozen=True, kw_only=True)
class CoreOptions:
    """Tunables of the core. Times in seconds of simulation time unless named ``_wall``."""

    command_timeout_s: float = 2.0
    speed: float = 1.0  # only for the wall clause of command staleness
    truth_period_s: float = 1.0
    #: Encounter events from the exact positions (None: none computed), sampled every ``encounter_period_s``
    #: (every tick when it is at most one tick). Between two samples the CPA is that of the chords of the two
    #: tracks (common.encounters.segment_cpa): at 1 s a boat at 3 m/s turning 10 deg/s leaves its chord by
    #: under 7 cm, while a tracker update is cheap for the demo's five boats and dear for 1,000 (docs/benchmarks.md,
    #: "From the notes: encounter events").
    encounters: EncounterParams | None = field(default_factory=EncounterParams)
    encounter_period_s: float = 1.0

    def __post_init__(self) -> None:
        # speed may be +inf, an unpaced run: the wall clause of command staleness then always holds (timeout 0 s).
        check_fields(
            self, positive=("command_timeout_s", "truth_period_s", "encounter_period_s", "speed"), allow_inf=("speed",)
        )


@dataclass(frozen=True, slots=True)
class TickOutput:
    """What one tick produced: encoded SensorFrames by boat id, NMEA sentences, and maybe a truth payload."""

    t_s: float
    sensors: list[tuple[str, bytes]]
    nmea: list[str]
    truth: bytes | None
    encounters: tuple[bytes, ...] = ()  # encoded EncounterEvents (source "sim") that ended this tick


def point_xy_m(point: GeoPoint | OffsetPoint, origin: GeoPoint) -> tuple[float, float]:
    """A scenario point in the local plane (metres East, North of ``origin``)."""
    if isinstance(point, OffsetPoint):
        return point.east_m, point.north_m
    o = (math.radians(origin.lon_deg), math.radians(origin.lat_deg))
    p = (math.radians(point.lon_deg), math.radians(point.lat_deg))
    xy = enu_from_lonlat(o, p)
    return float(xy[0]), float(xy[1])


@dataclass
class _Latest:
    rudder_rad: float
    sail_max_rad: float
    sim_s: float
    wall_s: float


class SimCore:
    """The simulated world of one scenario.

    Args:
        scenario: the validated scenario.
        seed: overrides ``scenario.seed`` (same seed, same commands -> same frames).
        options: timeouts and periods.
        counters: where bad commands are counted (default: an internal tally, see :attr:`bad_counts`).
        model_factory: builds the fleet model from (scenario, start xy (N, 2), start theta (N,), start speed (N,),
            seed); default: FleetSimulation. Tests pass a stub.

    Raises:
        InvalidArgumentError: a boat id that is not a valid key chunk (common.keys.check_id).
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        seed: int | None = None,
        options: CoreOptions | None = None,
        counters: CounterSink | None = None,
        model_factory: ModelFactory | None = None,
    ) -> None:
        from common.keys import check_id

        self.scenario = scenario
        self.options = options or CoreOptions()
        self._counters: CounterSink = counters if counters is not None else _NullCounters()
        self.seed = scenario.seed if seed is None else seed
        self.tick_s = 1.0 / scenario.sensor_rate_hz
        self.boat_ids: tuple[str, ...] = tuple(check_id("boats[].id", b.id) for b in scenario.boats)
        self._index = {b: i for i, b in enumerate(self.boat_ids)}
        self._origin = (math.radians(scenario.origin.lon_deg), math.radians(scenario.origin.lat_deg))
        n = len(self.boat_ids)

        start = np.array([point_xy_m(b.start.at, scenario.origin) for b in scenario.boats], dtype=np.float64)
        gamma0 = self._convergence_rad(start)
        theta0 = np.array([frames.compass_deg_to_theta(b.start.heading_deg) for b in scenario.boats]) + gamma0
        speed0 = np.array([b.start.speed_mps for b in scenario.boats], dtype=np.float64)
        factory = model_factory if model_factory is not None else _build_model
        self.model: FleetModel = factory(scenario, start, theta0, speed0, self.seed)

        self._latest: list[_Latest | None] = [None] * n
        self._applied_rudder: Array = np.zeros(n)
        self._applied_sail: Array = np.full(n, FAILSAFE_SAIL_MAX_RAD)
        self._command_state: list[Literal["fresh", "none", "stale"]] = ["none"] * n
        self.commands_applied = 0
        self.commands_received = 0  # accepted by on_command (the boats' answers that reached the simulator)

        self.traffic = TrafficFleet(
            [
                TrafficVessel(
                    mmsi=t.mmsi,
                    name=t.name,
                    start_xy_m=point_xy_m(t.start, scenario.origin),
                    cog_deg=t.cog_deg,
                    sog_mps=t.sog_mps,
                    ais_class=t.ais_class,
                    length_m=t.length_m,
                    beam_m=t.beam_m,
                )
                for t in scenario.traffic
            ]
        )
        ais = scenario.ais
        self._fleet_ais = [i for i, b in enumerate(scenario.boats) if b.mmsi is not None]
        self._fleet_ident = [
            VesselIdentity(
                mmsi=int(b.mmsi),
                name=b.id,
                ais_class="B",
                length_m=b.length_m,
                beam_m=b.beam_m,
                ship_type=SHIP_TYPE_SAILING,
            )
            for b in scenario.boats
            if b.mmsi is not None
        ]
        self._traffic_ident = [
            VesselIdentity(
                mmsi=v.mmsi,
                name=v.name,
                ais_class=v.ais_class,
                length_m=v.length_m,
                beam_m=v.beam_m,
                ship_type=SHIP_TYPE_SAILING if v.ais_class == "B" else SHIP_TYPE_CARGO,
            )
            for v in self.traffic.vessels
        ]
        self._fleet_schedule = AisSchedule(
            len(self._fleet_ais),
            position_period_s=ais.fleet_position_period_s,
            static_period_s=ais.fleet_static_period_s,
        )
        self._traffic_schedule = AisSchedule(
            len(self.traffic),
            position_period_s=ais.traffic_position_period_s,
            static_period_s=ais.traffic_static_period_s,
        )
        self._encoder = NmeaEncoder()
        self._ticks = 0
        self._gamma: Array | None = None
        self._gamma_next_tick = 0
        self._next_truth_s = self.options.truth_period_s
        params = self.options.encounters
        self.encounters: EncounterTracker | None = None if params is None else EncounterTracker(params)
        self._next_encounters_s = 0.0

    # -- time -------------------------------------------------------------------------------------------
    @property
    def t_s(self) -> float:
        """Simulation time in seconds since the start (exact multiple of the tick, no float drift)."""
        return self._ticks * self.tick_s

    @property
    def bad_counts(self) -> dict[str, int]:
        """Bad input by kind when no external counters were given (else empty)."""
        return dict(self._counters.counts) if isinstance(self._counters, _NullCounters) else {}

    # -- commands ---------------------------------------------------------------------------------------
    def on_command(self, key_boat_id: str, payload: bytes, *, wall_s: float) -> bool:
        """Take one command published on ``boat/{key_boat_id}/command``; True if it was accepted.

        Never raises for bad input: it is counted (kinds ``bad ActuatorCommand``, ``command boat_id
        mismatch``, ``command for unknown boat``) and dropped.
        """
        index = self._index.get(key_boat_id)
        if index is None:
            self._counters.count("command for unknown boat", f"boat {key_boat_id[:64]!r}")
            return False
        try:
            cmd = decode(ActuatorCommand, payload)
        except MessageError as exc:
            self._counters.count("bad ActuatorCommand", f"{exc} (boat {key_boat_id})")
            return False
        if cmd.boat_id != key_boat_id:
            self._counters.count("command boat_id mismatch", f"{cmd.boat_id!r} published on {key_boat_id!r}")
            return False
        self._latest[index] = _Latest(cmd.rudder_rad, cmd.sail_max_rad, self.t_s, wall_s)
        self.commands_received += 1
        return True

    def _actuators(self, wall_s: float) -> tuple[Array, Array]:
        timeout_sim = self.options.command_timeout_s
        timeout_wall = timeout_sim / self.options.speed
        now = self.t_s
        rudder = self._applied_rudder
        sail = self._applied_sail
        for i, latest in enumerate(self._latest):
            if latest is None:
                state: Literal["fresh", "none", "stale"] = "none"
            elif now - latest.sim_s > timeout_sim and wall_s - latest.wall_s > timeout_wall:
                state = "stale"
            else:
                state = "fresh"
            self._command_state[i] = state
            if state == "fresh" and latest is not None:
                rudder[i] = latest.rudder_rad
                sail[i] = latest.sail_max_rad
                self.commands_applied += 1
            else:
                rudder[i] = FAILSAFE_RUDDER_RAD
                sail[i] = FAILSAFE_SAIL_MAX_RAD
        return rudder, sail

    def command_states(self) -> dict[str, int]:
        """How many boats had a fresh, no, or a stale command during the last tick."""
        out = {"fresh": 0, "none": 0, "stale": 0}
        for s in self._command_state:
            out[s] += 1
        return out

    # -- geometry ---------------------------------------------------------------------------------------
    def _convergence_rad(self, xy: Array) -> Array:
        """Grid angle of the true North minus pi/2 at each point of ``xy`` (N, 2) (meridian convergence)."""
        if xy.shape[0] == 0:
            return np.zeros(0)
        ll = lonlat_from_enu(self._origin, xy)
        step = np.where(ll[:, 1] < 0.0, _NORTH_STEP_RAD, -_NORTH_STEP_RAD)  # step toward the equator
        north = ll.copy()
        north[:, 1] += step
        a = enu_from_lonlat(self._origin, ll)
        b = enu_from_lonlat(self._origin, north)
        d = (b - a) * np.sign(step)[:, None]  # flipped to the northward direction when we stepped South
        return np.asarray(frames.wrap_pi(np.arctan2(d[:, 1], d[:, 0]) - math.pi / 2))

    def _boat_convergence(self, xy: Array) -> Array:
        # The convergence changes by ~2e-7 rad per metre (tan(lat) / rho): refreshed once per simulated second
        # (a boat moves a few metres), it costs two projections per second instead of two per tick.
        if self._gamma is None or self._ticks >= self._gamma_next_tick:
            self._gamma = self._convergence_rad(xy)
            self._gamma_next_tick = self._ticks + max(1, round(1.0 / self.tick_s))
        return self._gamma

    def _latlon_deg(self, xy: Array) -> tuple[list[float], list[float]]:
        ll = lonlat_from_enu(self._origin, xy)
        lat = np.degrees(ll[:, 1])
        lon = frames.wrap_lon_deg(np.degrees(ll[:, 0]))
        return np.clip(lat, -90.0, 90.0).tolist(), lon.tolist()

    # -- the step ---------------------------------------------------------------------------------------
    def tick(self, *, wall_s: float) -> TickOutput:
        """Advance one sensor period and return what to publish (sensor frames, AIS due, truth due)."""
        rudder, sail = self._actuators(wall_s)
        self.model.step(self.tick_s, rudder, sail)
        self._ticks += 1
        t = self.t_s
        r = self.model.readings()
        xy = np.stack([r.x_m, r.y_m], axis=1)
        gamma = self._boat_convergence(xy)
        lat, lon = self._latlon_deg(xy)
        heading = frames.theta_to_compass_deg(np.asarray(r.theta_rad) - gamma).tolist()
        wind_from = frames.psi_to_wind_from_deg(np.asarray(r.psi_rad) - gamma).tolist()
        wind_speed = np.maximum(np.asarray(r.wind_speed_mps), 0.0).tolist()
        sog_arr = np.minimum(np.hypot(r.vx_mps, r.vy_mps), _MAX_SOG_MPS)
        cog_theta = np.where(sog_arr > 1e-3, np.arctan2(r.vy_mps, r.vx_mps), r.theta_rad)
        cog = frames.theta_to_compass_deg(np.asarray(cog_theta) - gamma).tolist()
        sog = sog_arr.tolist()
        sensors: list[tuple[str, bytes]] = []
        for i, boat_id in enumerate(self.boat_ids):
            frame = SensorFrame(
                boat_id=boat_id,
                t=t,
                lat_deg=lat[i],
                lon_deg=lon[i],
                heading_deg=heading[i],
                wind_from_deg=wind_from[i],
                wind_speed_mps=wind_speed[i],
                sog_mps=sog[i],
                cog_deg=cog[i],
            )
            sensors.append((boat_id, frame.__pydantic_serializer__.to_json(frame)))
        nmea = self._ais(t, lat=lat, lon=lon, sog=sog, cog=cog, heading=heading)
        truth = None
        if t + 1e-9 >= self._next_truth_s:
            self._next_truth_s += self.options.truth_period_s * (
                math.floor((t - self._next_truth_s) / self.options.truth_period_s) + 1
            )
            snapshot = self.truth()
            truth = snapshot.__pydantic_serializer__.to_json(snapshot)
        return TickOutput(t_s=t, sensors=sensors, nmea=nmea, truth=truth, encounters=self._encounters(t))

    # -- encounter events -------------------------------------------------------------------------------
    def _fleet_now(self, t: float) -> Fleet:
        """Every boat and traffic vessel now, exact, in the scenario's plane (headings from the grid North:
        within 0.3 deg of the true North over the scenario's 25 km, far below what a CPA's bearing needs)."""
        st = self.model.state
        vx, vy = self.model.ground_velocity_mps()
        xy = [np.asarray(st[:, :2], dtype=np.float64)]
        v = [np.stack([np.asarray(vx, dtype=np.float64), np.asarray(vy, dtype=np.float64)], axis=1)]
        heading = [np.asarray(frames.theta_to_compass_deg(st[:, 2]), dtype=np.float64)]
        ids = list(self.boat_ids)
        names = list(self.boat_ids)
        mmsis: list[int | None] = [b.mmsi for b in self.scenario.boats]
        if len(self.traffic):
            tv = self.traffic.velocities_mps
            xy.append(self.traffic.positions_m(t))
            v.append(tv)
            heading.append(frames.wrap_360(np.degrees(np.arctan2(tv[:, 0], tv[:, 1]))))
            ids += [str(x.mmsi) for x in self.traffic.vessels]
            names += [x.name for x in self.traffic.vessels]
            mmsis += [x.mmsi for x in self.traffic.vessels]
        return Fleet(
            ids=ids,
            n_boats=len(self.boat_ids),
            xy_m=np.concatenate(xy),
            v_mps=np.concatenate(v),
            heading_deg=np.concatenate(heading),
            names=names,
            mmsis=mmsis,
        )

    def _encounters(self, t: float, *, flush: bool = False) -> tuple[bytes, ...]:
        tracker = self.encounters
        if tracker is None:
            return ()
        if flush:
            found = tracker.flush(t)
        elif t + 1e-9 >= self._next_encounters_s:
            self._next_encounters_s = t + self.options.encounter_period_s - 1e-9
            found = tracker.update(t, self._fleet_now(t))
        else:
            return ()
        out = []
        for e in found:
            event = to_event(e, source="sim", latlon_deg=self._latlon_one)
            out.append(event.__pydantic_serializer__.to_json(event))
        return tuple(out)

    def _latlon_one(self, x_m: float, y_m: float) -> tuple[float, float]:
        lat, lon = self._latlon_deg(np.array([[x_m, y_m]], dtype=np.float64))
        return lat[0], lon[0]

    def finish_encounters(self) -> tuple[bytes, ...]:
        """The encounters still under way at the end of the run (``end="ended"``), encoded."""
        return self._encounters(self.t_s, flush=True)

    def _ais(
        self,
        t: float,
        *,
        lat: Sequence[float],
        lon: Sequence[float],
        sog: Sequence[float],
        cog: Sequence[float],
        heading: Sequence[float],
    ) -> list[str]:
        lines: list[str] = []
        pos, stat = self._fleet_schedule.due(t)
        for j in pos:
            i = self._fleet_ais[j]
            # The transponder's own GPS: the same noisy fix the boat's sensors report.
            fix = VesselFix(lat_deg=lat[i], lon_deg=lon[i], sog_mps=sog[i], cog_deg=cog[i], heading_deg=heading[i])
            lines += self._encoder.position(self._fleet_ident[j], fix, t)
        for j in stat:
            lines += self._encoder.static(self._fleet_ident[j])
        pos, stat = self._traffic_schedule.due(t)
        if pos.size:
            xy = self.traffic.positions_m(t)[pos]
            tlat, tlon = self._latlon_deg(xy)
            # The grid course is fixed; the true course turns with the convergence at the current position.
            tgamma = np.degrees(self._convergence_rad(xy)).tolist()
            for k, j in enumerate(pos):
                v = self.traffic.vessels[j]
                course = frames.wrap_360(v.cog_deg + tgamma[k])
                fix = VesselFix(lat_deg=tlat[k], lon_deg=tlon[k], sog_mps=v.sog_mps, cog_deg=course, heading_deg=course)
                lines += self._encoder.position(self._traffic_ident[j], fix, t)
        for j in stat:
            lines += self._encoder.static(self._traffic_ident[j])
        return lines

    # -- truth ------------------------------------------------------------------------------------------
    def truth(self) -> SimTruth:
        """The exact state of every boat and traffic vessel now."""
        t = self.t_s
        st = self.model.state
        xy = np.ascontiguousarray(st[:, :2])
        theta = st[:, 2]
        vx, vy = self.model.ground_velocity_mps()
        gamma = self._convergence_rad(xy)
        lat, lon = self._latlon_deg(xy)
        heading = frames.theta_to_compass_deg(theta - gamma).tolist()
        sog = np.hypot(vx, vy)
        cog = frames.theta_to_compass_deg(np.where(sog > 1e-6, np.arctan2(vy, vx), theta) - gamma).tolist()
        wind_speed, psi = self.model.true_wind()
        boats = tuple(
            TruthBoat(
                boat_id=b.id,
                mmsi=b.mmsi,
                lat_deg=lat[i],
                lon_deg=lon[i],
                x_m=float(xy[i, 0]),
                y_m=float(xy[i, 1]),
                vx_mps=float(vx[i]),
                vy_mps=float(vy[i]),
                sog_mps=float(sog[i]),
                cog_deg=cog[i],
                heading_deg=heading[i],
                speed_mps=float(st[i, 3]),
                rudder_rad=float(self._applied_rudder[i]),
                sail_max_rad=float(self._applied_sail[i]),
                command=self._command_state[i],
            )
            for i, b in enumerate(self.scenario.boats)
        )
        traffic: tuple[TruthTraffic, ...] = ()
        if len(self.traffic):
            txy = self.traffic.positions_m(t)
            tv = self.traffic.velocities_mps
            tgamma = self._convergence_rad(txy)
            tlat, tlon = self._latlon_deg(txy)
            tcog = frames.theta_to_compass_deg(np.arctan2(tv[:, 1], tv[:, 0]) - tgamma).tolist()
            traffic = tuple(
                TruthTraffic(
                    mmsi=v.mmsi,
                    name=v.name,
                    lat_deg=tlat[j],
                    lon_deg=tlon[j],
                    x_m=float(txy[j, 0]),
                    y_m=float(txy[j, 1]),
                    vx_mps=float(tv[j, 0]),
                    vy_mps=float(tv[j, 1]),
                    sog_mps=v.sog_mps,
                    cog_deg=tcog[j],
                    heading_deg=tcog[j],
                )
                for j, v in enumerate(self.traffic.vessels)
            )
        return SimTruth(
            t=t,
            origin_lat_deg=self.scenario.origin.lat_deg,
            origin_lon_deg=self.scenario.origin.lon_deg,
            wind_from_deg=frames.psi_to_wind_from_deg(float(np.mean(psi))),
            wind_speed_mps=float(np.mean(wind_speed)),
            boats=boats,
            traffic=traffic,
        )


def _build_model(scenario: Scenario, start_xy: Array, theta0: Array, speed0: Array, seed: int) -> FleetModel:
    """The scenario's fleet as a :class:`common.simulation.FleetSimulation` (wind and noise from the scenario).

    One ``np.random.default_rng(seed)`` drives the wind and the sensor errors: the same seed and the same
    commands give the same frames.
    """
    from common.environment import SensorNoise, WindModel
    from common.sailboat import BoatParams
    from common.simulation import FleetSimulation

    w = scenario.wind
    wind = WindModel(
        mean_speed_mps=w.speed_mps,
        psi_rad=frames.wind_from_deg_to_psi(w.from_deg),
        gust_sigma_mps=w.gust_sigma_mps,
        gust_tau_s=w.gust_tau_s,
        direction_sigma_deg=w.direction_sigma_deg,
        direction_tau_s=w.direction_tau_s,
    )
    z = scenario.noise
    noise = SensorNoise(
        gps_sigma_m=z.gps_sigma_m, compass_sigma_deg=z.compass_sigma_deg, vane_sigma_deg=z.vane_sigma_deg
    )
    n = start_xy.shape[0]
    state = np.column_stack([start_xy, theta0, speed0, np.zeros(n)])
    return FleetSimulation(n, BoatParams(), wind, noise, np.random.default_rng(seed), state=state)
