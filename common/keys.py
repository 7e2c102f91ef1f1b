"""The Zenoh key space of docs/contract.md §4, under a configurable prefix.

Every key is ``{prefix}/@v1/...``::

    {prefix}/@v1/boat/{id}/sensors      SensorFrame          simulator or sensors -> boat
    {prefix}/@v1/boat/{id}/command      ActuatorCommand      boat -> simulator or actuators
    {prefix}/@v1/boat/{id}/status       BoatStatus           boat -> shore (also a queryable: the latest)
    {prefix}/@v1/boat/{id}/mission      Mission              shore -> boat (queryable: the current one)
    {prefix}/@v1/boat/{id}/safety       SafetyVerdict        traffic -> boat
    {prefix}/@v1/ais/nmea/{source}      NMEA 0183 text       AIS receivers, simulator -> traffic
    {prefix}/@v1/traffic/contacts       ContactSnapshot      traffic -> monitor
    {prefix}/@v1/traffic/health/{id}    TrafficHealth        traffic -> monitor (extension, docs/contract.md §5)
    {prefix}/@v1/encounters/{source}    EncounterEvent       simulator, traffic -> monitor (extension)
    {prefix}/@v1/alive/{role}/{id}      liveliness token     every service

``@v1`` is a Zenoh *verbatim* chunk: wildcards never match it, so ``sailfleet/**`` does **not** select
version-1 keys (write ``sailfleet/@v1/**``) and a future ``@v2`` tree can run beside this one without either
side seeing the other's payloads.

Ids (boat ids, AIS source names, service roles and ids) are single key chunks matching :data:`ID_PATTERN`
(letters, digits, ``_``, ``.``, ``-``; 1 to 64 characters; not starting with ``.`` or ``-``). That is stricter
than Zenoh requires (it forbids ``/ * $ ? # @`` and whitespace) so an id can never turn a key into a
wildcard, a verbatim chunk or an invalid expression, and is also safe in file names and URLs.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Final, Literal, get_args

from common.errors import InvalidArgumentError

__all__ = [
    "BOAT_TOPICS",
    "DEFAULT_PREFIX",
    "ID_PATTERN",
    "KEYS",
    "VERSION_CHUNK",
    "BoatTopic",
    "KeyKind",
    "KeySpace",
    "ParsedKey",
    "check_id",
    "check_prefix",
]

DEFAULT_PREFIX: Final = "sailfleet"
VERSION_CHUNK: Final = "@v1"
#: A safe key chunk: what boat ids, AIS source names, service roles and service ids must match.
ID_PATTERN: Final = r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$"
_ID_RE: Final = re.compile(ID_PATTERN)
_PREFIX_CHUNK_RE: Final = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_MAX_PREFIX_LEN: Final = 128

BoatTopic = Literal["sensors", "command", "status", "mission", "safety"]
BOAT_TOPICS: Final[tuple[BoatTopic, ...]] = get_args(BoatTopic)
#: What a key of our space is: one of the boat topics, or "ais_nmea", "contacts", "alive", "traffic_health".
KeyKind = Literal[
    "sensors",
    "command",
    "status",
    "mission",
    "safety",
    "ais_nmea",
    "contacts",
    "alive",
    "traffic_health",
    "encounters",
]


def check_id(name: str, value: object) -> str:
    """Return ``value`` if it is a safe single key chunk (:data:`ID_PATTERN`).

    Raises:
        InvalidArgumentError: naming ``name``, for a non-string, an empty or overlong id, or a character
            outside letters, digits, ``_``, ``.`` and ``-`` (so never ``/ * $ ? # @`` or whitespace).
    """
    if not isinstance(value, str):
        raise InvalidArgumentError(name, f"expected a string, got {type(value).__name__}")
    if not _ID_RE.fullmatch(value):
        raise InvalidArgumentError(
            name, f"must be 1-64 of [A-Za-z0-9_.-], not starting with '.' or '-' (got {value!r})"
        )
    return value


def check_prefix(prefix: object) -> str:
    """Return ``prefix`` if it is one or more '/'-separated safe chunks (no wildcards, no '@', no empty chunk).

    Raises:
        InvalidArgumentError: naming ``prefix``.
    """
    if not isinstance(prefix, str):
        raise InvalidArgumentError("prefix", f"expected a string, got {type(prefix).__name__}")
    if not prefix or len(prefix) > _MAX_PREFIX_LEN:
        raise InvalidArgumentError("prefix", f"must have 1-{_MAX_PREFIX_LEN} characters (got {prefix!r})")
    for chunk in prefix.split("/"):
        if not _PREFIX_CHUNK_RE.fullmatch(chunk):
            raise InvalidArgumentError(
                "prefix",
                f"chunk {chunk!r} must be non-empty [A-Za-z0-9_.-], not starting with '.' or '-' (got {prefix!r})",
            )
    return prefix


@dataclass(frozen=True, slots=True)
class ParsedKey:
    """A key of our space taken apart.

    ``id`` is the boat id (boat topics), the AIS source (``ais_nmea``; may contain '/' when an outside
    receiver publishes below ``ais/nmea``), the service id (``alive``, ``traffic_health``), the source
    (``encounters``) or ``None`` (``contacts``);
    ``role`` is set only for ``alive``.
    """

    kind: KeyKind
    id: str | None
    role: str | None = None


class KeySpace:
    """Keys and selectors of docs/contract.md §4 under ``prefix`` (default ``sailfleet``).

    Every method validates its ids with :func:`check_id` and raises InvalidArgumentError naming the
    argument. The returned strings are valid, canonical Zenoh key expressions.
    """

    __slots__ = ("_root", "prefix")

    def __init__(self, prefix: str = DEFAULT_PREFIX) -> None:
        self.prefix: Final = check_prefix(prefix)
        self._root = f"{prefix}/{VERSION_CHUNK}"

    def __repr__(self) -> str:
        return f"KeySpace(prefix={self.prefix!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, KeySpace) and other.prefix == self.prefix

    def __hash__(self) -> int:
        return hash(self.prefix)

    @property
    def root(self) -> str:
        """``{prefix}/@v1``: every key of this space starts with it."""
        return self._root

    # -- single keys -----------------------------------------------------------------------------------
    def boat(self, topic: BoatTopic, boat_id: str) -> str:
        """``{root}/boat/{boat_id}/{topic}`` for one of :data:`BOAT_TOPICS`."""
        if topic not in BOAT_TOPICS:
            raise InvalidArgumentError("topic", f"must be one of {BOAT_TOPICS} (got {topic!r})")
        return f"{self._root}/boat/{check_id('boat_id', boat_id)}/{topic}"

    def sensors(self, boat_id: str) -> str:
        """Key of a boat's SensorFrame stream."""
        return self.boat("sensors", boat_id)

    def command(self, boat_id: str) -> str:
        """Key of a boat's ActuatorCommand stream."""
        return self.boat("command", boat_id)

    def status(self, boat_id: str) -> str:
        """Key of a boat's BoatStatus stream (and of its queryable answering the latest)."""
        return self.boat("status", boat_id)

    def mission(self, boat_id: str) -> str:
        """Key of a boat's Mission (put to change it; queryable answers the current one)."""
        return self.boat("mission", boat_id)

    def safety(self, boat_id: str) -> str:
        """Key of a boat's SafetyVerdict stream."""
        return self.boat("safety", boat_id)

    def ais_nmea(self, source: str) -> str:
        """Key of raw NMEA text from one AIS receiver (``text/plain``)."""
        return f"{self._root}/ais/nmea/{check_id('source', source)}"

    def contacts(self) -> str:
        """Key of the traffic service's ContactSnapshot."""
        return f"{self._root}/traffic/contacts"

    def traffic_health(self, service_id: str) -> str:
        """Key of one traffic service's TrafficHealth (an extension key: boats never read it)."""
        return f"{self._root}/traffic/health/{check_id('service_id', service_id)}"

    def encounters(self, source: str) -> str:
        """Key of the EncounterEvents computed by ``source`` (``sim``, ``traffic``; an extension key)."""
        return f"{self._root}/encounters/{check_id('source', source)}"

    def truth(self) -> str:
        """``{root}/sim/truth``: the simulator's ground truth (:class:`common.messages.SimTruth`; an extension key
        for tests and tools, never read by services that sail)."""
        return f"{self._root}/sim/truth"

    def advice(self, service_id: str, boat_id: str) -> str:
        """``{root}/traffic/advice/{service_id}/{boat_id}``: where ``--advisory`` publishes verdicts (an extension
        key no boat reads; one subtree per service, so that replicas with other settings can be compared)."""
        return f"{self._root}/traffic/advice/{check_id('service_id', service_id)}/{check_id('boat_id', boat_id)}"

    def alive(self, role: str, service_id: str) -> str:
        """Key of the liveliness token of one running service."""
        return f"{self._root}/alive/{check_id('role', role)}/{check_id('service_id', service_id)}"

    # -- selectors (key expressions with wildcards) ----------------------------------------------------
    def all_boats(self, topic: BoatTopic) -> str:
        """``{root}/boat/*/{topic}``: one topic of every boat."""
        if topic not in BOAT_TOPICS:
            raise InvalidArgumentError("topic", f"must be one of {BOAT_TOPICS} (got {topic!r})")
        return f"{self._root}/boat/*/{topic}"

    def one_boat(self, boat_id: str) -> str:
        """``{root}/boat/{boat_id}/*``: every topic of one boat."""
        return f"{self._root}/boat/{check_id('boat_id', boat_id)}/*"

    def all_ais(self) -> str:
        """``{root}/ais/nmea/**``: NMEA from every source (also sources that publish below a sub-path)."""
        return f"{self._root}/ais/nmea/**"

    def all_alive(self, role: str | None = None) -> str:
        """``{root}/alive/**`` (every service) or ``{root}/alive/{role}/*`` (every service of one role)."""
        if role is None:
            return f"{self._root}/alive/**"
        return f"{self._root}/alive/{check_id('role', role)}/*"

    def all_traffic_health(self) -> str:
        """``{root}/traffic/health/*``: the TrafficHealth of every traffic service."""
        return f"{self._root}/traffic/health/*"

    def all_encounters(self) -> str:
        """``{root}/encounters/*``: the EncounterEvents of every source."""
        return f"{self._root}/encounters/*"

    def everything(self) -> str:
        """``{root}/**``: every key of this space (a recorder's selector)."""
        return f"{self._root}/**"

    # -- parsing ---------------------------------------------------------------------------------------
    def parse(self, key: str) -> ParsedKey:
        """Take a concrete key of this space apart.

        Raises:
            InvalidArgumentError: naming ``key``, when it is outside this space or not of a known shape.
        """
        head = self._root + "/"
        if not isinstance(key, str) or not key.startswith(head):
            raise InvalidArgumentError("key", f"not under {head!r} (got {key!r})")
        parts = key[len(head) :].split("/")
        match parts:
            case ["boat", boat_id, topic] if topic in BOAT_TOPICS:
                check_id("key", boat_id)
                return ParsedKey(kind=topic, id=boat_id)
            case ["ais", "nmea", *source] if source and all(source):
                return ParsedKey(kind="ais_nmea", id="/".join(source))
            case ["traffic", "contacts"]:
                return ParsedKey(kind="contacts", id=None)
            case ["traffic", "health", service_id]:
                check_id("key", service_id)
                return ParsedKey(kind="traffic_health", id=service_id)
            case ["encounters", source]:
                check_id("key", source)
                return ParsedKey(kind="encounters", id=source)
            case ["alive", role, service_id]:
                check_id("key", role)
                check_id("key", service_id)
                return ParsedKey(kind="alive", id=service_id, role=role)
        raise InvalidArgumentError("key", f"not a key of the sailfleet space (got {key!r})")


#: The key space under the default prefix.
KEYS: Final = KeySpace()
