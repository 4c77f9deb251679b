# Two commands on a fresh machine: `make demo` and `make test`. Both bootstrap .venv from nothing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test unit integration bench clean venv sysdeps

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

venv: $(STAMP)

# The LAN tests emulate hosts with network namespaces (iproute2) and inject packet loss with
# iptables; the secured-fleet tests make TLS certificates with openssl. As root, install what
# is missing; otherwise those tests skip and say why.
sysdeps:
	@if [ "$$(id -u)" = 0 ] && ! { command -v iptables && command -v ip && command -v openssl; } >/dev/null 2>&1; then \
		echo "installing iptables, iproute2 and openssl for the LAN and security tests"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq iptables iproute2 openssl >/dev/null; \
	fi

demo: $(STAMP)
	$(BIN)/agv-fleet run paper-random --out runs/demo

test: $(STAMP) sysdeps
	$(BIN)/python -m pytest -q tests

unit: $(STAMP)
	$(BIN)/python -m pytest -q tests/unit

integration: $(STAMP) sysdeps
	$(BIN)/python -m pytest -q tests/integration

bench: $(STAMP)
	$(BIN)/agv-fleet bench planner
	$(BIN)/agv-fleet bench lockstep

clean:
	rm -rf $(VENV) runs build *.egg-info
