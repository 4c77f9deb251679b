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

.PHONY: demo test unit integration lint lowest bench results docs clean venv sysdeps lock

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

# The result tables of README.md and docs/benchmarks.md: rerun every suite (lockstep runs
# with the world's core and the brains in one process where the suite allows it: the same
# summaries), keep each eval's JSON in docs/results/NAME.json, render the tables, and write
# the generated docs; then the benchmarks, on a machine doing nothing else. Commit docs/
# afterwards. The evaluations take about an hour on 2 cores, the benchmarks some minutes more.
RESULT_RUNS := runs/results
RESULT_NAMES := paper crossings crossings-heldout crossings-heldout-causes crossings-heldout-single crossings-camera warehouse-16 warehouse-32 random dropout tracker
results: $(STAMP)
	$(BIN)/agv-fleet eval paper --seeds 0-1 --planners baseline,improved,orca --in-process --jobs 2 --out $(RESULT_RUNS)/paper
	$(BIN)/agv-fleet eval crossings --n 6 --planners improved,orca --map prior --in-process --jobs 2 --out $(RESULT_RUNS)/crossings
	$(BIN)/agv-fleet eval crossings --seed 5 --n 10 --cases swap,cross,corridor,doorway,pillars --planners improved,orca --map prior --in-process --jobs 2 --out $(RESULT_RUNS)/crossings-heldout
	$(BIN)/agv-fleet eval crossings --seed 5 --n 10 --cases swap,cross,corridor,doorway,pillars --planners improved --map prior --in-process --causes --jobs 2 --out $(RESULT_RUNS)/crossings-heldout-causes
	$(BIN)/agv-fleet eval crossings --seed 5 --n 10 --cases door-1,aisle-1 --planners improved --map prior --in-process --jobs 2 --out $(RESULT_RUNS)/crossings-heldout-single
	$(BIN)/agv-fleet eval crossings --n 6 --cases swap,cross,corridor,doorway,pillars --planners improved --map camera --in-process --jobs 2 --out $(RESULT_RUNS)/crossings-camera
	$(BIN)/agv-fleet eval warehouse --agents 16 --n 8 --in-process --jobs 2 --planners improved --out $(RESULT_RUNS)/warehouse-16
	$(BIN)/agv-fleet eval warehouse --agents 32 --n 4 --in-process --jobs 2 --planners improved --out $(RESULT_RUNS)/warehouse-32
	$(BIN)/agv-fleet eval random --n 10 --planners improved --in-process --jobs 2 --out $(RESULT_RUNS)/random
	$(BIN)/agv-fleet eval dropout --n 3 --planners improved --in-process --jobs 2 --out $(RESULT_RUNS)/dropout
	$(BIN)/agv-fleet eval tracker --seeds 0-1 --planners improved --in-process --jobs 2 --out $(RESULT_RUNS)/tracker
	mkdir -p docs/results
	for name in $(RESULT_NAMES); do cp $(RESULT_RUNS)/$$name/eval_*.json docs/results/$$name.json; done
	$(BIN)/agv-fleet bench planner --kind baseline > docs/results/bench-planner-baseline.json
	$(BIN)/agv-fleet bench planner > docs/results/bench-planner.json
	$(BIN)/agv-fleet bench planner --neighbours 10 > docs/results/bench-planner-10.json
	$(BIN)/agv-fleet bench planner --kind orca > docs/results/bench-planner-orca.json
	$(BIN)/agv-fleet bench mpc > docs/results/bench-mpc.json
	$(BIN)/agv-fleet bench perception > docs/results/bench-perception.json
	$(BIN)/agv-fleet bench lockstep --map prior > docs/results/bench-lockstep-prior.json
	$(BIN)/agv-fleet bench lockstep > docs/results/bench-lockstep.json
	$(BIN)/agv-fleet results
	$(BIN)/agv-fleet docs

# protocol.md and scenarios.md from the code; the result tables from docs/results
docs: $(STAMP)
	$(BIN)/agv-fleet docs
	$(BIN)/agv-fleet results

clean:
	rm -rf $(VENV) $(LOWEST) runs build *.egg-info
