"""Every subcommand's exit status (docs/contract.md §3), as a process: 2 for a usage error (an option, a file,
the Zenoh configuration file refused), 1 when no router answers within ``--connect-wait-s``, 0 when stopped by
SIGINT or SIGTERM while waiting for one. Every service's ``main`` is :func:`services.runtime.run_service`."""

from __future__ import annotations

import signal
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.integration.conftest import ROOT, ServiceProcess, free_port

SCENARIO = str(ROOT / "deploy" / "scenarios" / "demo.toml")


def _services(tmp: Path) -> dict[str, tuple[str, ...]]:
    """Each service that connects to a router, with the arguments it needs to get that far."""
    return {
        "services.boat": ("--id", "vaimos", "--scenario", SCENARIO, "--state-dir", str(tmp / "state")),
        "services.sim": ("--scenario", SCENARIO),
        "services.traffic": (),
        "services.monitor": ("--http", "127.0.0.1:0", "--db", str(tmp / "voyage.sqlite")),
        "services.bridge": ("--id", "vaimos", "--nmea", f"udp:127.0.0.1:{free_port()}"),
        "services.signalk": ("--server", "ws://127.0.0.1:1"),
    }


MODULES = sorted(_services(Path("/")))
#: An option every one of them refuses at start, naming it.
BAD_OPTION = ("--connect-wait-s", "-1")


@pytest.mark.parametrize("module", MODULES)
def test_no_router_within_the_wait_exits_1(
    module: str, start_service: Callable[..., ServiceProcess], tmp_path: Path
) -> None:
    nobody = f"tcp/127.0.0.1:{free_port()}"
    svc = start_service(module, *_services(tmp_path)[module], "--connect", nobody, "--connect-wait-s", "0.5")
    assert svc.wait_exit(60) == 1, svc.output()
    assert "no Zenoh router answered within 0.5 s" in svc.output()


@pytest.mark.parametrize("module", MODULES)
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_stopped_while_waiting_for_a_router_exits_0(
    module: str, sig: signal.Signals, start_service: Callable[..., ServiceProcess], tmp_path: Path
) -> None:
    nobody = f"tcp/127.0.0.1:{free_port()}"
    svc = start_service(module, *_services(tmp_path)[module], "--connect", nobody)
    svc.wait_for_line("waiting for a Zenoh router", timeout_s=60.0)
    assert svc.stop(sig) == 0, svc.output()


@pytest.mark.parametrize("module", [*MODULES, "services.replay"])
def test_a_usage_error_exits_2_naming_the_option(
    module: str, start_service: Callable[..., ServiceProcess], tmp_path: Path
) -> None:
    args = ("--db", str(tmp_path / "r.sqlite")) if module == "services.replay" else _services(tmp_path)[module]
    svc = start_service(module, *args, *BAD_OPTION)
    assert svc.wait_exit(60) == 2, svc.output()
    assert "--connect-wait-s" in svc.output()


@pytest.mark.parametrize("module", [*MODULES, "services.replay", "services.router"])
def test_a_refused_zenoh_config_exits_2_naming_the_file(
    module: str, start_service: Callable[..., ServiceProcess], tmp_path: Path
) -> None:
    if module == "services.replay":
        args: tuple[str, ...] = ("--db", str(tmp_path / "r.sqlite"))
        _record_an_empty_run(tmp_path / "r.sqlite")
    elif module == "services.router":
        args = ("--listen", f"tcp/127.0.0.1:{free_port()}")
    else:
        args = _services(tmp_path)[module]
    bad = tmp_path / "zenoh.json5"
    bad.write_text("{ this is not json5", encoding="utf-8")
    svc = start_service(module, *args, "--zenoh-config", str(bad))
    assert svc.wait_exit(60) == 2, svc.output()
    assert str(bad) in svc.output()


def _record_an_empty_run(path: Path) -> None:
    from services.recording.recorder import Recorder

    Recorder(path).close()


@pytest.mark.parametrize(
    ("module", "args", "named"),
    [
        ("services.demo", ("--speed", "-1"), "--speed"),
        ("services.offline", ("--wind-mps", "-3", "--no-plots"), "--wind-mps"),
        ("services.plot", ("--db", "missing.sqlite"), "missing.sqlite"),
        ("services.cli", ("no-such-command",), "no-such-command"),
    ],
)
def test_the_other_subcommands_exit_2_for_a_usage_error(
    module: str, args: tuple[str, ...], named: str, start_service: Callable[..., ServiceProcess], tmp_path: Path
) -> None:
    args = tuple(str(tmp_path / a) if a.endswith(".sqlite") else a for a in args)
    svc = start_service(module, *args)
    assert svc.wait_exit(60) == 2, svc.output()
    assert named in svc.output()
