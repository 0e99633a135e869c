# Two commands: `make demo` (set up, run the main job) and `make test` (set up, lint, test).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint setup system toolchain

# Debian packages the tests need: headless Chromium for the page checks, iproute2 for the
# network-namespace test host.
system:
	@command -v chromium >/dev/null && command -v ip >/dev/null || \
	  { apt-get update -qq && apt-get install -y -qq chromium iproute2 >/dev/null; }

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# A C++ compiler and the Python headers build the compiled extensions (planners/_native.cpp,
# robots/_scene.cpp).
toolchain:
	@command -v g++ >/dev/null && $(PYTHON) -c 'import sysconfig, os, sys; \
	  sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' || \
	  { apt-get update -qq && apt-get install -y -qq g++ python3-dev >/dev/null; }

NATIVE := setup.py planners/_native.cpp robots/_scene.cpp $(wildcard include/*.h include/armplan/*.hpp)

$(VENV)/.runtime: pyproject.toml $(NATIVE) | toolchain $(BIN)/python
	$(BIN)/python -m pip install -q -e .
	touch $@

$(VENV)/.test: pyproject.toml $(NATIVE) | toolchain $(BIN)/python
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
