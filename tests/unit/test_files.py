"""The one scenario loader (services.files.load_scenario): every failure a ConfigError naming the file."""

from __future__ import annotations

from pathlib import Path

import pytest

from common.errors import ConfigError
from services.files import load_scenario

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
