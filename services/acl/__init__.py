"""``sailfleet acl``: the secured Zenoh configurations of a sailfleet fleet: credentials, router ACL, clients.

Usage (standard library only, so it also runs on a bare host with a checkout, as
``python deploy/zenoh/acl/make_acl.py``, which calls :func:`main`)::

    sailfleet acl --boats vaimos breizh --out /etc/sailfleet/zenoh   # random passwords
    sailfleet acl --demo --sim --out deploy/zenoh/acl                # the committed demo set (from the checkout root)

What it writes into ``--out`` (every file uses zenohd configuration keys only, so the same router file serves
``sailfleet router --config FILE`` and ``zenohd -c FILE`` in the official ``eclipse/zenoh`` image):

- ``credentials.txt``: the ``user:password`` dictionary the router checks (``transport/auth/usrpwd``);
- ``router.json5`` (plain TCP + user/password), ``router-tls.json5`` (TLS + user/password),
  ``router-mtls.json5`` (mutual TLS: clients are identified by their certificate's common name): each with
  ``access_control`` (default deny, per-service rules below);
- ``clients/<user>.json5``: one client config per service user (TCP), ``clients-tls/<user>.json5`` and
  ``clients-mtls/<user>.json5`` the same for the TLS variants (certificates from deploy/certs/make-certs.sh);
- ``onboard/<boat>/router.json5``: the router on board each boat, logging in to the shore as ``boat-{id}``,
  and ``onboard/<boat>/credentials.txt``: the dictionary of that boat's users only (its host never holds
  another boat's password nor the shore router's).

Users and what the router lets them do (``R`` = ``{prefix}/@v1``; "read" = declare a subscriber and receive
puts; "serve" = declare a queryable, receive queries, send replies; "with history" / "with recovery" = also
the ``zenoh.ext`` advanced publisher's / subscriber's entities under ``KEY/@adv/**``, docs/messaging.md):

======================  ======================================================================================
``boat-{id}``           one principal per boat, for its boat service and for its onboard router (which carries
                        its bridge's traffic too): put ``R/boat/{id}/command``, ``/status`` (with history) and
                        ``/sensors``; read ``R/boat/{id}/sensors``, and with recovery ``/mission``, ``/safety``;
                        serve ``R/boat/{id}/status`` and ``/mission``; tokens ``R/alive/boat/{id}``,
                        ``R/alive/bridge/{id}``. Nothing of another boat, no verdict, no mission.
``bridge-{id}``         onboard sensor/actuator bridge of one real boat: put ``R/boat/{id}/sensors``, read
                        ``R/boat/{id}/command``, token ``R/alive/bridge/{id}``.
``sim``                 only with ``--sim`` (simulations): put every boat's sensors, ``R/ais/nmea/*`` and
                        ``R/sim/**``; read every boat's command; token ``R/alive/sim/*``.
``traffic``             the ONLY user that may put ``R/boat/*/safety`` (with history) and ``R/traffic/**``;
                        reads status, mission, safety, sensors (wind) of every boat and ``R/ais/nmea/**``;
                        queries missions and statuses; liveliness of ``R/alive/traffic/*`` (shards).
``ais``                 an AIS receiver: put ``R/ais/nmea/**`` only.
``monitor``             reads everything under ``R`` with recovery (subscriptions, queries, liveliness); puts
                        nothing.
``operator``            like monitor, and may put ``R/boat/*/mission`` (with history).
``router``              another shore router of the fleet (scale-out): everything.
======================  ======================================================================================

Denied puts are dropped silently by the router (the sender sees no error); a client with an unknown user
or a wrong password cannot open a session at all.

To add or remove boats, or change passwords, run the generator again and restart the routers (the dictionary
and the ACL are read at start-up) and the services whose credentials changed. Passwords are never chosen by
hand: without ``--demo`` each is 24 random bytes (``secrets.token_urlsafe``). ``--demo`` writes the
committed, obviously-not-secret ``demo-<user>-change-me`` passwords, for local trials only.
"""

