"""The messaging seam: :class:`Bus` (interface), ``services.bus.zenoh_bus.ZenohBus`` (Zenoh) and
``services.bus.fake.FakeBus`` (in memory, for unit tests; only tests import it).
Services get a bus from :func:`services.runtime.open_bus`.

``intersects(a, b)`` and ``check_key_expr(k)`` are Zenoh's key-expression rules in pure Python (tested
against ``zenoh.KeyExpr``), for code that must match keys itself. The Zenoh adapter is
not imported here, so unit tests that only use the fake never load Zenoh; neither is the fake, so services
never load it.
"""

from __future__ import annotations

from services.bus.base import (
    JSON,
    TEXT,
    Bus,
    Handle,
    LivelinessCallback,
    LivelinessEvent,
    Query,
    QueryHandler,
    Reply,
    Sample,
    SampleCallback,
)
from services.bus.keyexpr import check_key_expr, intersects

__all__ = [
    "JSON",
    "TEXT",
    "Bus",
    "Handle",
    "LivelinessCallback",
    "LivelinessEvent",
    "Query",
    "QueryHandler",
    "Reply",
    "Sample",
    "SampleCallback",
    "check_key_expr",
    "intersects",
]
