"""``sailfleet demo``: router, simulator, boats (and optional shore services) as processes on this machine.

Starts a Zenoh router listening on ``--listen`` (default ``tcp/127.0.0.1:7447``, so outside tools such as a
monitor or ``z_sub`` can join), then one ``sailfleet boat`` process per boat of the scenario, then the
simulator, each a separate process (:mod:`services.demo.orchestrate`). Shows a live table of the fleet from the
BoatStatus stream (redrawn in place on a terminal, plain lines every few seconds otherwise), and ends when
every boat is done, when the simulation's duration has elapsed, or on Ctrl-C / SIGTERM; then stops the children
(services first, the router last) and prints the metrics of every boat (:mod:`services.demo.table`).

Exit status: 0 after a run (also when stopped by Ctrl-C), 1 when it cannot start (port taken, a service
died at start-up), 2 for a usage error or a bad scenario.
"""

from __future__ import annotations

import argparse
import logging
import math
import signal
import sys
import threading
import time
from pathlib import Path
from types import FrameType
from typing import IO

from common.errors import SailfleetError, ServiceError
from common.keys import DEFAULT_PREFIX, KeySpace, check_prefix
from common.messages import BoatStatus, EncounterEvent, SafetyVerdict, decode
from common.scenario import Scenario
from services.bus.base import Bus, Sample
from services.demo.orchestrate import (
    OPTIONAL_SERVICES,
    ManagedProcess,
    ProcessGroup,
    ServiceSpec,
    check_port_free,
    connect_endpoint,
    module_available,
    parse_tcp_endpoint,
    wait_for_port,
)
from services.demo.table import EncounterTally, FleetBoard, render_metrics, render_progress
from services.traffic.encounters import EncounterBoard

__all__ = ["DEFAULT_LISTEN", "DEFAULT_SCENARIO", "DEFAULT_SHORE_SERVICES", "build_parser", "main"]

log = logging.getLogger("services.demo")

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "deploy" / "scenarios" / "demo.toml"
#: The shore services the demo starts unless ``--without NAME`` (CONTRACT §3: "all of the above"). With the
#: traffic service the boats require verdicts (fail-safe: anchored until the first one arrives).
DEFAULT_SHORE_SERVICES: tuple[str, ...] = ("monitor", "traffic")
DEFAULT_MONITOR_HTTP = "127.0.0.1:8080"


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if math.isnan(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text!r}")
    return value