from __future__ import annotations

import argparse
import json
import re
import secrets
import sys
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any, Final, Literal

from common.keys import check_id, check_prefix
from services.args import int_arg

__all__ = [
    "DEMO_BOATS",
    "ROLES",
    "Variant",
    "access_control",
    "build_parser",
    "client_config",
    "credentials_text",
    "demo_passwords",
    "main",
    "onboard_router_config",
    "onboard_users",
    "random_passwords",
    "router_config",
    "usernames",
    "write_bundle",
]

Variant = Literal["tcp", "tls", "mtls"]
VARIANTS: Final[tuple[Variant, ...]] = ("tcp", "tls", "mtls")
#: The boats of deploy/scenarios/demo.toml: the committed demo configuration covers them.
DEMO_BOATS: Final = ("vaimos", "breizh", "iroise", "ouessant", "molene")
#: Shore service users (boats add ``boat-{id}`` and ``bridge-{id}``; ``sim`` only when asked for).
ROLES: Final = ("router", "traffic", "monitor", "operator", "ais")

_READ: Final = ("declare_subscriber",)  # ingress; the puts themselves are egress
_SERVE_IN: Final = ("declare_queryable", "reply")
_ALL_MESSAGES: Final = (
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
)


def _check_ids(boats: Iterable[str]) -> list[str]:
    out = list(boats)
    for b in out:
        check_id("boats", b)
    if len(set(out)) != len(out):
        raise ValueError(f"boats: duplicate ids in {out}")
    return out


def usernames(boats: Sequence[str], *, sim: bool = False) -> list[str]:
    """Every user of a fleet of ``boats``: :data:`ROLES` (and ``sim`` with ``sim``), then ``boat-{id}`` and
    ``bridge-{id}`` per boat."""
    ids = _check_ids(boats)
    return [*ROLES, *(["sim"] if sim else []), *(f"boat-{b}" for b in ids), *(f"bridge-{b}" for b in ids)]


def demo_passwords(users: Iterable[str]) -> dict[str, str]:
    """The committed demo passwords ``demo-<user>-change-me`` (public: never use them on a real fleet)."""
    return {u: f"demo-{u}-change-me" for u in users}


def random_passwords(users: Iterable[str]) -> dict[str, str]:
    """A fresh random password per user (24 random bytes, URL-safe base64)."""
    return {u: secrets.token_urlsafe(24) for u in users}


def credentials_text(passwords: Mapping[str, str]) -> str:
    """The usrpwd dictionary file: one ``user:password`` line per user (no ``:`` or newline in either)."""
    for user, password in passwords.items():
        for name, value in (("user", user), ("password", password)):
            if not value or any(c in value for c in ":\r\n"):
                raise ValueError(f"passwords: {name} {value!r} must be non-empty without ':' or newlines")
    return "".join(f"{u}:{p}\n" for u, p in passwords.items())


def _rule(rule_id: str, messages: Sequence[str], flow: str, keys: Sequence[str]) -> dict[str, Any]:
    return {"id": rule_id, "messages": list(messages), "flows": [flow], "permission": "allow", "key_exprs": list(keys)}


def _adv(keys: Sequence[str]) -> list[str]:
    """The ``zenoh.ext`` entities of ``keys``: an advanced publisher's cache queryable, liveliness token and
    heartbeat live under ``KEY/@adv/pub/...`` (``@adv`` is verbatim: ``R/**`` never matches it)."""
    return [f"{k}/@adv/**" for k in keys]


