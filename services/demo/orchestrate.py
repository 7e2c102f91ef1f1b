"""The demo's processes: a router, the simulator, one boat process per boat, optional shore services.

Every service runs as its own ``python -m services.<name>`` process started with :mod:`subprocess` (never a
fork of a process that holds a Zenoh session, docs/messaging.md §8), in a new session (``start_new_session``) so a
Ctrl-C in the terminal reaches only the demo; the demo then stops the children in order: services first
(SIGTERM, wait, SIGKILL after a timeout), the router last, so every service can close its session cleanly.

Children never outlive the demo, however it ends: each child's stdin is a pipe whose write end only the demo
holds (the *lifeline*, :data:`services.runtime.LIFELINE_ENV`). When the demo dies, even by SIGKILL, the kernel
closes that end; the child reads end of file and stops as on SIGTERM (its own stuck-stop watchdog bounds it).
Why a pipe rather than Linux's ``prctl(PR_SET_PDEATHSIG)``: the latter needs a ``preexec_fn``, which is unsafe
in a process with threads (the demo has Zenoh's, and the child can deadlock between fork and exec), it fires
on the death of the parent *thread* that forked rather than of the process, it races with a parent dying
before the call, and it is Linux only; a pipe's end of file is none of these (docs/deploy.md).

Children's stdout and stderr go to one log file per process (``<log_dir>/<name>.log``): the demo's own
stdout is the progress table. When a child dies early its log tail is reported.

The list of services is data (:class:`ServiceSpec`): shore services (traffic, monitor) are started only if
their module exists in this checkout and the user asked for them (``--with traffic``).
"""

from __future__ import annotations

import contextlib
import errno
import importlib.util
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Final

from common.errors import InvalidArgumentError, ServiceError
from services.args import parse_host_port

__all__ = [
    "CHILD_STOP_S",
    "DEFAULT_SHORE_SERVICES",
    "KILL_WAIT_S",
    "OPTIONAL_SERVICES",
    "STUCK_STOP_S",
    "ManagedProcess",
    "ProcessGroup",
    "ServiceSpec",
    "check_port_free",
    "connect_endpoint",
    "module_available",
    "parse_tcp_endpoint",
    "wait_for_port",
]

log = logging.getLogger(__name__)

#: Seconds :meth:`ProcessGroup.stop` waits for a SIGKILLed child to be reaped.
KILL_WAIT_S = 2.0
#: Seconds each stop step waits for its children (the services together, then the router) before SIGKILL; a
#: service stops in well under a second (its own watchdog ends it after runtime.STUCK_STOP_S).
CHILD_STOP_S: Final = 4.0
#: Seconds after the stop signal after which the demo itself dumps its stacks and exits 1 (never reached when
#: the steps above behave: 2 x CHILD_STOP_S plus closing our own session).
STUCK_STOP_S: Final = 12.0


@dataclass(frozen=True, kw_only=True)
class ServiceSpec:
    """One process to start: a name (for logs), its ``services.<module>`` and its arguments."""

    name: str
    module: str
    args: tuple[str, ...] = ()


#: Shore services the demo can add with ``--with NAME``: name -> (module, extra arguments).
OPTIONAL_SERVICES: dict[str, tuple[str, tuple[str, ...]]] = {
    "traffic": ("services.traffic", ()),
    "monitor": ("services.monitor", ()),
}
#: The shore services the demo starts unless ``--without NAME`` (docs/contract.md §3: "all of the above"). With the
#: traffic service the boats require verdicts (fail-safe: anchored until the first one arrives).
DEFAULT_SHORE_SERVICES: tuple[str, ...] = ("monitor", "traffic")


def module_available(module: str) -> bool:
    """True if ``module`` can be imported in this checkout (without importing it)."""
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:
        return False


def parse_tcp_endpoint(endpoint: str) -> tuple[str, int]:
    """``tcp/HOST:PORT`` -> (host, port).

    Raises:
        ServiceError: for another protocol or a malformed endpoint (the demo checks and polls TCP ports).
    """
    proto, _, rest = endpoint.partition("/")
    try:
        if proto != "tcp":
            raise InvalidArgumentError("--listen", "not tcp")
        return parse_host_port("--listen", rest)
    except InvalidArgumentError:
        raise ServiceError(f"--listen: expected tcp/HOST:PORT with a port in [1, 65535], got {endpoint!r}") from None


def connect_endpoint(listen: str) -> str:
    """The endpoint local processes connect to for a router listening on ``listen`` (0.0.0.0 -> 127.0.0.1)."""
    host, port = parse_tcp_endpoint(listen)
    if host in {"0.0.0.0", "::"}:
        host = "127.0.0.1"
    return f"tcp/{host}:{port}"


