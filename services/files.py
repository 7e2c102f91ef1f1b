"""Files named on the command line, read once at the edge (the parsing itself is pure, in :mod:`common`).

:func:`load_scenario` is the one scenario loader of every subcommand that takes ``--scenario`` (boat, sim, demo):
each failure is a :class:`common.errors.ConfigError` whose text names the file, so the CLI exits 2 with it.
"""

from __future__ import annotations

import os
from pathlib import Path

from common.errors import ConfigError
from common.scenario import Scenario, parse_scenario

__all__ = ["load_scenario"]


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises:
        ConfigError: the file cannot be read, is not UTF-8 text or is not a valid scenario (invalid TOML, a
            field out of range); the message starts with the path and names the key.
    """
    name = os.fspath(path)
    try:
        data = Path(name).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read: {exc.strerror or exc}") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = exc.object[exc.start : exc.start + 1]
        raise ConfigError(f"{name}: not UTF-8 text (byte {exc.start} is {bad!r})") from None
    return parse_scenario(text, source=name)
