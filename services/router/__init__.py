"""``sailfleet router``: a Zenoh router (mode router) inside this Python process.

Configuration comes from a zenohd JSON5 file (default ``deploy/zenoh/router.json5``, which also works for
the official ``eclipse/zenoh`` image); ``--listen`` replaces its listen endpoints and ``--connect`` adds
routers to peer with. Logs ``router listening on ...`` once the listeners are bound, declares the
liveliness token ``{prefix}/@v1/alive/router/{zid}``, runs until SIGINT/SIGTERM, closes, exits 0.
Exit status 1 when it cannot start (port in use, bad config), 2 for a usage error.
"""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path
from typing import Any, Final

from common.errors import ConfigError
from services import runtime
from services.bus.zenoh_bus import ZenohBus, check_endpoint, config_value, zenoh_config

__all__ = ["DEFAULT_CONFIG", "DEFAULT_LISTEN", "build_parser", "main"]

log = logging.getLogger("services.router")

DEFAULT_LISTEN: Final = "tcp/127.0.0.1:7447"
#: The router configuration shipped with the project (found relative to this package in a checkout).
DEFAULT_CONFIG: Final = Path(__file__).resolve().parents[2] / "deploy" / "zenoh" / "router.json5"


def _endpoint(text: str) -> str:
    try:
        return check_endpoint(text)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def _listen_endpoints(value: Any) -> list[str]:
    # zenohd allows a list, or a per-mode dict {router: [...], peer: [...]}.
    if isinstance(value, dict):
        value = value.get("router", [])
    return [str(v) for v in value] if isinstance(value, list) else []


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet router`` (docs/contract.md §3)."""
    parser = argparse.ArgumentParser(
        prog="sailfleet router", description="A Zenoh router (mode router) running in this process."
    )
    parser.add_argument(
        "--listen",
        metavar="ENDPOINT",
        action="append",
        type=_endpoint,
        default=[],
        help=f"endpoint to listen on (repeatable; default: the config file's, else {DEFAULT_LISTEN})",
    )
    parser.add_argument(
        "--config",
        "--zenoh-config",
        dest="config",
        metavar="FILE",
        default=None,
        help=f"zenohd JSON5 configuration (default {DEFAULT_CONFIG.name} shipped in deploy/zenoh/)",
    )
    parser.add_argument(
        "--connect",
        metavar="ENDPOINT",
        action="append",
        type=_endpoint,
        default=[],
        help="another router to peer with (repeatable; connected in the background)",
    )
    parser.add_argument("--prefix", default="sailfleet", help="key space prefix of the liveliness token")
    parser.add_argument("--log-level", type=str.upper, choices=("DEBUG", "INFO", "WARNING", "ERROR"), default="INFO")
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the router until SIGINT/SIGTERM; return the exit status."""
    started = time.perf_counter()
    status = runtime.run_service(
        "router",
        build_parser().parse_args(argv),
        lambda svc, prepared: _serve(svc, prepared, started),
        prepare=_prepare,
        connect=_open,
        logger=log,
    )
    if status == 0:
        log.info("router stopped")
    return status


_Prepared = tuple[Any, list[str], "Path | None"]


def _prepare(svc: runtime.Service) -> _Prepared:
    args = svc.args
    config_file = args.config if args.config is not None else (DEFAULT_CONFIG if DEFAULT_CONFIG.is_file() else None)
    listen = list(args.listen) or ([] if config_file is not None else [DEFAULT_LISTEN])
    config = zenoh_config(mode="router", listen=listen, connect=args.connect, config_file=config_file)
    # A router never waits for its peers: with -1 (and exit_on_failure false) it opens at once and keeps
    # retrying absent ones in the background; 0 would try once, so a peer started later is never reached.
    config.insert_json5("connect/timeout_ms", "-1")
    config.insert_json5("connect/exit_on_failure", "false")
    endpoints = listen or _listen_endpoints(config_value(config, "listen/endpoints"))
    return config, endpoints, config_file


def _open(svc: runtime.Service, prepared: _Prepared) -> ZenohBus:
    # A port already in use is a BusError: exit 1 (it cannot do its job), "router cannot start: ...".
    return ZenohBus.open(prepared[0], stop=svc.stop, wait_s=0)


def _serve(svc: runtime.Service, prepared: _Prepared, started: float) -> None:
    _, endpoints, config_file = prepared
    bus = svc.bus
    assert isinstance(bus, ZenohBus)
    zid = str(bus.session.zid())
    svc.declare_alive("router", zid)
    log.info(
        "router listening on %s (zid %s, config %s, ready in %.0f ms)",
        ", ".join(map(str, endpoints)),
        zid,
        config_file or "built-in",
        (time.perf_counter() - started) * 1000.0,
    )
    if svc.args.connect:
        log.info("router peering with %s", ", ".join(svc.args.connect))
    runtime.wait_until_stopped(svc.stop)
    log.info("router stopping")