def _prefix(text: str) -> str:
    try:
        return check_prefix(text)
    except SailfleetError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet demo`` (CONTRACT §3)."""
    parser = argparse.ArgumentParser(
        prog="sailfleet demo",
        description="Router, simulator and one boat process per boat on this machine, with a live table.",
    )
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO), metavar="FILE", help="scenario TOML")
    parser.add_argument("--speed", type=_positive_float, default=20.0, help="simulation speed factor (default 20)")
    parser.add_argument(
        "--duration", type=_positive_float, default=None, metavar="S", help="simulation seconds (default: scenario's)"
    )
    parser.add_argument(
        "--listen", default=DEFAULT_LISTEN, metavar="ENDPOINT", help=f"router endpoint (default {DEFAULT_LISTEN})"
    )
    parser.add_argument("--prefix", type=_prefix, default=DEFAULT_PREFIX, help="key space prefix")
    parser.add_argument(
        "--with",
        dest="extras",
        action="append",
        default=[],
        choices=sorted(OPTIONAL_SERVICES),
        help=f"also start a shore service if this checkout has it (repeatable; default: {DEFAULT_SHORE_SERVICES})",
    )
    parser.add_argument(
        "--without",
        dest="excluded",
        action="append",
        default=[],
        choices=sorted(OPTIONAL_SERVICES),
        help="do not start this shore service (repeatable)",
    )
    parser.add_argument(
        "--http",
        default=DEFAULT_MONITOR_HTTP,
        metavar="HOST:PORT",
        help=f"the monitor's web page (default {DEFAULT_MONITOR_HTTP}; port 0 picks a free one)",
    )
    parser.add_argument("--log-dir", default="out/demo", metavar="DIR", help="children's logs (default out/demo)")
    parser.add_argument(
        "--refresh-s", type=_positive_float, default=None, metavar="S", help="table refresh (0.5 s TTY, 5 s otherwise)"
    )
    parser.add_argument("--seed", type=int, default=None, help="simulation seed (default: the scenario's)")
    parser.add_argument("--log-level", type=str.upper, choices=("DEBUG", "INFO", "WARNING", "ERROR"), default="INFO")
    return parser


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


def _install_signals(stop: threading.Event) -> None:
    def on_signal(signum: int, frame: FrameType | None) -> None:
        if stop.is_set():
            log.warning("%s again: still stopping the services, please wait", signal.Signals(signum).name)
        else:
            log.info("%s received: stopping the demo", signal.Signals(signum).name)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)


def _load(path: str) -> Scenario:
    from services.sim.service import load_scenario

    return load_scenario(path)


def _wait_alive(bus: Bus, keys: KeySpace, role: str, count: int, *, timeout_s: float, stop: threading.Event) -> int:
    deadline = time.monotonic() + timeout_s
    seen = 0
    while not stop.is_set() and time.monotonic() < deadline:
        seen = len(bus.alive_tokens(keys.all_alive(role), timeout_s=0.5))
        if seen >= count:
            break
        stop.wait(0.1)
    return seen


class _Demo:
    def __init__(self, args: argparse.Namespace, scenario: Scenario, out: IO[str]) -> None:
        self.args = args
        self.scenario = scenario
        self.screen = _Screen(out)
        self.keys = KeySpace(args.prefix)
        self.stop = threading.Event()
        self.board = FleetBoard.for_boats((b.id, len(b.waypoints) - 1, b.corridor_m) for b in scenario.boats)
        self.lock = threading.Lock()
        self.bad_status = 0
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

    def on_encounter(self, sample: Sample) -> None:
        try:
            event = decode(EncounterEvent, sample.payload)
        except SailfleetError:
            return
        with self.lock:
            self.events.add(event)

    def on_verdict(self, sample: Sample) -> None:
        try:
            verdict = decode(SafetyVerdict, sample.payload)
        except SailfleetError:
            return
        with self.lock:
            self.encounters.add_verdict(verdict)

    def on_status(self, sample: Sample) -> None:
        try:
            from common.messages import decode

            status = decode(BoatStatus, sample.payload)
        except SailfleetError:
            self.bad_status += 1
            return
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
        wait_for_port(chost, cport, timeout_s=15.0, alive=router.alive)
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
        _install_signals(self.stop)
        host, port = parse_tcp_endpoint(self.args.listen)
        check_port_free(host, port)
        self._quiet_logs_on_a_terminal()
        router = self._start_router()
        from services.bus.zenoh_bus import ConnectAbortedError, ZenohBus, zenoh_config

        try:
            bus = ZenohBus.open(
                zenoh_config(connect=[self.connect]), stop=self.stop, wait_s=15.0, describe=self.connect
            )
        except ConnectAbortedError:
            self.group.stop_all(timeout_s=5.0)
            if self.stop.is_set():
                return 0
            raise ServiceError(f"cannot connect to the demo's own router at {self.connect}") from None
        try:
            bus.subscribe(self.keys.all_boats("status"), self.on_status)
            bus.subscribe(self.keys.encounters("sim"), self.on_encounter)
            if self.traffic:
                bus.subscribe(self.keys.all_boats("safety"), self.on_verdict)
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
            others = [p for p in self.group.processes if p.spec.name != "router"]
            codes = self.group.stop(others, timeout_s=5.0)
            bus.close()
            codes.update(self.group.stop([router], timeout_s=5.0))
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


def main(argv: list[str] | None = None) -> int:
    """``sailfleet demo``: run the fleet demo; return the exit status."""
    args = build_parser().parse_args(argv)
    from services import runtime

    runtime.setup_logging(args.log_level)
    try:
        scenario = _load(args.scenario)
        parse_tcp_endpoint(args.listen)
    except (SailfleetError, ValueError) as exc:
        log.error("demo cannot start: %s", exc)
        return 2
    demo = _Demo(args, scenario, sys.stdout)
    try:
        return demo.run()
    except ServiceError as exc:
        log.error("demo cannot start: %s", exc)
        demo.group.stop_all(timeout_s=5.0)
        return 1