def _grants(prefix: str, boats: Sequence[str], *, sim: bool = False) -> dict[str, list[dict[str, Any]]]:
    """Rules per user (rule ids are unique over the whole file)."""
    r = f"{prefix}/@v1"
    everything = [f"{r}/**", f"{r}/**/@adv/**"]

    def routes(uid: str) -> dict[str, Any]:
        # A declared publisher (what the services use) only sends when the router has told it of a matching
        # subscriber (write-side filtering), and a querier of a matching queryable: the router must be allowed
        # to send those declarations. Their key is the *subscriber's* expression (boat/*/command for the
        # simulator), so a rule naming only the publisher's own keys would not include it: allow every
        # declaration under R (they reveal which keys are subscribed, never any data).
        return _rule(f"{uid}-routes", ("declare_subscriber", "declare_queryable"), "egress", everything)

    def read(uid: str, keys: Sequence[str], *, recover: bool = False) -> list[dict[str, Any]]:
        rules = [_rule(f"{uid}-sub", _READ, "ingress", keys), _rule(f"{uid}-recv", ("put", "delete"), "egress", keys)]
        if recover:
            # An advanced subscriber (services/bus: recover=True) watches the publishers' tokens and queries
            # their caches under KEY/@adv/**.
            adv = _adv(keys)
            rules += [
                _rule(
                    f"{uid}-rsub",
                    (*_READ, "declare_liveliness_subscriber", "liveliness_query", "query"),
                    "ingress",
                    adv,
                ),
                _rule(f"{uid}-rrecv", ("put", "liveliness_token", "reply"), "egress", adv),
            ]
        return rules

    def write(uid: str, keys: Sequence[str], *, history: Sequence[str] = ()) -> list[dict[str, Any]]:
        rules = [_rule(f"{uid}-put", ("put",), "ingress", keys)]
        if history:
            # An advanced publisher (services/bus: history=N): its cache queryable and replies, its token and
            # heartbeat, and the recovering subscribers' queries it answers (a query may name every boat).
            adv = _adv(history)
            asked = sorted({*adv, *_adv([re.sub(r"/boat/[^/]+/", "/boat/*/", k) for k in history])})
            rules += [
                _rule(f"{uid}-cache", ("put", "declare_queryable", "reply", "liveliness_token"), "ingress", adv),
                _rule(f"{uid}-cacheq", ("query",), "egress", asked),
            ]
        return rules

    def token(uid: str, keys: Sequence[str]) -> list[dict[str, Any]]:
        return [_rule(f"{uid}-token", ("liveliness_token",), "ingress", keys)]

    def watch(uid: str, keys: Sequence[str]) -> list[dict[str, Any]]:
        return [
            _rule(f"{uid}-lsub", ("declare_liveliness_subscriber", "liveliness_query"), "ingress", keys),
            _rule(f"{uid}-lrecv", ("liveliness_token",), "egress", keys),
        ]

    def ask(uid: str, keys: Sequence[str]) -> list[dict[str, Any]]:
        return [
            _rule(f"{uid}-query", ("query",), "ingress", keys),
            _rule(f"{uid}-answers", ("reply",), "egress", keys),
        ]

    grants: dict[str, list[dict[str, Any]]] = {
        "router": [_rule(f"router-{flow}", _ALL_MESSAGES, flow, everything) for flow in ("ingress", "egress")],
        "traffic": [
            *write("traffic", [f"{r}/boat/*/safety", f"{r}/traffic/**"], history=[f"{r}/boat/*/safety"]),
            *read(
                "traffic",
                [*(f"{r}/boat/*/{t}" for t in ("status", "mission", "safety", "sensors")), f"{r}/ais/nmea/**"],
            ),
            *ask("traffic", [f"{r}/boat/*/mission", f"{r}/boat/*/status"]),
            *token("traffic", [f"{r}/alive/traffic/*"]),
            *watch("traffic", [f"{r}/alive/traffic/*"]),
        ],
        "ais": write("ais", [f"{r}/ais/nmea/**"]),
        "monitor": [
            *read("monitor", [f"{r}/**"], recover=True),
            *ask("monitor", [f"{r}/**"]),
            *watch("monitor", [f"{r}/**"]),
        ],
        "operator": [
            *read("operator", [f"{r}/**"], recover=True),
            *ask("operator", [f"{r}/**"]),
            *watch("operator", [f"{r}/**"]),
            *write("operator", [f"{r}/boat/*/mission"], history=[f"{r}/boat/*/mission"]),
        ],
    }
    if sim:
        grants["sim"] = [
            *write("sim", [f"{r}/boat/*/sensors", f"{r}/ais/nmea/*", f"{r}/sim/**"]),
            *read("sim", [f"{r}/boat/*/command"]),
            *token("sim", [f"{r}/alive/sim/*"]),
        ]
    for b in _check_ids(boats):
        uid = f"boat-{b}"
        own = f"{r}/boat/{b}"
        # The boat is one principal: its boat service logs in as boat-{id} on its onboard router, and that
        # router logs in to the shore as boat-{id} too, carrying the boat's whole traffic (the service's and
        # its sensor bridge's: own sensors go ashore for the traffic service's wind). Nothing of another boat,
        # no verdict, no mission put: those come from the shore only.
        grants[uid] = [
            *write(uid, [f"{own}/command", f"{own}/status", f"{own}/sensors"], history=[f"{own}/status"]),
            *read(uid, [f"{own}/sensors"]),
            *read(f"{uid}-r", [f"{own}/mission", f"{own}/safety"], recover=True),
            _rule(f"{uid}-serve", _SERVE_IN, "ingress", [f"{own}/status", f"{own}/mission"]),
            # A shore query may name every boat (boat/*/mission): it reaches this boat's queryable, which
            # answers for its own key only (its replies are limited by the ingress rule above).
            _rule(
                f"{uid}-queries",
                ("query",),
                "egress",
                [f"{own}/status", f"{own}/mission", f"{r}/boat/*/status", f"{r}/boat/*/mission"],
            ),
            *token(uid, [f"{r}/alive/boat/{b}", f"{r}/alive/bridge/{b}"]),
        ]
        uid = f"bridge-{b}"
        grants[uid] = [
            *write(uid, [f"{own}/sensors"]),
            *read(uid, [f"{own}/command"]),
            *token(uid, [f"{r}/alive/bridge/{b}"]),
        ]
    for uid, rules in grants.items():
        if uid != "router":
            rules.append(routes(uid))
    return grants


