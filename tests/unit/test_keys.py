"""The key space of docs/contract.md §4: exact keys, selectors (checked with zenoh.KeyExpr), parsing, validation."""

from __future__ import annotations

import string

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st

from common.errors import InvalidArgumentError
from common.keys import BOAT_TOPICS, DEFAULT_PREFIX, ID_PATTERN, KEYS, KeySpace, ParsedKey, check_id, check_prefix

_ID_CHARS = string.ascii_letters + string.digits + "_.-"


def test_keys_are_exactly_the_contract_table() -> None:
    assert KEYS.prefix == DEFAULT_PREFIX == "sailfleet"
    assert KEYS.root == "sailfleet/@v1"
    assert KEYS.sensors("b1") == "sailfleet/@v1/boat/b1/sensors"
    assert KEYS.command("b1") == "sailfleet/@v1/boat/b1/command"
    assert KEYS.status("b1") == "sailfleet/@v1/boat/b1/status"
    assert KEYS.mission("b1") == "sailfleet/@v1/boat/b1/mission"
    assert KEYS.safety("b1") == "sailfleet/@v1/boat/b1/safety"
    assert KEYS.ais_nmea("rx-1") == "sailfleet/@v1/ais/nmea/rx-1"
    assert KEYS.contacts() == "sailfleet/@v1/traffic/contacts"
    assert KEYS.alive("boat", "b1") == "sailfleet/@v1/alive/boat/b1"
    assert KeySpace("test/run_7").status("x") == "test/run_7/@v1/boat/x/status"


def test_the_traffic_health_extension_key() -> None:
    # Not in docs/contract.md §4: the traffic service's own health (docs/traffic.md §7), one key per service.
    assert KEYS.traffic_health("shard-0-of-1") == "sailfleet/@v1/traffic/health/shard-0-of-1"
    assert KEYS.all_traffic_health() == "sailfleet/@v1/traffic/health/*"
    assert KEYS.parse(KEYS.traffic_health("s1")) == ParsedKey(kind="traffic_health", id="s1")
    with pytest.raises(InvalidArgumentError, match="service_id"):
        KEYS.traffic_health("a/b")
    with pytest.raises(InvalidArgumentError):
        KEYS.parse("sailfleet/@v1/traffic/health/a/b")


def test_the_encounters_extension_key() -> None:
    # Not in docs/contract.md §4: encounter events (docs/encounters.md), one key per source.
    assert KEYS.encounters("sim") == "sailfleet/@v1/encounters/sim"
    assert KEYS.all_encounters() == "sailfleet/@v1/encounters/*"
    assert KEYS.parse(KEYS.encounters("traffic")) == ParsedKey(kind="encounters", id="traffic")
    with pytest.raises(InvalidArgumentError, match="source"):
        KEYS.encounters("a/*")
    with pytest.raises(InvalidArgumentError):
        KEYS.parse("sailfleet/@v1/encounters/a/b")


def _all_keys(ks: KeySpace, ident: str) -> list[str]:
    return [
        *(ks.boat(t, ident) for t in BOAT_TOPICS),
        ks.ais_nmea(ident),
        ks.contacts(),
        ks.alive("boat", ident),
        ks.traffic_health(ident),
        ks.encounters(ident),
    ]


def _all_selectors(ks: KeySpace) -> list[str]:
    return [
        *(ks.all_boats(t) for t in BOAT_TOPICS),
        ks.one_boat("b1"),
        ks.all_ais(),
        ks.all_alive(),
        ks.all_alive("boat"),
        ks.all_traffic_health(),
        ks.all_encounters(),
        ks.everything(),
    ]


@pytest.mark.parametrize("prefix", ["sailfleet", "a/b/c", "x_1.2-3"])
def test_every_key_and_selector_is_a_canonical_zenoh_key_expression(prefix: str) -> None:
    ks = KeySpace(prefix)
    for key in [*_all_keys(ks, "b1"), *_all_selectors(ks)]:
        assert str(zenoh.KeyExpr(key)) == key
        assert str(zenoh.KeyExpr.autocanonize(key)) == key


def test_selectors_select_what_they_say_and_nothing_else() -> None:
    ks = KEYS
    other = KeySpace("other")
    for topic in BOAT_TOPICS:
        sel = zenoh.KeyExpr(ks.all_boats(topic))
        assert sel.intersects(ks.boat(topic, "b1"))
        assert sel.intersects(ks.boat(topic, "zz.9"))
        assert not any(sel.intersects(ks.boat(t, "b1")) for t in BOAT_TOPICS if t != topic)
        assert not sel.intersects(other.boat(topic, "b1"))
    assert all(zenoh.KeyExpr(ks.one_boat("b1")).intersects(ks.boat(t, "b1")) for t in BOAT_TOPICS)
    assert not zenoh.KeyExpr(ks.one_boat("b1")).intersects(ks.status("b2"))
    ais = zenoh.KeyExpr(ks.all_ais())
    assert ais.intersects(ks.ais_nmea("a"))
    assert ais.intersects("sailfleet/@v1/ais/nmea/site/rx2")
    assert not ais.intersects(ks.contacts())
    assert zenoh.KeyExpr(ks.all_alive("boat")).intersects(ks.alive("boat", "b1"))
    assert not zenoh.KeyExpr(ks.all_alive("boat")).intersects(ks.alive("traffic", "t"))
    everything = zenoh.KeyExpr(ks.everything())
    assert all(everything.intersects(k) for k in _all_keys(ks, "b1"))


