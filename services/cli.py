"""The ``sailfleet`` console script: one subcommand per service or tool.

Each subcommand lives in its own module ``services.<name>`` exposing ``main(argv: list[str] | None) -> int``,
so ``python -m services.<name>`` and ``sailfleet <name>`` are the same program. Modules are imported lazily:
``sailfleet --help`` stays fast and a boat does not import the monitor's web stack.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys

__all__ = ["SUBCOMMANDS", "main"]

# name -> (module, one-line summary). Only the modules present in this checkout are offered.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "router": ("services.router", "a Zenoh router (mode router, in-process)"),
    "boat": ("services.boat", "the controller service for one boat (or several in one process)"),
    "sim": ("services.sim", "the simulator service: boats, wind, sensors and AIS traffic"),
    "traffic": ("services.traffic", "the shore traffic service: AIS contacts and collision verdicts"),
    "monitor": ("services.monitor", "the shore monitor: live web page and voyage recorder"),
    "demo": ("services.demo", "router, simulator, boats and shore services as processes on this machine"),
    "replay": ("services.replay", "republish a recorded voyage on Zenoh"),
    "plot": ("services.plot", "render plots of a recorded voyage"),
    "bridge": ("services.bridge", "a boat's NMEA 0183 instruments and actuators <-> its sensor and command keys"),
    "signalk": ("services.signalk", "the fleet's boats and AIS contacts -> a Signal K server (chart plotters)"),
    "offline": ("services.offline", "closed-loop sailing in the model without Zenoh: metrics and plots"),
    "acl": ("services.acl", "write a fleet's Zenoh credentials, router access control and client configs"),
}


def _available() -> dict[str, tuple[str, str]]:
    return {name: v for name, v in SUBCOMMANDS.items() if importlib.util.find_spec(v[0]) is not None}


def _usage(available: dict[str, tuple[str, str]]) -> str:
    width = max((len(n) for n in available), default=0)
    lines = ["usage: sailfleet <command> [options]   (sailfleet <command> --help for its options)", ""]
    lines += [f"  {name:<{width}}  {summary}" for name, (_, summary) in available.items()]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Dispatch ``sailfleet <command> ...`` to ``services.<command>.main``; return the exit status."""
    args = sys.argv[1:] if argv is None else argv
    available = _available()
    if not args or args[0] in {"-h", "--help", "help"}:
        print(_usage(available))
        return 0 if args else 2
    name, rest = args[0], args[1:]
    if name not in available:
        print(f"sailfleet: unknown command {name!r}\n\n{_usage(available)}", file=sys.stderr)
        return 2
    module = importlib.import_module(available[name][0])
    status: int = module.main(rest)
    return status


if __name__ == "__main__":
    sys.exit(main())