def access_control(
    prefix: str,
    boats: Sequence[str],
    *,
    by: Literal["usernames", "cert_common_names"],
    uplink_interfaces: Sequence[str] = (),
    sim: bool = False,
) -> dict[str, Any]:
    """The ``access_control`` block: default deny, one subject per user (matched by ``by``), its rules.

    ``uplink_interfaces`` (an onboard router): links on these network interfaces get the ``router`` rules.
    The router link an onboard router opens towards the shore carries no user name on the connector's side
    (the acceptor presents none), so without this subject a default-deny ACL onboard would deny everything
    towards the shore. Safe only when the router *listens* on loopback alone: every link on the uplink
    interface is then one it opened itself.

    Raises:
        ValueError: a bad ``prefix`` or boat id (named).
    """
    check_prefix(prefix)
    grants = _grants(prefix, boats, sim=sim)
    subjects: list[dict[str, Any]] = [{"id": user, by: [user]} for user in grants]
    policies = [
        {"id": f"{user}-policy", "subjects": [user], "rules": [rule["id"] for rule in rules]}
        for user, rules in grants.items()
    ]
    if uplink_interfaces:
        subjects.append({"id": "uplink", "interfaces": list(uplink_interfaces)})
        policies.append({"id": "uplink-policy", "subjects": ["uplink"], "rules": [r["id"] for r in grants["router"]]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": [rule for rules in grants.values() for rule in rules],
        "subjects": subjects,
        "policies": policies,
    }


def _tls_block(variant: Variant, certs_dir: str, *, side: Literal["router", "client"], user: str) -> dict[str, Any]:
    tls: dict[str, Any] = {"root_ca_certificate": f"{certs_dir}/ca.pem"}
    if side == "router":
        tls |= {"listen_certificate": f"{certs_dir}/router.pem", "listen_private_key": f"{certs_dir}/router.key"}
    if variant == "mtls":
        tls["enable_mtls"] = True
        if side == "client":
            tls |= {"connect_certificate": f"{certs_dir}/{user}.pem", "connect_private_key": f"{certs_dir}/{user}.key"}
        else:  # the router also connects to other routers with its own certificate
            tls |= {"connect_certificate": f"{certs_dir}/router.pem", "connect_private_key": f"{certs_dir}/router.key"}
    return tls


def router_config(
    prefix: str,
    boats: Sequence[str],
    *,
    variant: Variant = "tcp",
    listen: Sequence[str] = ("tcp/0.0.0.0:7447",),
    dictionary_file: str = "deploy/zenoh/acl/credentials.txt",
    router_password: str = "",
    certs_dir: str = "deploy/certs/out",
    uplink_interfaces: Sequence[str] = (),
    sim: bool = False,
    router_user: str = "router",
) -> dict[str, Any]:
    """A zenohd router configuration with authentication and ``access_control``.

    ``tcp``/``tls``: user/password (``router_user`` with ``router_password`` is what it presents to the
    routers it connects to); ``mtls``: clients are identified by the common name of their certificate, no
    passwords. Relative paths are resolved by Zenoh against the working directory (the repository root,
    ``/app`` in the image). ``uplink_interfaces``: for an onboard router (see :func:`access_control`).
    ``sim``: the ``sim`` user's rules (only for simulations).
    """
    config: dict[str, Any] = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "connect": {
            "endpoints": [],
            # -1 with exit_on_failure false: start at once and keep trying absent peers in the background
            # (0 means "try once": a peer router absent at start-up would never be connected). Note that
            # `sailfleet router` currently overrides this with 0 (docs/deploy.md, start order).
            "timeout_ms": -1,
            "exit_on_failure": False,
            "retry": {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2},
        },
        "scouting": {"delay": 0, "multicast": {"enabled": False}},
        "timestamping": {"enabled": {"router": True, "peer": False, "client": False}},
        "access_control": access_control(
            prefix,
            boats,
            by="cert_common_names" if variant == "mtls" else "usernames",
            uplink_interfaces=uplink_interfaces,
            sim=sim,
        ),
    }
    transport: dict[str, Any] = {}
    if variant != "mtls":
        auth: dict[str, Any] = {"dictionary_file": dictionary_file}
        if router_password:
            auth |= {"user": router_user, "password": router_password}
        transport["auth"] = {"usrpwd": auth}
    if variant != "tcp":
        transport["link"] = {"tls": _tls_block(variant, certs_dir, side="router", user="router")}
    config["transport"] = transport
    return config


