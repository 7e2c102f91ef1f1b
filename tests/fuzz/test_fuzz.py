"""The fuzz harness: its mutation engine, its corpus, and a short black-box campaign against every service.

The long campaign (>= 1,000,000 inputs) is ``make fuzz`` (``python -m tests.fuzz``); see docs/fuzzing.md.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest

from tests.fuzz import mutate as mu
from tests.fuzz import seeds
from tests.fuzz.harness import CORPUS_DIR, Campaign, Input, crash_signature, known_crasher, load_corpus, save_input

pytestmark = pytest.mark.integration

_CHANNELS = {
    "traffic.udp", "traffic.tcp", "traffic.ais", "traffic.status", "traffic.status-key", "traffic.sensors",
    "traffic.safety", "traffic.mission", "traffic.alive", "boat.sensors", "boat.mission", "boat.safety",
    "boat.query", "sim.command", "monitor.status", "monitor.command", "monitor.mission", "monitor.safety",
    "monitor.contacts", "monitor.alive", "monitor.http",
}  # fmt: skip


def _mutants(seed: int) -> list[bytes]:
    rng = random.Random(seed)
    line = seeds.nmea_seeds()[0]
    status = seeds.message_seeds("b1")["BoatStatus"][0]
    scenario = seeds.scenario_seeds()[0][1]
    out: list[bytes] = []
    for _ in range(50):
        out += [
            mu.mutate_nmea(rng, line),
            mu.mutate_json(rng, status),
            mu.mutate_toml(rng, scenario),
            mu.mutate_bytes(rng, line),
        ]
    return out


def test_the_mutation_engine_is_reproducible_from_its_seed() -> None:
    assert _mutants(5) == _mutants(5)
    assert _mutants(5) != _mutants(6)


def _checksums_ok(line: bytes) -> bool:
    """Whether the sentence's checksum, and its tag block's if it has one, match (as the parser tests them)."""
    line = line.strip()
    try:
        if line.startswith(b"\\"):
            end = line.find(b"\\", 1)
            body, _, hh = line[1:end].rpartition(b"*")
            if end < 0 or len(hh) != 2 or mu.nmea_checksum(body) != int(hh, 16):
                return False
            line = line[end + 1 :]
        body, star, rest = line[1:].partition(b"*")
        return bool(star) and len(rest) >= 2 and mu.nmea_checksum(body) == int(rest[:2], 16)
    except ValueError:
        return False


def test_most_nmea_mutants_get_past_the_checksums_and_many_differ_from_their_seed() -> None:
    rng = random.Random(1)
    corpus = [ln for ln in seeds.nmea_seeds() if _checksums_ok(ln)]
    pairs = [(ln, mu.mutate_nmea(rng, ln)) for ln in rng.choices(corpus, k=2000)]
    passing = sum(_checksums_ok(m) for _, m in pairs)
    changed = sum(m.strip() != ln.strip() for ln, m in pairs)
    assert passing > 0.7 * len(pairs), passing
    assert changed > 0.9 * len(pairs), changed
    tags = [m for _, m in pairs if m.startswith(b"\\")]
    assert any(not t.isascii() for t in tags)
    assert any(b"c:" + b"9" * 300 in t for t in tags)


def test_json_mutants_cover_the_kinds_of_bad_input() -> None:
    rng = random.Random(2)
    seed = seeds.message_seeds("b1")["SensorFrame"][0]
    out = [mu.mutate_json(rng, seed) for _ in range(3000)]
    texts = [o.decode("utf-8", "replace") for o in out]
    assert any(len(o) > 1_000_000 for o in out)  # huge payloads
    assert any(o.startswith(b"[[[[") for o in out)  # deep nesting
    assert any("NaN" in t or "Infinity" in t for t in texts)  # non-finite numbers
    assert any(b"\xff" in o or b"\xc0\x80" in o for o in out)  # not UTF-8
    decoded = []
    for o in out:
        try:
            decoded.append(json.loads(o))
        except (ValueError, RecursionError):
            continue
    assert any(isinstance(d, dict) and set(seed) - set(d) for d in decoded)  # a field deleted
    assert any(isinstance(d, dict) and isinstance(d.get("lat_deg"), str) for d in decoded)  # a type swapped


def test_the_corpus_loads_and_holds_the_tag_blocks_of_issue_13(tmp_path: Path) -> None:
    corpus = load_corpus(CORPUS_DIR)
    assert corpus
    assert {item.channel for _, item in corpus} <= _CHANNELS
    assert sum(known_crasher(item) for _, item in corpus) >= 4
    item = Input("boat.sensors", b"\x00\xff{\n--\n", "fz-boat/@v1/boat/reach/sensors")
    ((_path, back),) = load_corpus(save_input(tmp_path, item, "a note").parent)
    assert back == item


def test_crash_signatures_name_the_exception_and_the_last_frame() -> None:
    out = (
        'x INFO up\nTraceback (most recent call last):\n  File "/a/services/x.py", line 3, in main\n    f()\n'
        '  File "/a/common/ais/nmea.py", line 226, in _parse_tag_block\n    source = value.decode("ascii")\n'
        "UnicodeDecodeError: 'ascii' codec can't decode byte 0xe9\n"
    )
    assert crash_signature(out) == "UnicodeDecodeError at nmea.py:226 (_parse_tag_block)"
    assert crash_signature("no traceback") == "exit without a traceback"


def test_a_short_campaign_finds_no_crash_and_every_service_still_works(tmp_path: Path) -> None:
    """About a minute on 2 cores: the corpus, then seeded mutants on every input of every service."""
    lines: list[str] = []
    report = Campaign(
        seed=13,
        inputs=40_000,
        max_s=40.0,
        rate=1500.0,
        files=6,
        progress_every=10_000,
        triage=False,  # bisection restarts the service a dozen times: make fuzz does it, not the bounded test
        max_restarts=1,
        save_dir=tmp_path,
        log=lines.append,
    ).run()
    table = report.table()
    print("\n".join(lines), table, sep="\n")  # shown with -s or on failure
    assert report.inputs > 10_000, table
    assert not report.failures, "\n".join([*report.failures, table])
