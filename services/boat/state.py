"""The boat's persisted state: what a restarted boat service needs to resume its mission where it was.

One JSON file per boat, ``{state_dir}/{boat_id}.json``, holding the mission, the line follower's state (leg,
tack q, integrator z, ...), the last safety verdict and the virtual anchor. Written atomically (a temporary file
in the same directory, flushed and fsync'ed, then ``os.replace``, then the directory fsync'ed), so a kill or a
power cut at any moment leaves either the old or the new file, never a torn one.

Why a local file and not the shore (docs/boat.md): a boat at sea reboots without a link to shore more often
than with one (the reboot is often *caused* by the same power or radio trouble). The mission, the leg it had
reached and the tack it was on live on the boat, as on Vaimos; the shore's copy of the mission is only what
the shore last sent.

Boat ids are safe file names: :data:`common.keys.ID_PATTERN` allows only letters, digits, ``_``, ``.``, ``-``
and no leading ``.``.
"""

from __future__ import annotations

import contextlib
import os
import pathlib
from typing import Final

from pydantic import ValidationError

from common.boat.state import BoatState
from common.errors import ConfigError
from common.keys import check_id

__all__ = ["StateFileError", "StateStore"]

#: Largest state file read back (bytes): a mission of 1000 waypoints is about 50 kB.
_MAX_STATE_BYTES: Final = 1024 * 1024


class StateFileError(ConfigError):
    """A state file that cannot be read back (torn by hand, wrong version, wrong boat); the text names the file."""


class StateStore:
    """The state files of the boats of one process, in one directory (created if missing).

    Args:
        directory: where the files live.
        durable: fsync the file and the directory on every save (the default). Off only for large
            simulations on a laptop, where thousands of fsyncs per second cost more than they protect.

    Raises:
        ConfigError: when the directory cannot be created or is not a directory.
    """

    def __init__(self, directory: str | os.PathLike[str], *, durable: bool = True) -> None:
        self.directory = pathlib.Path(directory)
        self.durable = durable
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--state-dir {self.directory}: cannot create it ({exc.strerror})") from None
        if not self.directory.is_dir():
            raise ConfigError(f"--state-dir {self.directory}: not a directory")

    def path(self, boat_id: str) -> pathlib.Path:
        """The state file of ``boat_id``. Raises InvalidArgumentError for an id that is not a safe key chunk."""
        return self.directory / f"{check_id('boat_id', boat_id)}.json"

    def load(self, boat_id: str) -> BoatState | None:
        """Read the state of ``boat_id``; None when there is no file.

        Raises:
            StateFileError: naming the file, for a file that is not valid JSON, fails the schema, has another
                format version or belongs to another boat. The caller decides (the service logs, sets the
                file aside with :meth:`set_aside` and starts fresh).
        """
        path = self.path(boat_id)
        try:
            with path.open("rb") as fh:
                data = fh.read(_MAX_STATE_BYTES + 1)
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise StateFileError(f"{path}: cannot read it ({exc.strerror})") from None
        if len(data) > _MAX_STATE_BYTES:
            raise StateFileError(f"{path}: larger than {_MAX_STATE_BYTES} bytes")
        try:
            state = BoatState.model_validate_json(data)
        except ValidationError as exc:
            first = exc.errors(include_url=False)[0]
            loc = ".".join(str(p) for p in first["loc"]) or "(top level)"
            raise StateFileError(f"{path}: {loc}: {first['msg']}") from None
        if state.boat_id != boat_id:
            raise StateFileError(f"{path}: belongs to boat {state.boat_id!r}, not {boat_id!r}")
        return state

    def save(self, state: BoatState) -> None:
        """Write ``state`` atomically (see the module docstring).

        Raises:
            OSError: when the disk refuses (full, read-only); the previous file is then left as it was.
        """
        path = self.path(state.boat_id)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        payload = state.model_dump_json().encode()
        try:
            with tmp.open("wb") as fh:
                fh.write(payload)
                fh.flush()
                if self.durable:
                    os.fsync(fh.fileno())
            os.replace(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            raise
        if self.durable:
            self._fsync_directory()

    def set_aside(self, boat_id: str) -> pathlib.Path | None:
        """Rename an unreadable state file to ``{id}.json.bad`` (kept for a post-mortem); return the new path."""
        path = self.path(boat_id)
        bad = path.with_name(path.name + ".bad")
        try:
            os.replace(path, bad)
        except OSError:
            return None
        return bad

    def _fsync_directory(self) -> None:
        # The rename is durable only once the directory entry is on disk (POSIX); not possible on every OS.
        try:
            fd = os.open(self.directory, os.O_RDONLY)
        except OSError:
            return
        try:
            os.fsync(fd)
        except OSError:
            pass
        finally:
            os.close(fd)