def onboard_router_config(
    prefix: str,
    boat: str,
    password: str,
    *,
    shore: Sequence[str],
    dictionary_file: str,
    listen: Sequence[str] = ("tcp/127.0.0.1:7447",),
    uplink_interfaces: Sequence[str] = ("eth0",),
    sim: bool = False,
) -> dict[str, Any]:
    """The router on board ``boat``: it logs in to the shore router(s) ``shore`` as ``boat-{boat}`` with
    ``password`` (the boat is one principal: the shore's ACL gives that user the boat's own keys only), and
    enforces the same rules for the boat's local services, which log in with the onboard dictionary
    ``dictionary_file`` (:func:`onboard_credentials`: this boat's users only, never another boat's
    password). It listens on the boat's loopback only (``listen``), which is what makes the ``uplink``
    subject safe (:func:`access_control`)."""
    config = router_config(
        prefix,
        [boat],
        listen=listen,
        dictionary_file=dictionary_file,
        router_password=password,
        router_user=f"boat-{boat}",
        uplink_interfaces=uplink_interfaces,
        sim=sim,
    )
    config["connect"]["endpoints"] = list(shore)
    return config


def onboard_users(boat: str, *, sim: bool = False) -> list[str]:
    """The users an onboard router of ``boat`` knows: the boat, its bridge (and ``sim`` in a simulation)."""
    _check_ids([boat])
    return [f"boat-{boat}", f"bridge-{boat}", *(["sim"] if sim else [])]