def test_version_chunk_is_verbatim_so_plain_wildcards_do_not_see_it() -> None:
    # A recorder subscribing to "sailfleet/**" would see nothing of v1: it must use KEYS.everything().
    assert not zenoh.KeyExpr("sailfleet/**").intersects(KEYS.status("b1"))
    assert not zenoh.KeyExpr("sailfleet/*/boat/b1/status").intersects(KEYS.status("b1"))
    assert not zenoh.KeyExpr("sailfleet/@v2/**").intersects(KEYS.status("b1"))


@given(st.text(alphabet=_ID_CHARS, min_size=1, max_size=64).filter(lambda s: s[0] not in ".-"))
def test_parse_inverts_every_key(ident: str) -> None:
    for topic in BOAT_TOPICS:
        assert KEYS.parse(KEYS.boat(topic, ident)) == ParsedKey(kind=topic, id=ident)
    assert KEYS.parse(KEYS.ais_nmea(ident)) == ParsedKey(kind="ais_nmea", id=ident)
    assert KEYS.parse(KEYS.alive("sim", ident)) == ParsedKey(kind="alive", id=ident, role="sim")
    assert KEYS.parse(KEYS.contacts()) == ParsedKey(kind="contacts", id=None)
    assert KEYS.parse(KEYS.encounters(ident)) == ParsedKey(kind="encounters", id=ident)
    zenoh.KeyExpr(KEYS.status(ident))  # an id that passes check_id is always a valid chunk


def test_parse_multi_chunk_ais_source() -> None:
    assert KEYS.parse("sailfleet/@v1/ais/nmea/site/rx2") == ParsedKey(kind="ais_nmea", id="site/rx2")


@pytest.mark.parametrize(
    "key",
    [
        "sailfleet/@v1/boat/b1/steering",
        "sailfleet/@v1/boat/b1",
        "sailfleet/@v1/boat/a/b/status",
        "sailfleet/@v1/boat/*/status",
        "sailfleet/@v1/traffic/contacts/x",
        "sailfleet/@v1/alive/boat",
        "sailfleet/@v1/alive/boat/b1/x",
        "sailfleet/@v1/ais/nmea",
        "sailfleet/@v2/boat/b1/status",
        "other/@v1/boat/b1/status",
        "sailfleet/@v1",
        "",
    ],
)
def test_parse_rejects_foreign_or_malformed_keys(key: str) -> None:
    with pytest.raises(InvalidArgumentError, match=r"^key: "):
        KEYS.parse(key)


BAD_IDS = ["", "a/b", "*", "**", "a*", "$*", "a$b", "a?b", "a#b", "a b", "a\tb", "@v1", "-x", ".", "..", "a" * 65, "é"]


@pytest.mark.parametrize("bad", BAD_IDS)
def test_bad_ids_are_rejected_by_every_builder(bad: str) -> None:
    with pytest.raises(InvalidArgumentError, match=r"^boat_id: "):
        KEYS.status(bad)
    with pytest.raises(InvalidArgumentError, match=r"^source: "):
        KEYS.ais_nmea(bad)
    with pytest.raises(InvalidArgumentError, match=r"^role: "):
        KEYS.alive(bad, "x")
    with pytest.raises(InvalidArgumentError, match=r"^service_id: "):
        KEYS.alive("boat", bad)
    with pytest.raises(InvalidArgumentError):
        check_id("boat_id", bad)


def test_check_id_rejects_non_strings_and_names_the_argument() -> None:
    with pytest.raises(InvalidArgumentError, match=r"^boat_id: expected a string, got int"):
        check_id("boat_id", 7)
    assert check_id("x", "a" * 64) == "a" * 64
    assert ID_PATTERN.startswith("^")


@pytest.mark.parametrize("bad", ["", "a//b", "/a", "a/", "a/*", "a/**", "a/@v1", "a b", "a?", "x" * 129, "a/-b"])
def test_bad_prefixes_are_rejected(bad: str) -> None:
    with pytest.raises(InvalidArgumentError, match=r"^prefix: "):
        KeySpace(bad)
    with pytest.raises(InvalidArgumentError, match=r"^prefix: "):
        check_prefix(bad)


def test_bad_topic_is_rejected() -> None:
    with pytest.raises(InvalidArgumentError, match=r"^topic: "):
        KEYS.boat("steering", "b1")  # type: ignore[arg-type]
    with pytest.raises(InvalidArgumentError, match=r"^topic: "):
        KEYS.all_boats("steering")  # type: ignore[arg-type]


def test_keyspaces_compare_by_prefix() -> None:
    assert KeySpace("a") == KeySpace("a") != KeySpace("b")
    assert len({KeySpace("a"), KeySpace("a")}) == 1
    assert repr(KeySpace("a")) == "KeySpace(prefix='a')"
