"""``sailfleet demo``: router, simulator, boats (and optional shore services) as processes on this machine.

Starts a Zenoh router listening on ``--listen`` (default ``tcp/127.0.0.1:7447``, so outside tools such as a
monitor or ``z_sub`` can join), then one ``sailfleet boat`` process per boat of the scenario, then the
simulator, each a separate process (:mod:`services.demo.orchestrate`). Shows a live table of the fleet from the
BoatStatus stream (redrawn in place on a terminal, plain lines every few seconds otherwise), and ends when
every boat is done, when the simulation's duration has elapsed, or on Ctrl-C / SIGTERM; then stops the children
(services first, the router last) and prints the metrics of every boat (:mod:`common.demo_table`).

Exit status: 0 after a run (also when stopped by Ctrl-C), 1 when it cannot start (port taken, a service
died at start-up), 2 for a usage error or a bad scenario.
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import signal
import sys
import threading
from pathlib import Path
from types import FrameType

from common.errors import SailfleetError, ServiceError
from common.keys import DEFAULT_PREFIX, check_prefix
from services.args import positive_arg, seed_arg
from services.demo.orchestrate import (
    CHILD_STOP_S,
    DEFAULT_SHORE_SERVICES,
    OPTIONAL_SERVICES,
    STUCK_STOP_S,
    parse_tcp_endpoint,
)

# This package stays light to import (the fleet itself is in services.demo.app, imported by main() once the
# signal handlers are in place): a Ctrl-C during the start-up's imports then stops the demo like any other.

__all__ = ["DEFAULT_LISTEN", "DEFAULT_SCENARIO", "DEFAULT_SHORE_SERVICES", "build_parser", "main"]

log = logging.getLogger("services.demo")

DEFAULT_LISTEN = "tcp/127.0.0.1:7447"
DEFAULT_SCENARIO = Path(__file__).resolve().parents[2] / "deploy" / "scenarios" / "demo.toml"
DEFAULT_MONITOR_HTTP = "127.0.0.1:8080"


def _prefix(text: str) -> str:
    try:
        return check_prefix(text)
    except SailfleetError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet demo`` (docs/contract.md §3)."""
    parser = argparse.ArgumentParser(
        prog="sailfleet demo",
        description="Router, simulator and one boat process per boat on this machine, with a live table.",
    )
    parser.add_argument("--scenario", default=str(DEFAULT_SCENARIO), metavar="FILE", help="scenario TOML")
    parser.add_argument("--speed", type=positive_arg, default=20.0, help="simulation speed factor (default 20)")
    parser.add_argument(
        "--duration", type=positive_arg, default=None, metavar="S", help="simulation seconds (default: scenario's)"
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
        "--refresh-s", type=positive_arg, default=None, metavar="S", help="table refresh (0.5 s TTY, 5 s otherwise)"
    )
    parser.add_argument("--seed", type=seed_arg, default=None, help="simulation seed (default: the scenario's)")
    parser.add_argument("--log-level", type=str.upper, choices=("DEBUG", "INFO", "WARNING", "ERROR"), default="INFO")
    return parser


def _install_signals(stop: threading.Event, *, stuck_stop_s: float = STUCK_STOP_S) -> None:
    def on_signal(signum: int, frame: FrameType | None) -> None:
        if stop.is_set():
            log.warning("%s again: still stopping the services, please wait", signal.Signals(signum).name)
            return
        log.info("%s received: stopping the demo", signal.Signals(signum).name)
        # The stop is bounded by construction (services SIGKILLed after CHILD_STOP_S, the router after as
        # long); this C-thread watchdog bounds it whatever hangs: it prints every thread's stack and exits 1,
        # and the children, whose lifelines close with us, stop by themselves (orchestrate's docstring).
        faulthandler.dump_traceback_later(stuck_stop_s, exit=True)
        stop.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)


def main(argv: list[str] | None = None) -> int:
    """``sailfleet demo``: run the fleet demo; return the exit status."""
    stop = threading.Event()
    previous = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    _install_signals(stop)  # first: from here on a Ctrl-C is a clean stop, also during the imports below
    try:
        return _main(argv, stop)
    finally:
        signal.signal(signal.SIGINT, previous[0])  # main() may run inside another program (tests)
        signal.signal(signal.SIGTERM, previous[1])


def _main(argv: list[str] | None, stop: threading.Event) -> int:
    args = build_parser().parse_args(argv)
    from services import runtime
    from services.demo.app import Demo
    from services.files import load_scenario

    runtime.setup_logging(args.log_level)
    try:
        scenario = load_scenario(args.scenario)
        parse_tcp_endpoint(args.listen)
    except (SailfleetError, ValueError) as exc:
        log.error("demo cannot start: %s", exc)
        return 2
    demo = Demo(args, scenario, sys.stdout, stop=stop)
    try:
        return demo.run()
    except ServiceError as exc:
        log.error("demo cannot start: %s", exc)
        demo.group.stop_all(timeout_s=CHILD_STOP_S)
        return 1