def client_config(
    user: str,
    password: str | None,
    *,
    variant: Variant = "tcp",
    connect: Sequence[str] = ("tcp/router:7447",),
    certs_dir: str = "deploy/certs/out",
) -> dict[str, Any]:
    """A client configuration for one service user (``--zenoh-config``; ``--connect`` replaces the endpoints)."""
    config: dict[str, Any] = {
        "mode": "client",
        "connect": {
            "endpoints": list(connect),
            # 0 = one attempt at every endpoint in turn. With a positive timeout Zenoh 1.10 retries only the
            # FIRST endpoint until the timeout and never tries the others (docs/messaging.md §8), so a dead first router
            # would hide a live second one. sailfleet services retry the whole list every 0.1 s themselves
            # (ZenohBus.open); at run time a client that loses its router moves to any other one listed.
            "timeout_ms": 0,
            "retry": {"period_init_ms": 100, "period_max_ms": 500, "period_increase_factor": 2},
        },
        "scouting": {"multicast": {"enabled": False}},
    }
    transport: dict[str, Any] = {}
    if variant != "mtls" and password is not None:
        transport["auth"] = {"usrpwd": {"user": user, "password": password}}
    if variant != "tcp":
        transport["link"] = {"tls": _tls_block(variant, certs_dir, side="client", user=user)}
    if transport:
        config["transport"] = transport
    return config


