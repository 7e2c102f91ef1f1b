# The sailfleet fleet with Compose (docker compose or podman-compose), from deploy/:
#
#   podman build -f deploy/Containerfile -t localhost/sailfleet:latest .        # once, from the repository root
#   sailfleet acl --boats vaimos breizh iroise ouessant molene --sim --out /etc/sailfleet/acl
#                                            # real passwords; --sim: this simulation's `sim` user (docs/deploy.md)
#   SAILFLEET_ACL=/etc/sailfleet/acl docker compose -f deploy/compose.yaml up -d
#
# Without SAILFLEET_ACL it uses the committed demo credentials of deploy/zenoh/acl (public: trials only).
# Every service is a client of the router `router` (user/password + access control, deploy/zenoh/acl/);
# each container gets only its own client config (/run/sailfleet/zenoh.json5), the router alone the
# password dictionary. The simulator stands in for the boats' sensors and actuators; on real boats run
# `sailfleet boat` on board instead (docs/deploy.md: onboard router, several hosts).
#
# The official router image instead of ours (same configuration file, zenohd keys only; UNTESTED here: no
# registry was reachable, docs/deploy.md):
#   ROUTER_IMAGE=docker.io/eclipse/zenoh:1.10.2 ROUTER_ENTRYPOINT="/zenohd -c" docker compose up -d
# (the image's zenohd binary with -c: check `podman image inspect` for its path in the tag you use).
name: sailfleet

x-sailfleet: &sailfleet
  image: ${SAILFLEET_IMAGE:-localhost/sailfleet:latest}
  restart: unless-stopped
  init: true
  depends_on: [router]
  # The defaults of this host cannot be raised in rootless/podman setups; Zenoh needs a few hundred files.
  ulimits:
    nofile: { soft: 20000, hard: 20000 }

x-boat: &boat
  <<: *sailfleet
  volumes:
    - boat-state:/var/lib/sailfleet

services:
  router:
    image: ${ROUTER_IMAGE:-localhost/sailfleet:latest}
    entrypoint: ${ROUTER_ENTRYPOINT:-sailfleet router --config}
    command: ["/run/sailfleet/router.json5"]
    restart: unless-stopped
    init: true
    # The dictionary path inside router.json5 is relative (deploy/zenoh/acl/credentials.txt): resolve it here.
    working_dir: /app
    ports: ["7447:7447"]
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/router.json5:/run/sailfleet/router.json5:ro
      - ${SAILFLEET_ACL:-./zenoh/acl}/credentials.txt:/app/deploy/zenoh/acl/credentials.txt:ro
    ulimits:
      nofile: { soft: 20000, hard: 20000 }

  traffic:
    <<: *sailfleet
    command: ["traffic", "--zenoh-config", "/run/sailfleet/zenoh.json5", "--connect", "tcp/router:7447",
              "--period-s", "60", "--horizon-s", "600", "--udp-port", "10110", "--udp-host", "0.0.0.0"]
    ports: ["10110:10110/udp"]  # AIS receivers may also send NMEA datagrams here
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/clients/traffic.json5:/run/sailfleet/zenoh.json5:ro

  monitor:
    <<: *sailfleet
    command: ["monitor", "--zenoh-config", "/run/sailfleet/zenoh.json5", "--connect", "tcp/router:7447",
              "--http", "0.0.0.0:8080", "--db", "/var/lib/sailfleet/voyage.sqlite"]
    ports: ["8080:8080"]
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/clients/monitor.json5:/run/sailfleet/zenoh.json5:ro
      - monitor-data:/var/lib/sailfleet

  sim:
    <<: *sailfleet
    command: ["sim", "--zenoh-config", "/run/sailfleet/zenoh.json5", "--connect", "tcp/router:7447",
              "--scenario", "deploy/scenarios/demo.toml"]
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/clients/sim.json5:/run/sailfleet/zenoh.json5:ro

  # One service per boat: each logs in with its own credentials, which only let it use its own keys.
  boat-vaimos:
    <<: *boat
    command: ["boat", "--zenoh-config", "/run/sailfleet/zenoh.json5", "--connect", "tcp/router:7447",
                         "--scenario", "deploy/scenarios/demo.toml", "--state-dir", "/var/lib/sailfleet",
                         "--require-verdicts", "--id", "vaimos"]
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/clients/boat-vaimos.json5:/run/sailfleet/zenoh.json5:ro
      - boat-state:/var/lib/sailfleet
  boat-breizh:
    <<: *boat
    command: ["boat", "--zenoh-config", "/run/sailfleet/zenoh.json5", "--connect", "tcp/router:7447",
              "--scenario", "deploy/scenarios/demo.toml", "--state-dir", "/var/lib/sailfleet",
              "--require-verdicts", "--id", "breizh"]
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/clients/boat-breizh.json5:/run/sailfleet/zenoh.json5:ro
      - boat-state:/var/lib/sailfleet
  boat-iroise:
    <<: *boat
    command: ["boat", "--zenoh-config", "/run/sailfleet/zenoh.json5", "--connect", "tcp/router:7447",
              "--scenario", "deploy/scenarios/demo.toml", "--state-dir", "/var/lib/sailfleet",
              "--require-verdicts", "--id", "iroise"]
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/clients/boat-iroise.json5:/run/sailfleet/zenoh.json5:ro
      - boat-state:/var/lib/sailfleet
  boat-ouessant:
    <<: *boat
    command: ["boat", "--zenoh-config", "/run/sailfleet/zenoh.json5", "--connect", "tcp/router:7447",
              "--scenario", "deploy/scenarios/demo.toml", "--state-dir", "/var/lib/sailfleet",
              "--require-verdicts", "--id", "ouessant"]
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/clients/boat-ouessant.json5:/run/sailfleet/zenoh.json5:ro
      - boat-state:/var/lib/sailfleet
  boat-molene:
    <<: *boat
    command: ["boat", "--zenoh-config", "/run/sailfleet/zenoh.json5", "--connect", "tcp/router:7447",
              "--scenario", "deploy/scenarios/demo.toml", "--state-dir", "/var/lib/sailfleet",
              "--require-verdicts", "--id", "molene"]
    volumes:
      - ${SAILFLEET_ACL:-./zenoh/acl}/clients/boat-molene.json5:/run/sailfleet/zenoh.json5:ro
      - boat-state:/var/lib/sailfleet

volumes:
  boat-state:
  monitor-data:
