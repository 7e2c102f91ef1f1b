# sailfleet: every target installs what it needs into .venv first (quick when already done).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp
PYTEST_ARGS ?=

.PHONY: install system-deps run test test-deploy test-signalk signalk-server lint typecheck layers pytest bench fuzz clean

$(STAMP): pyproject.toml deploy/constraints.txt
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@echo "installing sailfleet and its dependencies into $(VENV) (deploy/constraints.txt pins the versions)"
	@$(PY) -m pip install --quiet --disable-pip-version-check -c deploy/constraints.txt -e '.[dev,plot]'
	@touch $(STAMP)

install: $(STAMP)

## make run: the demo (the main job)
run: $(STAMP)
	$(VENV)/bin/sailfleet demo

## make test: lint, type check, the import contracts, then every test
test: lint typecheck layers pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: $(STAMP)
	$(VENV)/bin/mypy

# The architecture as contracts (pyproject.toml [tool.importlinter]): common imports no services, no subcommand's
# package imports another's, only tests import the fake bus, no import cycles within common.
layers: $(STAMP)
	$(VENV)/bin/lint-imports

# Debian packages that tests of real components need: Chromium (the monitor's browser test), iproute2
# (network-namespace hosts), openssl (TLS certificates), gpsd (the traffic service's gpsd AIS input). Installed only
# when missing, and only as root; deploy/apt/install.sh waits (up to APT_LOCK_TIMEOUT_S, 300 s) for another package
# install to finish.
SYSTEM_TOOLS := chromium:chromium ip:iproute2 openssl:openssl gpsd:gpsd
system-deps:
	@missing=""; for pair in $(SYSTEM_TOOLS); do \
	  command -v $${pair%%:*} >/dev/null 2>&1 || missing="$$missing $${pair##*:}"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
	    echo "installing Debian packages:$$missing (needed by the browser, namespace and TLS tests)"; \
	    deploy/apt/install.sh $$missing; \
	  else echo "warning: missing$$missing and not root: the tests that need them will skip (fail under CI)"; fi; \
	fi

pytest: $(STAMP) system-deps
	$(PY) -m pytest -n 2 --dist loadgroup --hypothesis-profile=ci $(PYTEST_ARGS)

## make test-deploy: the deployment tests including the podman container variant (root; slow, not in CI)
DEPLOY_TOOLS := podman:podman runc:runc debootstrap:debootstrap
test-deploy: $(STAMP) system-deps
	@missing=""; for pair in $(DEPLOY_TOOLS); do \
	  command -v $${pair%%:*} >/dev/null 2>&1 || missing="$$missing $${pair##*:}"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing (container tests)"; \
	  deploy/apt/install.sh --with-recommends $$missing; fi
	SAILFLEET_DEPLOY_TESTS=1 $(PY) -m pytest -s tests/deploy $(PYTEST_ARGS)

## make test-signalk: the Signal K tests against a real signalk-server (npm; 243 MB, about 90 s to install once, so
## not in make test, which runs them only when the server is already installed)
SIGNALK_VERSION := 2.23.0
SIGNALK_DIR     := .cache/signalk
SIGNALK_BIN     := $(SIGNALK_DIR)/node_modules/.bin/signalk-server

$(SIGNALK_BIN):
	@command -v npm >/dev/null 2>&1 || { echo "npm (Node.js >= 20) is needed for signalk-server"; exit 1; }
	@mkdir -p $(SIGNALK_DIR)
	@echo "installing signalk-server $(SIGNALK_VERSION) into $(SIGNALK_DIR) (once; about 240 MB)"
	cd $(SIGNALK_DIR) && npm install --no-audit --no-fund --loglevel=error --save-exact signalk-server@$(SIGNALK_VERSION)

signalk-server: $(SIGNALK_BIN)

test-signalk: $(STAMP) $(SIGNALK_BIN)
	SAILFLEET_SIGNALK_TESTS=1 $(PY) -m pytest -p no:cacheprovider tests/unit/test_signalk.py tests/integration/test_signalk.py $(PYTEST_ARGS)

## make bench: benchmarks, each against a baseline measured in the same run
bench: $(STAMP)
	$(PY) -m tests.bench

## make fuzz: the long black-box fuzz campaign of every service (1,000,000 inputs; docs/fuzzing.md)
FUZZ_ARGS ?=
fuzz: $(STAMP)
	$(PY) -m tests.fuzz $(FUZZ_ARGS)

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache .hypothesis out .cache
