"""Generate the secured Zenoh configurations of a sailfleet fleet: credentials, router ACL, client configs.

Usage (from the repository root; standard library only, so it also runs on a bare host)::

    python deploy/zenoh/acl/make_acl.py --boats vaimos breizh --out /etc/sailfleet/zenoh   # random passwords
    python deploy/zenoh/acl/make_acl.py --demo --out deploy/zenoh/acl                        # the committed demo set

What it writes into ``--out`` (every file uses zenohd configuration keys only, so the same router file serves
``sailfleet router --config FILE`` and ``zenohd -c FILE`` in the official ``eclipse/zenoh`` image):

- ``credentials.txt``: the ``user:password`` dictionary the router checks (``transport/auth/usrpwd``);
- ``router.json5`` (plain TCP + user/password), ``router-tls.json5`` (TLS + user/password),
  ``router-mtls.json5`` (mutual TLS: clients are identified by their certificate's common name): each with
  ``access_control`` (default deny, per-service rules below);
- ``clients/<user>.json5``: one client config per service user (TCP), ``clients-tls/<user>.json5`` and
  ``clients-mtls/<user>.json5`` the same for the TLS variants (certificates from deploy/certs/make-certs.sh).

Users and what the router lets them do (``R`` = ``{prefix}/@v1``; "read" = declare a subscriber and receive
puts; "serve" = declare a queryable, receive queries, send replies):

======================  ======================================================================================
``boat-{id}``           put ``R/boat/{id}/command`` and ``R/boat/{id}/status``; read ``R/boat/{id}/sensors``,
                        ``/mission``, ``/safety``; serve ``R/boat/{id}/status`` and ``/mission``; liveliness
                        token ``R/alive/boat/{id}``. Nothing of another boat.
``bridge-{id}``         onboard sensor/actuator bridge of one real boat: put ``R/boat/{id}/sensors``, read
                        ``R/boat/{id}/command``, token ``R/alive/bridge/{id}``.
``sim``                 the simulator: put every boat's sensors, ``R/ais/nmea/*`` and ``R/sim/**``; read every
                        boat's command; token ``R/alive/sim/*``.
``traffic``             the ONLY user that may put ``R/boat/*/safety`` (and ``R/traffic/**``: contacts,
                        advisories); reads status, mission, safety, sensors (wind) of every boat and
                        ``R/ais/nmea/**``; queries missions; liveliness of ``R/alive/traffic/*`` (shards).
``ais``                 an AIS receiver: put ``R/ais/nmea/**`` only.
``monitor``             reads everything under ``R`` (subscriptions, queries, liveliness); puts nothing.
``operator``            like monitor, and may put ``R/boat/*/mission`` (mission changes from shore).
``router``              another router of the fleet (scale-out): everything.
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

__all__ = [
    "DEMO_BOATS",
    "ROLES",
    "Variant",
    "access_control",
    "client_config",
    "credentials_text",
    "demo_passwords",
    "main",
    "random_passwords",
    "router_config",
    "usernames",
    "write_bundle",
]

Variant = Literal["tcp", "tls", "mtls"]
VARIANTS: Final[tuple[Variant, ...]] = ("tcp", "tls", "mtls")
#: The boats of deploy/scenarios/demo.toml: the committed demo configuration covers them.
DEMO_BOATS: Final = ("vaimos", "breizh", "iroise", "ouessant", "molene")
#: Shore/simulation service users (boats add ``boat-{id}`` and ``bridge-{id}``).
ROLES: Final = ("router", "sim", "traffic", "monitor", "operator", "ais")
_ID_RE: Final = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]{0,63}$")  # common.keys.ID_PATTERN
_PREFIX_RE: Final = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*(/[A-Za-z0-9_][A-Za-z0-9_.-]*)*$")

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
        if not isinstance(b, str) or not _ID_RE.fullmatch(b):
            raise ValueError(f"boats: {b!r} is not a safe key chunk ([A-Za-z0-9_.-], 1-64 characters)")
    if len(set(out)) != len(out):
        raise ValueError(f"boats: duplicate ids in {out}")
    return out


def usernames(boats: Sequence[str]) -> list[str]:
    """Every user of a fleet of ``boats``: :data:`ROLES`, then ``boat-{id}`` and ``bridge-{id}`` per boat."""
    ids = _check_ids(boats)
    return [*ROLES, *(f"boat-{b}" for b in ids), *(f"bridge-{b}" for b in ids)]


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


def _grants(prefix: str, boats: Sequence[str]) -> dict[str, list[dict[str, Any]]]:
    """Rules per user (rule ids are unique over the whole file)."""
    r = f"{prefix}/@v1"

    def routes(uid: str) -> dict[str, Any]:
        # A declared publisher (what the services use) only sends when the router has told it of a matching
        # subscriber (write-side filtering), and a querier of a matching queryable: the router must be allowed
        # to send those declarations. Their key is the *subscriber's* expression (boat/*/command for the
        # simulator), so a rule naming only the publisher's own keys would not include it: allow every
        # declaration under R (they reveal which keys are subscribed, never any data).
        return _rule(f"{uid}-routes", ("declare_subscriber", "declare_queryable"), "egress", [f"{r}/**"])

    def read(uid: str, keys: Sequence[str]) -> list[dict[str, Any]]:
        return [_rule(f"{uid}-sub", _READ, "ingress", keys), _rule(f"{uid}-recv", ("put", "delete"), "egress", keys)]

    def write(uid: str, keys: Sequence[str]) -> list[dict[str, Any]]:
        return [_rule(f"{uid}-put", ("put",), "ingress", keys)]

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
        "router": [_rule(f"router-{flow}", _ALL_MESSAGES, flow, [f"{r}/**"]) for flow in ("ingress", "egress")],
        "sim": [
            *write("sim", [f"{r}/boat/*/sensors", f"{r}/ais/nmea/*", f"{r}/sim/**"]),
            *read("sim", [f"{r}/boat/*/command"]),
            *token("sim", [f"{r}/alive/sim/*"]),
        ],
        "traffic": [
            *write("traffic", [f"{r}/boat/*/safety", f"{r}/traffic/**"]),
            *read(
                "traffic",
                [*(f"{r}/boat/*/{t}" for t in ("status", "mission", "safety", "sensors")), f"{r}/ais/nmea/**"],
            ),
            *ask("traffic", [f"{r}/boat/*/mission", f"{r}/boat/*/status"]),
            *token("traffic", [f"{r}/alive/traffic/*"]),
            *watch("traffic", [f"{r}/alive/traffic/*"]),
        ],
        "ais": write("ais", [f"{r}/ais/nmea/**"]),
        "monitor": [*read("monitor", [f"{r}/**"]), *ask("monitor", [f"{r}/**"]), *watch("monitor", [f"{r}/**"])],
        "operator": [
            *read("operator", [f"{r}/**"]),
            *ask("operator", [f"{r}/**"]),
            *watch("operator", [f"{r}/**"]),
            *write("operator", [f"{r}/boat/*/mission"]),
        ],
    }
    for b in _check_ids(boats):
        uid = f"boat-{b}"
        own = f"{r}/boat/{b}"
        grants[uid] = [
            *write(uid, [f"{own}/command", f"{own}/status"]),
            *read(uid, [f"{own}/sensors", f"{own}/mission", f"{own}/safety"]),
            _rule(f"{uid}-serve", _SERVE_IN, "ingress", [f"{own}/status", f"{own}/mission"]),
            # A shore query may name every boat (boat/*/mission): it reaches this boat's queryable, which
            # answers for its own key only (its replies are limited by the ingress rule above).
            _rule(
                f"{uid}-queries",
                ("query",),
                "egress",
                [f"{own}/status", f"{own}/mission", f"{r}/boat/*/status", f"{r}/boat/*/mission"],
            ),
            *token(uid, [f"{r}/alive/boat/{b}"]),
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
    if not _PREFIX_RE.fullmatch(prefix):
        raise ValueError(f"prefix: {prefix!r} must be '/'-separated safe chunks")
    grants = _grants(prefix, boats)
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
) -> dict[str, Any]:
    """A zenohd router configuration with authentication and ``access_control``.

    ``tcp``/``tls``: user/password (the router's own ``router`` user is what it presents to peer routers);
    ``mtls``: clients are identified by the common name of their certificate, no passwords. Relative paths
    are resolved by Zenoh against the working directory (the repository root, ``/app`` in the image).
    ``uplink_interfaces``: for an onboard router (see :func:`access_control`).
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
        ),
    }
    transport: dict[str, Any] = {}
    if variant != "mtls":
        auth: dict[str, Any] = {"dictionary_file": dictionary_file}
        if router_password:
            auth |= {"user": "router", "password": router_password}
        transport["auth"] = {"usrpwd": auth}
    if variant != "tcp":
        transport["link"] = {"tls": _tls_block(variant, certs_dir, side="router", user="router")}
    config["transport"] = transport
    return config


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
            # FIRST endpoint until the timeout and never tries the others (measured), so a dead first router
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
) -> dict[str, Path]:
    """Write credentials, router configs and client configs into ``out``; return the paths by name.

    Names: ``credentials``, ``router-<variant>``, ``<variant>/<user>``. ``dictionary_file`` is the path the
    router config names (default: the credentials file written here, as given in ``out``).
    """
    users = usernames(boats)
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
    generated = f"generated by deploy/zenoh/acl/make_acl.py for boats {', '.join(boats)} (prefix {prefix!r})"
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
            ),
        )
        folder = "clients" if variant == "tcp" else f"clients-{variant}"
        for user in users:
            if user == "router":
                continue
            paths[f"{variant}/{user}"] = _dump(
                out / folder / f"{user}.json5",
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
    return paths


def main(argv: Sequence[str] | None = None) -> int:
    """Command line (see the module docstring); returns the exit status."""
    parser = argparse.ArgumentParser(description="Generate sailfleet Zenoh credentials, router ACL and clients.")
    parser.add_argument("--boats", nargs="+", default=None, help=f"boat ids (default, with --demo: {DEMO_BOATS})")
    parser.add_argument("--out", type=Path, required=True, help="output directory")
    parser.add_argument("--prefix", default="sailfleet", help="key space prefix (default sailfleet)")
    parser.add_argument("--demo", action="store_true", help="public demo passwords (committed set; never in use)")
    parser.add_argument("--router-host", default="router", help="host name of the router in client configs")
    parser.add_argument("--port", type=int, default=7447, help="router port (default 7447)")
    parser.add_argument("--certs-dir", default="deploy/certs/out", help="where make-certs.sh wrote the certificates")
    parser.add_argument("--dictionary-file", default=None, help="credentials path as the router sees it")
    args = parser.parse_args(argv)
    boats = list(args.boats) if args.boats else (list(DEMO_BOATS) if args.demo else [])
    if not boats:
        parser.error("--boats is required without --demo")
    try:
        users = usernames(boats)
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
        )
    except ValueError as exc:
        parser.error(str(exc))
    sys.stdout.write(f"wrote {len(paths)} files into {args.out}\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
