"""Files named on the command line, read once at the edge (the parsing itself is pure, in :mod:`common`).

:func:`load_scenario` is the one scenario loader of every subcommand that takes ``--scenario`` (boat, sim, demo);
:func:`read_at_file` the one reader of ``@FILE`` options (a secret given as a file keeps it out of the process
list: bridge and signalk ``--token``, traffic ``--websocket-subscribe``). Each failure is a
:class:`common.errors.ConfigError` whose text names the file, so the CLI exits 2 with it.
"""

from __future__ import annotations

import argparse
import os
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


def _at_file(value: str, *, required: bool) -> str:
    if not value.startswith("@"):
        if required:
            raise ConfigError("expected @FILE (a file holding the value), got text")
        return value
    name = value[1:]
    if not name:
        raise ConfigError("expected @FILE, got '@' alone")
    text = _read_text(name).strip()
    if not text:
        raise ConfigError(f"{name} is empty")
    return text


def read_at_file(option: str, value: str, *, required: bool = False) -> str:
    """The text of an ``@FILE`` option value: the file's UTF-8 content, stripped of surrounding whitespace (the
    newline an editor adds); a value without ``@`` is the text itself, unless ``required``.

    Raises:
        ConfigError: starting with ``option``, then the file's name where there is one: a value without ``@``
            when ``required``, ``@`` alone, a file that cannot be read, is not UTF-8 or is empty.
    """
    try:
        return _at_file(value, required=required)
    except ConfigError as exc:
        raise ConfigError(f"{option}: {exc}") from None


def at_file_arg(value: str) -> str:
    """argparse type: ``@FILE`` -> the file's stripped text (:func:`read_at_file` with ``required``; argparse
    names the option in its message)."""
    try:
        return _at_file(value, required=True)
    except ConfigError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def load_scenario(path: str | os.PathLike[str]) -> Scenario:
    """Read and validate a scenario TOML file.

    Raises:
        ConfigError: the file cannot be read, is not UTF-8 text or is not a valid scenario (invalid TOML, a
            field out of range); the message starts with the path and names the key.
    """
    name = os.fspath(path)
    return parse_scenario(_read_text(name), source=name)
