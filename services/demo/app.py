"""The demo's run (see :mod:`services.demo`): starts the processes in order, shows the live table, stops them.

Imported by :func:`services.demo.main` once its signal handlers are installed (this module's imports take a
second or more on a loaded machine).
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import signal
import threading
import time
from pathlib import Path
from typing import IO

from common.approaches import EncounterBoard, EncounterTally
from common.demo_table import FleetBoard, render_metrics, render_progress
from common.errors import ServiceError
from common.keys import KeySpace
from common.messages import BoatStatus, EncounterEvent, SafetyVerdict
from common.scenario import Scenario
from services.bus.base import Bus, LivelinessEvent, Sample
from services.demo.orchestrate import (
    CHILD_STOP_S,
    DEFAULT_SHORE_SERVICES,
    OPTIONAL_SERVICES,
    STUCK_STOP_S,
    ManagedProcess,
    ProcessGroup,
    ServiceSpec,
    check_port_free,
    connect_endpoint,
    module_available,
    parse_tcp_endpoint,
    wait_for_port,
)

__all__ = ["Demo"]

log = logging.getLogger("services.demo")


class _InterruptedError(Exception):
    """Ctrl-C while the services were starting: skip the rest, stop what runs."""


class _Screen:
    """Writes the table: redrawn in place on a terminal, appended as plain blocks otherwise."""

    def __init__(self, out: IO[str]) -> None:
        self.out = out
        self.tty = out.isatty()
        self._drawn = 0

    def draw(self, lines: list[str]) -> None:
        if self.tty:
            up = f"\x1b[{self._drawn}F" if self._drawn else ""
            self.out.write(up + "".join(f"\x1b[2K{line}\n" for line in lines))
            self._drawn = len(lines)
        else:
            self.out.write("\n".join(lines) + "\n\n")
        self.out.flush()

    def final(self, lines: list[str]) -> None:
        self._drawn = 0  # never overwrite the last live table
        self.out.write("\n".join(lines) + "\n")
        self.out.flush()


def _wait_alive(bus: Bus, keys: KeySpace, role: str, count: int, *, timeout_s: float, stop: threading.Event) -> int:
    """Wait until ``count`` liveliness tokens of ``role`` are alive (or ``stop``, or ``timeout_s``); return how
    many were seen.

    A liveliness *subscriber* counts them on a Zenoh thread while the main thread only waits on ``stop`` with
    a short timeout: the main thread runs the demo's signal handler, and must never sit in a blocking Zenoh
    call (a ``get`` answers only after its timeout, or later on a loaded machine) when Ctrl-C comes.
    """
    alive: set[str] = set()
    changed = threading.Event()

    def on_alive(event: LivelinessEvent) -> None:
        if event.alive:
            alive.add(event.key)
        else:
            alive.discard(event.key)
        changed.set()

    deadline = time.monotonic() + timeout_s
    handle = bus.subscribe_liveliness(keys.all_alive(role), on_alive, history=True)
    try:
        while not stop.is_set() and len(alive) < count and time.monotonic() < deadline:
            changed.wait(0.1)
            changed.clear()
        return len(alive)
    finally:
        handle.close()


def _close_within(bus: Bus, timeout_s: float) -> None:
    """Close ``bus`` on a helper thread, waiting at most ``timeout_s``: the router is stopped next whatever
    happens (a session close normally takes milliseconds; one still closing is left to the exit hooks)."""
    closer = threading.Thread(target=bus.close, name="demo-bus-close", daemon=True)
    closer.start()
    closer.join(timeout_s)
    if closer.is_alive():
        log.warning("the demo's Zenoh session did not close within %.0f s; stopping the router anyway", timeout_s)


class Demo:
    """One run of the demo: its processes, its live table, its end-of-run figures."""

    def __init__(
        self, args: argparse.Namespace, scenario: Scenario, out: IO[str], *, stop: threading.Event | None = None
    ) -> None:
        self.args = args
        self.scenario = scenario
        self.screen = _Screen(out)
        self.keys = KeySpace(args.prefix)
        self.stop = threading.Event() if stop is None else stop  # set by the signal handlers of services.demo
        self.board = FleetBoard.for_boats((b.id, len(b.waypoints) - 1, b.corridor_m) for b in scenario.boats)
        self.lock = threading.Lock()
        from services import runtime

        # What the demo's own subscriptions refuse (bad BoatStatus, ...): counted and logged, never fatal.
        self.counters = runtime.Counters(log)
        self.group = ProcessGroup(log_dir=Path(args.log_dir))
        self.connect = connect_endpoint(args.listen)
        self.duration_s = args.duration if args.duration is not None else scenario.duration_s
        self.reason = "interrupted while starting"
        self._log_file: IO[str] | None = None
        # With the traffic service, the boats require verdicts (fail-safe: anchor until the first one) and the
        # end-of-run table adds anchors per boat; the simulator's encounter events (encounters/sim) give the
        # collisions, near misses, encounters and closest approach per boat.
        wanted = dict.fromkeys([*DEFAULT_SHORE_SERVICES, *args.extras])
        self.shore = [n for n in wanted if n not in args.excluded]
        self.traffic = "traffic" in self.shore and module_available("services.traffic")
        self.encounters = EncounterBoard()
        self.events = EncounterTally(source="sim")

    def on_encounter(self, event: EncounterEvent, sample: Sample) -> None:
        with self.lock:
            self.events.add(event)

    def on_verdict(self, verdict: SafetyVerdict, sample: Sample) -> None:
        with self.lock:
            self.encounters.add_verdict(verdict)

    def on_status(self, status: BoatStatus, sample: Sample) -> None:
        with self.lock:
            self.board.add(status)

    def _common_args(self) -> tuple[str, ...]:
        return ("--connect", self.connect, "--prefix", self.args.prefix, "--log-level", self.args.log_level)

    def _start_router(self) -> ManagedProcess:
        router = self.group.start(
            ServiceSpec(
                name="router",
                module="services.router",
                args=("--listen", self.args.listen, "--prefix", self.args.prefix),
            )
        )
        chost, cport = parse_tcp_endpoint(self.connect)
        if not wait_for_port(chost, cport, timeout_s=15.0, alive=router.alive, stop=self.stop):
            raise _InterruptedError
        return router

    def _quiet_logs_on_a_terminal(self) -> None:
        # Log lines on the terminal would tear the table redrawn in place: send ours to a file there.
        if not self.screen.tty:
            return
        from services import runtime

        Path(self.args.log_dir).mkdir(parents=True, exist_ok=True)
        self._log_file = (Path(self.args.log_dir) / "demo.log").open("a", encoding="utf-8")
        runtime.setup_logging(self.args.log_level, stream=self._log_file)
        self.screen.out.write(f"sailfleet demo: {self.scenario.name!r}, logs in {self.args.log_dir}/\n")

    def run(self) -> int:
        if self.stop.is_set():  # a signal during the imports: nothing started, nothing to stop
            log.info("stopped before anything was started")
            return 0
        host, port = parse_tcp_endpoint(self.args.listen)
        check_port_free(host, port)
        self._quiet_logs_on_a_terminal()
        try:
            router = self._start_router()
        except _InterruptedError:
            self.group.stop_all(timeout_s=CHILD_STOP_S)
            return 0
        from services.bus.zenoh_bus import ConnectAbortedError, ZenohBus, zenoh_config

        try:
            bus = ZenohBus.open(
                zenoh_config(connect=[self.connect]), stop=self.stop, wait_s=15.0, describe=self.connect
            )
        except ConnectAbortedError:
            self.group.stop_all(timeout_s=CHILD_STOP_S)
            if self.stop.is_set():
                return 0
            raise ServiceError(f"cannot connect to the demo's own router at {self.connect}") from None
        try:
            c = self.counters
            bus.subscribe_model(self.keys.all_boats("status"), BoatStatus, self.on_status, counters=c)
            bus.subscribe_model(self.keys.encounters("sim"), EncounterEvent, self.on_encounter, counters=c)
            if self.traffic:
                bus.subscribe_model(self.keys.all_boats("safety"), SafetyVerdict, self.on_verdict, counters=c)
            scenario_file = str(self.args.scenario)
            boats = [
                self.group.start(
                    ServiceSpec(
                        name=f"boat-{b.id}",
                        module="services.boat",
                        args=(
                            "--id",
                            b.id,
                            "--scenario",
                            scenario_file,
                            *(("--require-verdicts",) if self.traffic else ()),
                            *self._common_args(),
                        ),
                    )
                )
                for b in self.scenario.boats
            ]
            seen = _wait_alive(bus, self.keys, "boat", len(boats), timeout_s=30.0, stop=self.stop)
            if seen < len(boats) and not self.stop.is_set():
                log.warning(
                    "only %d of %d boat services announced themselves; starting the simulator anyway", seen, len(boats)
                )
            if self.stop.is_set():
                raise _InterruptedError
            for name in self.shore:
                module, extra = OPTIONAL_SERVICES[name]
                if module_available(module):
                    if name == "monitor":  # the demo's voyage is recorded beside the children's logs
                        db = str(Path(self.args.log_dir) / "voyage.sqlite")
                        extra = (*extra, "--db", db, "--http", self.args.http)
                    self.group.start(ServiceSpec(name=name, module=module, args=(*extra, *self._common_args())))
                else:
                    log.warning("shore service %s: %s is not in this checkout, skipped", name, module)
            sim_args = [
                "--scenario",
                scenario_file,
                "--speed",
                f"{self.args.speed:g}",
                "--duration",
                f"{self.duration_s:g}",
            ]
            if self.args.seed is not None:
                sim_args += ["--seed", str(self.args.seed)]
            sim = self.group.start(
                ServiceSpec(name="sim", module="services.sim", args=(*sim_args, *self._common_args()))
            )
            self.reason = self._watch(router, sim, boats)
            log.info("demo ending: %s", self.reason)
        except _InterruptedError:
            self.reason = "stopped by signal"
        finally:
            # However the run ended (signal, end of the simulation, an error), the stop is bounded: see
            # services.demo._install_signals.
            faulthandler.dump_traceback_later(STUCK_STOP_S, exit=True)
            stopping = time.monotonic()
            others = [p for p in self.group.processes if p.spec.name != "router"]
            codes = self.group.stop(others, timeout_s=CHILD_STOP_S)
            services_s = time.monotonic() - stopping
            _close_within(bus, CHILD_STOP_S)
            codes.update(self.group.stop([router], timeout_s=CHILD_STOP_S))
            log.info(
                "stopped %d services in %.2f s, then the router: %.2f s in all",
                len(others),
                services_s,
                time.monotonic() - stopping,
            )
            failed = {n: c for n, c in codes.items() if c not in (0, -signal.SIGTERM)}
            if failed:
                log.warning("services that exited with an error: %s (logs in %s)", failed, self.args.log_dir)
            if self._log_file is not None:
                from services import runtime

                runtime.setup_logging(self.args.log_level)
                self._log_file.close()
        with self.lock:
            self.screen.final(
                [
                    "",
                    *render_progress(self.board),
                    "",
                    f"end of run ({self.reason.splitlines()[0]}):",
                    *render_metrics([t.metrics() for t in self.board.tracks.values()]),
                    *(["", *self.encounters.render()] if self.traffic else []),
                    "",
                    *self.events.render(list(self.board.tracks)),
                ]
            )
        return 0

    def _watch(self, router: ManagedProcess, sim: ManagedProcess, boats: list[ManagedProcess]) -> str:
        refresh = self.args.refresh_s or (0.5 if self.screen.tty else 5.0)
        # Guard against a wedged simulator: its duration at the asked speed, plus generous slack.
        deadline = time.monotonic() + self.duration_s / self.args.speed * 2.0 + 60.0
        reported: set[str] = set()
        next_draw = 0.0
        while not self.stop.is_set():
            now = time.monotonic()
            if now >= next_draw:
                with self.lock:
                    lines = render_progress(self.board)
                self.screen.draw(lines)
                next_draw = now + refresh
            with self.lock:
                if self.board.all_done:
                    return "every boat has completed its mission"
            if not router.alive():
                return f"the router exited (status {router.popen.returncode}); see {router.log_path}"
            if not sim.alive():
                code = sim.popen.returncode
                if code == 0:
                    return "the simulation's duration has elapsed"
                return f"the simulator exited with status {code}; log tail:\n{sim.tail()}"
            for p in boats:
                if not p.alive() and p.spec.name not in reported:
                    reported.add(p.spec.name)
                    log.warning("%s exited (status %s); log tail:\n%s", p.spec.name, p.popen.returncode, p.tail())
            if now > deadline:
                return "wall-clock guard expired"
            self.stop.wait(min(0.1, refresh))
        return "stopped by signal"