def _dump(path: Path, header: str, config: Mapping[str, Any]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    comment = "".join(f"// {line}\n".replace("// \n", "//\n") for line in header.splitlines())
    path.write_text(comment + json.dumps(config, indent=2) + "\n", encoding="utf-8")
    return path


def write_bundle(
    out: Path,
    boats: Sequence[str],
    passwords: Mapping[str, str],
    *,
    prefix: str = "sailfleet",
    router_host: str = "router",
    port: int = 7447,
    listen_host: str = "0.0.0.0",
    dictionary_file: str | None = None,
    certs_dir: str = "deploy/certs/out",
    variants: Sequence[Variant] = VARIANTS,
    sim: bool = False,
) -> dict[str, Path]:
    """Write credentials, router configs and client configs into ``out``; return the paths by name.

    Names: ``credentials``, ``router-<variant>``, ``<variant>/<user>``, and per boat (TCP)
    ``onboard/<boat>`` (its router) and ``onboard-credentials/<boat>`` (its users only).
    ``dictionary_file`` is the path the router config names (default: the credentials file written here, as
    given in ``out``). ``sim``: also the ``sim`` user (simulations only: it may put every boat's sensors).
    """
    users = usernames(boats, sim=sim)
    missing = [u for u in users if u not in passwords]
    if missing:
        raise ValueError(f"passwords: no password for {missing}")
    out.mkdir(parents=True, exist_ok=True)
    paths: dict[str, Path] = {}
    cred = out / "credentials.txt"
    cred.write_text(credentials_text({u: passwords[u] for u in users}), encoding="utf-8")
    cred.chmod(0o600)
    paths["credentials"] = cred
    dictionary = dictionary_file if dictionary_file is not None else str(cred)
    generated = f"generated by sailfleet acl for boats {', '.join(boats)} (prefix {prefix!r})"
    for variant in variants:
        scheme = "tcp" if variant == "tcp" else "tls"
        name = "router" if variant == "tcp" else f"router-{variant}"
        paths[f"router-{variant}"] = _dump(
            out / f"{name}.json5",
            f"sailfleet router, {variant}: authentication + access control (default deny).\n{generated}.\n"
            "zenohd keys only: sailfleet router --config FILE, or zenohd -c FILE.",
            router_config(
                prefix,
                boats,
                variant=variant,
                listen=[f"{scheme}/{listen_host}:{port}"],
                dictionary_file=dictionary,
                router_password=passwords["router"],
                certs_dir=certs_dir,
                sim=sim,
            ),
        )
        client_dir = "clients" if variant == "tcp" else f"clients-{variant}"
        for user in users:
            if user == "router":
                continue
            paths[f"{variant}/{user}"] = _dump(
                out / client_dir / f"{user}.json5",
                f"Client config of the sailfleet user {user!r} ({variant}); --connect replaces the endpoints.\n"
                f"{generated}.",
                client_config(
                    user,
                    passwords[user],
                    variant=variant,
                    connect=[f"{scheme}/{router_host}:{port}"],
                    certs_dir=certs_dir,
                ),
            )
    for b in _check_ids(boats):
        # Each boat gets its own router config and a dictionary of its own users: a boat host never holds
        # another boat's password, nor the shore's router password.
        folder = out / "onboard" / b
        folder.mkdir(parents=True, exist_ok=True)
        local = folder / "credentials.txt"
        local.write_text(credentials_text({u: passwords[u] for u in onboard_users(b, sim=sim)}), encoding="utf-8")
        local.chmod(0o600)
        paths[f"onboard-credentials/{b}"] = local
        seen_as = (
            str(Path(dictionary_file).parent / "onboard" / b / "credentials.txt") if dictionary_file else str(local)
        )
        paths[f"onboard/{b}"] = _dump(
            folder / "router.json5",
            f"The onboard router of boat {b!r}: logs in to the shore as boat-{b}; its local services log in with\n"
            f"the dictionary next to this file (this boat's users only). {generated}.",
            onboard_router_config(
                prefix,
                b,
                passwords[f"boat-{b}"],
                shore=[f"tcp/{router_host}:{port}"],
                dictionary_file=seen_as,
                sim=sim,
            ),
        )
    return paths


def build_parser() -> argparse.ArgumentParser:
    """The command line of ``sailfleet acl`` (docs/contract.md §3)."""
    parser = argparse.ArgumentParser(
        prog="sailfleet acl", description="Generate sailfleet Zenoh credentials, router ACL and clients."
    )
    parser.add_argument("--boats", nargs="+", default=None, help=f"boat ids (default, with --demo: {DEMO_BOATS})")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--prefix", default="sailfleet", help="key space prefix (default sailfleet)")
    parser.add_argument("--demo", action="store_true", help="public demo passwords (committed set; never in use)")
    parser.add_argument("--router-host", default="router", help="host name of the router in client configs")
    parser.add_argument("--port", type=int_arg(1, 65535, "a TCP port"), default=7447, help="router port (default 7447)")
    parser.add_argument("--certs-dir", default="deploy/certs/out", help="where make-certs.sh wrote the certificates")
    parser.add_argument("--dictionary-file", default=None, help="credentials path as the router sees it")
    parser.add_argument(
        "--sim",
        action="store_true",
        help="add the simulator's user 'sim' (may put every boat's sensors: simulations only)",
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (see the module docstring); returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    boats = list(args.boats) if args.boats else (list(DEMO_BOATS) if args.demo else [])
    if not boats:
        parser.error("--boats is required without --demo")
    try:
        users = usernames(boats, sim=args.sim)
        passwords = demo_passwords(users) if args.demo else random_passwords(users)
        dictionary = args.dictionary_file
        if dictionary is None and args.demo:
            dictionary = "deploy/zenoh/acl/credentials.txt"
        paths = write_bundle(
            args.out,
            boats,
            passwords,
            prefix=args.prefix,
            router_host=args.router_host,
            port=args.port,
            dictionary_file=dictionary,
            certs_dir=args.certs_dir,
            sim=args.sim,
        )
    except ValueError as exc:
        parser.error(str(exc))
    except OSError as exc:  # the output directory cannot be written: the job cannot be done (exit status 1)
        sys.stderr.write(f"sailfleet acl: cannot write into {args.out}: {exc}\n")
        return 1
    sys.stdout.write(f"wrote {len(paths)} files into {args.out}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
