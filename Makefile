# ER Lab — the two commands a new user types are `make run` and `make test`.
SHELL := /bin/bash
.DEFAULT_GOAL := help

UV_VERSION := 0.13.8
TOOLS := .tools
UV := $(TOOLS)/bin/uv
VENV := .venv
PY := $(VENV)/bin/python
FRONTEND_SOURCES := $(shell find frontend/src frontend/public -type f 2>/dev/null) frontend/index.html frontend/package.json \
	frontend/package-lock.json frontend/tsconfig.json frontend/vite.config.ts
FRONTEND_DIST := frontend/dist/index.html
# `long` tests (the other reproduction commands end to end, the silent rig twin, the second cluster head; ~5 min) run with `make test-long`
PYTEST_ARGS ?= -m "not long" --durations=25

TOXIPROXY_VERSION := v2.11.0
TOXIPROXY := $(TOOLS)/go/bin/server

.PHONY: help install baselines beyond frontend browser toxiproxy lint typecheck test test-long screenshots run bench clean

help:
	@echo "make run      set up and start the lab on http://127.0.0.1:8000"
	@echo "make test     set up and run lint, type check and the whole test suite"
	@echo "make install  the Python environment alone (.venv from uv.lock)"
	@echo "make baselines  add the deep-RL baselines (stable-baselines3 DQN and SAC; torch, 5.2 GB)"
	@echo "make beyond   the beyond-the-paper report's runs (docs/reproduction/beyond.md; hours)"
	@echo "make bench    run the benchmarks"
	@echo "make test-long  the reproduction commands end to end (manipulator, goalkeeper, realtime, beyond)"
	@echo "make screenshots  the README's screenshots (docs/screenshots) from the browser tests at 1440 px"

$(UV):
	python3 -m venv $(TOOLS)
	$(TOOLS)/bin/pip install --quiet --disable-pip-version-check uv==$(UV_VERSION)

# .venv is rebuilt whenever the lock changes; `uv sync --frozen` never re-resolves. Bytecode is compiled
# at install (site-packages and the project's own packages): these machines set PYTHONDONTWRITEBYTECODE=1,
# and without .pyc files every `erlab` start compiled what it imported (4 s for --help instead of 0.1 s).
$(VENV)/.synced: uv.lock pyproject.toml | $(UV)
	$(UV) sync --frozen --inexact --python python3 --compile-bytecode
	$(PY) -m compileall -q -j 0 backend plants learners storage
	@touch $@

install: $(VENV)/.synced

# the deep-RL baselines (stable-baselines3's DQN and SAC, torch: 5.2 GB) beside the default install;
# `--inexact` above keeps a later plain sync from removing them
$(VENV)/.baselines: $(VENV)/.synced
	$(UV) sync --frozen --inexact --extra baselines --python python3 --compile-bytecode
	@touch $@

baselines: $(VENV)/.baselines

frontend/node_modules/.package-lock.json: frontend/package-lock.json
	cd frontend && npm ci --no-audit --no-fund

$(FRONTEND_DIST): $(FRONTEND_SOURCES) frontend/node_modules/.package-lock.json
	cd frontend && npm run build

frontend: $(FRONTEND_DIST)

browser:
	@bash scripts/ensure-chromium.sh

# the network-fault tests put a real fault proxy between a rig and the lab (tests/backend/test_rig_network.py)
$(TOXIPROXY):
	GOBIN=$(CURDIR)/$(TOOLS)/go/bin go install github.com/Shopify/toxiproxy/v2/cmd/server@$(TOXIPROXY_VERSION)

toxiproxy: $(TOXIPROXY)

lint: install frontend/node_modules/.package-lock.json
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	cd frontend && npm run lint

typecheck: install frontend
	$(VENV)/bin/mypy
	cd frontend && npm run typecheck

test: install baselines frontend browser toxiproxy lint typecheck
	$(VENV)/bin/pytest $(PYTEST_ARGS)

# beyond.md's runs (about 6 h on 2 cores), the deep-RL baselines among them: the extra installed first
beyond: install baselines
	$(VENV)/bin/erlab reproduce beyond

test-long: install baselines frontend browser toxiproxy
	$(VENV)/bin/pytest -m long

# the README's screenshots (docs/screenshots), taken by the browser tests at 1440 px
screenshots: install frontend browser toxiproxy
	ERLAB_SCREENSHOTS=docs/screenshots $(VENV)/bin/pytest -m browser tests/frontend

run: install frontend
	$(VENV)/bin/erlab serve

bench: install
	$(PY) benchmarks/run_all.py

clean:
	rm -rf $(VENV) $(TOOLS) frontend/node_modules frontend/dist
