# Every target creates .venv on first use and installs the project into it, so on a fresh
# machine `make run` and `make test` are the whole quick start.
PYTHON ?= python3.11
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed-stamp

.PHONY: setup bytecode run test test-fast bench bench-stress bench-campaign-1000 lint clean

setup: $(STAMP) bytecode

# The project is installed editable, so pip compiles none of its sources; where
# PYTHONDONTWRITEBYTECODE is set (as on the machines here) Python then compiles every gra-sil
# module again in each process that imports it, and the bringup, the fork server and every
# test's run paid that at their start (step 0 of a run 1.35 -> 1.14 s, median of 6 alternating
# runs). compileall writes what is missing or stale and is a no-op otherwise.
bytecode: $(STAMP)
	$(PY) -m compileall -q src bringup benchmarks >/dev/null

IFACE_SRCS := $(shell find src/gra_interfaces -type f) scripts/build_interfaces.sh

$(STAMP): pyproject.toml Makefile $(IFACE_SRCS) tests/foxglove_client/package-lock.json
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (the ROS 2 Jazzy wheels need CPython 3.11); set PYTHON=..." >&2; exit 1; }
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip 2>&1 | grep -v '^WARNING: Location' || true
	$(PY) -m pip install --quiet -e '.[dev]' 2>&1 | grep -v '^WARNING: Location' || true
	$(PY) -c 'import rclpy, numpy, scipy, mcap, gra_plant' || { echo 'error: installing the project into $(VENV) failed' >&2; exit 1; }
	bash scripts/build_interfaces.sh $(VENV)
	@# The Foxglove protocol's own client library, for tests/test_foxglove.py (node + npm).
	if command -v npm >/dev/null 2>&1; then cd tests/foxglove_client && npm ci --no-audit --no-fund --silent; else echo 'note: npm not found: tests/test_foxglove.py needs node and npm' >&2; fi
	touch $(STAMP)

# The main job: the model summary, then the paper's Section 5 (and the mid-flight case) through
# the node graph, one bag per case and controller, then the replay comparison and its report.
run: $(STAMP) bytecode
	$(VENV)/bin/gra-sil model
	$(VENV)/bin/gra-sil reproduce --jobs 2

test: $(STAMP) bytecode
	$(PY) -m ruff check src tests benchmarks bringup
	$(PY) -m pytest -q

# The fast tier: everything but the tests that start the ROS graph (100 s on 2026-12-25 here).
test-fast: $(STAMP) bytecode
	$(PY) -m ruff check src tests benchmarks bringup
	$(PY) -m pytest -q -m "not graph"

bench: $(STAMP) bytecode
	$(PY) benchmarks/run_all.py

bench-stress: $(STAMP) bytecode
	$(PY) benchmarks/run_all.py endings -- --runs 300

# The 1,000-run campaign (bringup/campaigns/monte-carlo.yaml) on a LocalCluster of 2 workers.
bench-campaign-1000: $(STAMP) bytecode
	$(PY) benchmarks/bench_campaign.py --thousand --workers 2

lint: $(STAMP)
	$(PY) -m ruff check src tests benchmarks bringup

clean:
	rm -rf $(VENV) build .pytest_cache
