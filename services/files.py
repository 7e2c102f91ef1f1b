"""Files named on the command line, read once at the edge (the parsing itself is pure, in :mod:`common`).

:func:`load_scenario` is the one scenario loader of every subcommand that takes ``--scenario`` (boat, sim, demo);
:func:`read_at_file` the one reader of ``@FILE`` options (a secret given as a file keeps it out of the process
list: bridge and signalk ``--token``, traffic ``--websocket-subscribe``). Each failure is a
:class:`common.errors.ConfigError` whose text names the file, so the CLI exits 2 with it.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Callable
from pathlib import Path

from common.errors import ConfigError
from common.scenario import Scenario, parse_scenario

__all__ = ["at_file_arg", "load_scenario", "read_at_file"]


def _read_text(name: str) -> str:
    try:
        data = Path(name).read_bytes()
    except OSError as exc:
        raise ConfigError(f"{name}: cannot read: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = exc.object[exc.start : exc.start + 1]
        raise ConfigError(f"{name}: not UTF-8 text (byte {exc.start} is {bad!r})") from None


def read_at_file(option: str, value: str, *, required: bool = False) -> str:
    """The text of an ``@FILE`` option value: the file's UTF-8 content, stripped of surrounding whitespace (the
    newline an editor adds); a value without ``@`` is the text itself, unless ``required``.

    Raises:
        ConfigError: naming ``option``, for a value without ``@`` when ``required``, an empty file name, or a
            file that is empty; naming the file, for one that cannot be read or is not UTF-8.
    """
    if not value.startswith("@"):
        if required:
            raise ConfigError(f"{option}: expected @FILE (a file holding the value), got text")
        return value
    name = value[1:]
    if not name:
        raise ConfigError(f"{option}: expected @FILE, got '@' alone")
    text = _read_text(name).strip()
    if not text:
        raise ConfigError(f"{option}: {name} is empty")
    return text


def at_file_arg(option: str) -> Callable[[str], str]:
    """argparse type over :func:`read_at_file` with ``required``: ``@FILE`` -> the file's stripped text."""

    def parse(value: str) -> str:
        try:
            return read_at_file(option, value, required=True)
        except ConfigError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None

    return parse


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises:
        ConfigError: the file cannot be read, is not UTF-8 text or is not a valid scenario (invalid TOML, a
            field out of range); the message starts with the path and names the key.
    """
    name = os.fspath(path)
    return parse_scenario(_read_text(name), source=name)
