# Two commands: `make demo` (set up, run the main job) and `make test` (set up, lint, test).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint setup system

# Debian packages the tests need: headless Chromium for the page checks, iproute2 for the
# network-namespace test host.
system:
	@command -v chromium >/dev/null && command -v ip >/dev/null || \
	  { apt-get update -qq && apt-get install -y -qq chromium iproute2 >/dev/null; }

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(VENV)/.runtime: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e .
	touch $@

$(VENV)/.test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $@

setup: $(VENV)/.test

demo: $(VENV)/.runtime
	$(BIN)/armplan demo

lint: $(VENV)/.test
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# pytest exits 5 when it collects no test: that is a failure here, not a pass.
test: lint system
	$(BIN)/python -m pytest; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests" >&2; exit 1; fi; exit $$rc
