# Two commands on a fresh machine: `make demo` and `make test`. Both bootstrap .venv from nothing,
# with the exact versions of requirements-dev.lock: requirements.lock (what a fleet host installs,
# robot or world, so that every host runs the same Zenoh) plus the [tools] extra (viewer,
# recorder, exports, evaluation, plots) and the test and lint tools, at the same versions.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements-dev.lock
LOWEST := .venv-lowest

.PHONY: demo test unit integration lint lowest bench clean venv sysdeps lock

$(STAMP): pyproject.toml $(LOCK)
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet --require-hashes -r $(LOCK)
	$(BIN)/pip install --quiet --no-deps -e .
	touch $(STAMP)

venv: $(STAMP)

# Re-resolve the newest versions the floors in pyproject.toml allow, for every platform, with
# hashes; commit both files. The runtime lock is constrained by the dev lock: the same pins.
lock:
	test -x $(BIN)/uv || { $(PY) -m venv $(VENV) && $(BIN)/pip install --quiet uv; }
	$(BIN)/uv pip compile pyproject.toml --extra dev --universal --python-version 3.11 \
		--generate-hashes --quiet --output-file requirements-dev.lock
	$(BIN)/uv pip compile pyproject.toml --universal --python-version 3.11 \
		--generate-hashes --quiet --constraint requirements-dev.lock \
		--output-file requirements.lock

# The LAN tests emulate hosts with network namespaces (iproute2) and inject packet loss with
# iptables; the secured-fleet tests make TLS certificates with openssl; the unit files are
# checked with systemd-analyze. As root, install what is missing; otherwise those tests skip
# and say why.
sysdeps:
	@if [ "$$(id -u)" = 0 ] && ! { command -v iptables && command -v ip && command -v openssl \
			&& command -v systemd-analyze; } >/dev/null 2>&1; then \
		echo "installing iptables, iproute2, openssl and systemd for the LAN, security and unit-file tests"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq iptables iproute2 openssl systemd >/dev/null; \
	fi

demo: $(STAMP)
	$(BIN)/agv-fleet run paper-random --out runs/demo

test: $(STAMP) sysdeps
	$(BIN)/python -m pytest -q tests

unit: $(STAMP)
	$(BIN)/python -m pytest -q tests/unit

integration: $(STAMP) sysdeps
	$(BIN)/python -m pytest -q tests/integration

# ruff, and the import contract of pyproject.toml: tools -> world_sim -> agv_agent, never back
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports

# The floors in pyproject.toml are claims: install the lowest version of every direct
# dependency they allow (and the newest of everything else) and run the unit tests on them,
# and the integration tests that run a world and agents over Zenoh (the unit tests barely
# touch Zenoh, the floor a LAN fleet depends on most).
LOWEST_TESTS := tests/unit tests/integration/test_version_handshake.py \
	tests/integration/test_recorder_failure.py tests/integration/test_no_orphans.py
lowest: $(STAMP)
	rm -rf $(LOWEST)
	$(BIN)/uv venv --quiet --python $(BIN)/python $(LOWEST)
	VIRTUAL_ENV=$(LOWEST) $(BIN)/uv pip install --quiet --resolution lowest-direct -e '.[test]'
	VIRTUAL_ENV=$(LOWEST) $(BIN)/uv pip list --quiet | grep -E -i '^(eclipse-zenoh|numpy|mcap|rerun-sdk|numba|msgspec|shapely) '
	$(LOWEST)/bin/python -m pytest -q -p no:cacheprovider $(LOWEST_TESTS)

bench: $(STAMP)
	$(BIN)/agv-fleet bench planner
	$(BIN)/agv-fleet bench lockstep

clean:
	rm -rf $(VENV) $(LOWEST) runs build *.egg-info