def check_port_free(host: str, port: int) -> None:
    """Raise ServiceError with a clear message if TCP ``host:port`` cannot be bound (taken, or not ours)."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    with socket.socket(family, socket.SOCK_STREAM) as sock:
        # SO_REUSEADDR as the router's own listener uses: connections of a previous run left in TIME_WAIT do
        # not count as "in use", a live listener still does (Linux refuses the bind then).
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError as exc:
            if exc.errno == errno.EADDRINUSE:
                raise ServiceError(
                    f"tcp/{host}:{port} is already in use (another router or demo running?); "
                    f"stop it or choose another port with --listen tcp/{host}:PORT"
                ) from None
            raise ServiceError(f"cannot listen on tcp/{host}:{port}: {exc.strerror}") from None


def wait_for_port(
    host: str,
    port: int,
    *,
    timeout_s: float,
    alive: Callable[[], bool] = lambda: True,
    stop: threading.Event | None = None,
) -> bool:
    """Wait until something accepts TCP connections on ``host:port``; True once it does, False if ``stop``
    was set first (a Ctrl-C while the router starts).

    Raises:
        ServiceError: after ``timeout_s`` seconds, or as soon as ``alive()`` turns False (the process that
            should listen has died).
    """
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            pass
        if not alive():
            raise ServiceError(f"the process meant to listen on tcp/{host}:{port} exited")
        if time.monotonic() > deadline:
            raise ServiceError(f"nothing listens on tcp/{host}:{port} after {timeout_s:.0f} s")
        if stop is None:
            time.sleep(0.05)
        elif stop.wait(0.05):
            return False


@dataclass
class ManagedProcess:
    """A started child: its spec, its Popen and its log file."""

    spec: ServiceSpec
    popen: subprocess.Popen[bytes]
    log_path: Path
    _log_file: IO[bytes] | None = field(default=None, repr=False)

    def alive(self) -> bool:
        """True while the process runs."""
        return self.popen.poll() is None

    def tail(self, lines: int = 15) -> str:
        """The last lines of the process's log (empty if unreadable)."""
        try:
            text = self.log_path.read_text(errors="replace")
        except OSError:
            return ""
        return "\n".join(text.splitlines()[-lines:])

    def close_log(self) -> None:
        """Close the log file and the lifeline (call once the process has exited)."""
        if self._log_file is not None:
            self._log_file.close()
            self._log_file = None
        if self.popen.stdin is not None and not self.popen.stdin.closed:
            with contextlib.suppress(OSError):
                self.popen.stdin.close()


class ProcessGroup:
    """Starts children and stops them in reverse order of start, each with SIGTERM then SIGKILL."""

    def __init__(self, *, log_dir: Path, python: str = sys.executable, env: dict[str, str] | None = None) -> None:
        self.log_dir = log_dir
        self.python = python
        self.env = dict(os.environ if env is None else env)
        # Children log to files; unbuffered so a tail shows what happened just before a crash.
        self.env["PYTHONUNBUFFERED"] = "1"
        # Each child watches its stdin, the lifeline pipe the demo holds (module docstring). Imported here: the
        # runtime brings Zenoh, and `import services.demo` must stay quick (see services.demo).
        from services.runtime import LIFELINE_ENV

        self.env[LIFELINE_ENV] = "1"
        self.processes: list[ManagedProcess] = []

    def start(self, spec: ServiceSpec) -> ManagedProcess:
        """Start ``python -m <spec.module> <spec.args...>``.

        Raises:
            ServiceError: the process could not be started.
        """
        self.log_dir.mkdir(parents=True, exist_ok=True)
        log_path = self.log_dir / f"{spec.name}.log"
        log_file = log_path.open("wb")
        cmd = [self.python, "-m", spec.module, *spec.args]
        try:
            # stdin=PIPE: the lifeline. Its write end is ours alone (non-inheritable, PEP 446, and close_fds):
            # nothing is ever written to it, it only closes when we exit.
            popen = subprocess.Popen(
                cmd,
                stdin=subprocess.PIPE,
                stdout=log_file,
                stderr=subprocess.STDOUT,
                env=self.env,
                start_new_session=True,  # Ctrl-C reaches the demo only; it stops children in order
            )
        except OSError as exc:
            log_file.close()
            raise ServiceError(f"cannot start {spec.name} ({' '.join(cmd)}): {exc}") from None
        proc = ManagedProcess(spec=spec, popen=popen, log_path=log_path, _log_file=log_file)
        self.processes.append(proc)
        log.info("started %s (pid %d): %s", spec.name, popen.pid, " ".join(cmd[1:]))
        return proc

    def dead(self) -> list[ManagedProcess]:
        """Children that have exited."""
        return [p for p in self.processes if not p.alive()]

    @staticmethod
    def _signal_group(proc: ManagedProcess, sig: int) -> None:
        # The child leads its own process group (start_new_session): signal exactly that group.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.popen.pid, sig)

    def stop(self, procs: Sequence[ManagedProcess], *, timeout_s: float = 5.0) -> dict[str, int]:
        """SIGTERM ``procs`` together, wait up to ``timeout_s``, SIGKILL the rest; return exit codes by name.

        Bounded: at most ``timeout_s`` plus :data:`KILL_WAIT_S` (a process that a SIGKILL does not end at once
        is in an uninterruptible system call; it is reported with code -9 and left to the kernel).
        """
        for p in procs:
            if p.alive():
                self._signal_group(p, signal.SIGTERM)
        deadline = time.monotonic() + timeout_s
        codes: dict[str, int] = {}
        for p in procs:
            try:
                codes[p.spec.name] = p.popen.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                log.warning("%s did not stop within %.0f s: killing it", p.spec.name, timeout_s)
                self._signal_group(p, signal.SIGKILL)
                try:
                    codes[p.spec.name] = p.popen.wait(timeout=KILL_WAIT_S)
                except subprocess.TimeoutExpired:
                    log.error("%s (pid %d) still there %.0f s after SIGKILL", p.spec.name, p.popen.pid, KILL_WAIT_S)
                    codes[p.spec.name] = -signal.SIGKILL
            p.close_log()
        return codes

    def stop_all(self, *, last: Sequence[str] = ("router",), timeout_s: float = 5.0) -> dict[str, int]:
        """Stop every child, those named in ``last`` (the router) after all the others."""
        first = [p for p in self.processes if p.spec.name not in last]
        final = [p for p in self.processes if p.spec.name in last]
        codes = self.stop(first, timeout_s=timeout_s)
        codes.update(self.stop(final, timeout_s=timeout_s))
        return codes
