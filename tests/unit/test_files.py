"""The one scenario loader (services.files.load_scenario) and the one @FILE reader (read_at_file): every failure a
ConfigError naming the file or the option."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from common.errors import ConfigError
from services.files import at_file_arg, load_scenario, read_at_file

DEMO = Path(__file__).resolve().parents[2] / "deploy" / "scenarios" / "demo.toml"


def test_loads_the_demo_scenario() -> None:
    scenario = load_scenario(DEMO)
    assert scenario.boats
    assert load_scenario(str(DEMO)) == scenario


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (None, "cannot read"),
        (b"name = \xff\xfe", "not UTF-8 text"),
        (b"name = [", "not valid TOML"),
        (b'name = "x"\n', "boats"),  # valid TOML, not a valid scenario: the field errors follow the path
    ],
)
def test_failures_name_the_file(tmp_path: Path, content: bytes | None, problem: str) -> None:
    path = tmp_path / "broken.toml"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(ConfigError, match=problem) as info:
        load_scenario(path)
    assert str(info.value).startswith(f"{path}: ")


def test_a_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read") as info:
        load_scenario(tmp_path)
    assert str(tmp_path) in str(info.value)


def test_read_at_file_reads_and_strips(tmp_path: Path) -> None:
    token = tmp_path / "token"
    token.write_text("  secret-value\n")
    assert read_at_file("--token", f"@{token}") == "secret-value"
    assert at_file_arg(f"@{token}") == "secret-value"
    # Without '@' the value is the text itself, unless the option requires a file.
    assert read_at_file("--websocket-subscribe", '{"a": 1}') == '{"a": 1}'


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ("secret", r"expected @FILE"),
        ("@", r"expected @FILE, got '@' alone"),
        ("@{missing}", r"missing: cannot read"),
        ("@{empty}", r"empty is empty"),
        ("@{latin1}", r"latin1: not UTF-8 text"),
    ],
)
def test_read_at_file_refuses_naming_the_option_and_file(tmp_path: Path, value: str, message: str) -> None:
    (tmp_path / "empty").write_text("\n")
    (tmp_path / "latin1").write_bytes(b"caf\xe9")
    value = value.format(missing=tmp_path / "missing", empty=tmp_path / "empty", latin1=tmp_path / "latin1")
    with pytest.raises(ConfigError, match=r"^--token: .*" + message):
        read_at_file("--token", value, required=True)
    with pytest.raises(argparse.ArgumentTypeError, match=message):
        at_file_arg(value)
