# Two commands: `make demo` (set up, run the main job) and `make test` (set up, lint, test).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint setup system toolchain

# Debian packages the tests need: headless Chromium for the page checks, iproute2 for the
# network-namespace test host.
system:
	@command -v chromium >/dev/null && command -v ip >/dev/null || \
	  { echo "==> installing chromium and iproute2 (apt-get) for the page and network tests"; \
	    apt-get update -qq && apt-get install -y -qq chromium iproute2 >/dev/null; }

# Each step that takes a while says what it does first: a fresh `make demo` takes about 3 min.
$(BIN)/python:
	@echo "==> creating the environment $(VENV) ($(PYTHON) -m venv) and upgrading pip"
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# A C++ compiler and the Python headers build the compiled extensions (planners/_native.cpp,
# robots/_scene.cpp).
toolchain:
	@command -v g++ >/dev/null && $(PYTHON) -c 'import sysconfig, os, sys; \
	  sys.exit(not os.path.exists(os.path.join(sysconfig.get_paths()["include"], "Python.h")))' || \
	  { echo "==> installing g++ and python3-dev (apt-get) to compile the extensions"; \
	    apt-get update -qq && apt-get install -y -qq g++ python3-dev >/dev/null; }

NATIVE := setup.py planners/_native.cpp robots/_scene.cpp armplan/trajectories/_advance.cpp \
  armplan/rrt/_sampling.cpp $(wildcard include/*.h include/armplan/*.hpp)

$(VENV)/.runtime: pyproject.toml $(NATIVE) | toolchain $(BIN)/python
	@echo "==> installing armplan and its dependencies into $(VENV) (pip install -e .) and"
	@echo "    compiling the extensions planners/_native.cpp, robots/_scene.cpp,"
	@echo "    armplan/trajectories/_advance.cpp and armplan/rrt/_sampling.cpp (a few minutes)"
	$(BIN)/python -m pip install -q -e .
	touch $@

$(VENV)/.test: pyproject.toml $(NATIVE) | toolchain $(BIN)/python
	@echo "==> installing armplan, its dependencies and the test tools into $(VENV)"
	@echo "    (pip install -e '.[test]') and compiling the extensions planners/_native.cpp,"
	@echo "    robots/_scene.cpp, armplan/trajectories/_advance.cpp and armplan/rrt/_sampling.cpp"
	@echo "    (a few minutes)"
	$(BIN)/python -m pip install -q -e '.[test]'
	touch $@

setup: $(VENV)/.test

demo: $(VENV)/.runtime
	@echo "==> running the classic scenarios through the service (armplan demo)"
	$(BIN)/armplan demo

lint: $(VENV)/.test
	@echo "==> linting (ruff) and type checking (mypy)"
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

# pytest exits 5 when it collects no test: that is a failure here, not a pass. The suite runs on
# every core (pytest-xdist, pyproject's addopts) and starts many Python processes (services,
# workers, commands): bytecode is written once, even where PYTHONDONTWRITEBYTECODE is set.
test: lint system
	@echo "==> running the test suite (pytest, on every core)"
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests" >&2; exit 1; fi; exit $$rc

# pink and pyroboplan on the Panda problems P1–P3 (their own environment benchmarks/peers/.venv,
# made once by setup_env.sh), then armplan on the same problems and one table of all three;
# then RRT-Connect on P1–P4 (P4: a wall) beside pyroboplan's.
PEERS := benchmarks/peers
.PHONY: bench-peers
# The project's environment from `make demo` or `make setup` will do; without either, it is made.
bench-peers:
	@test -e $(VENV)/.runtime || test -e $(VENV)/.test || $(MAKE) $(VENV)/.runtime
	@test -x $(PEERS)/.venv/bin/python || bash $(PEERS)/setup_env.sh
	@echo "==> running pink and pyroboplan on P1–P3 ($(PEERS)/run_peers.py)"
	$(PEERS)/.venv/bin/python $(PEERS)/run_peers.py --out $(PEERS)/results.json
	@echo "==> running armplan on P1–P3 and comparing (benchmarks/arm_problems.py)"
	$(BIN)/python benchmarks/arm_problems.py --peers $(PEERS)/results.json
	@echo "==> running pyroboplan on P1–P4 (P4: a wall; $(PEERS)/run_peers.py --problem ...)"
	$(PEERS)/.venv/bin/python $(PEERS)/run_peers.py --peer pyroboplan --problem P1 \
	  --problem P2 --problem P3 --problem P4 --out $(PEERS)/results_rrt.json
	@echo "==> RRT-Connect on P1–P4 beside pyroboplan's (benchmarks/arm_problems.py --rrt)"
	$(BIN)/python benchmarks/arm_problems.py --rrt --peers $(PEERS)/results_rrt.json

# MotionBenchMaker's Panda problems (benchmarks/mbm/problems.tar.bz2: 4 scenes × 100) converted
# from MoveIt's messages, planned in-process with rrtconnect and the default request, every path
# checked by benchmarks/clearance.py; MBM_ARGS passes options (e.g. --collision-model capsules,
# --per-scene 10, --json mbm.json).
MBM_ARGS ?=
.PHONY: bench-moveit
bench-moveit:
	@test -e $(VENV)/.runtime || test -e $(VENV)/.test || $(MAKE) $(VENV)/.runtime
	@echo "==> every MotionBenchMaker problem through the moveit/plan key and armplan plan --scene (benchmarks/moveit_mbm.py $(MOVEIT_ARGS))"
	$(BIN)/python benchmarks/moveit_mbm.py $(MOVEIT_ARGS)

.PHONY: bench-mbm
bench-mbm:
	@test -e $(VENV)/.runtime || test -e $(VENV)/.test || $(MAKE) $(VENV)/.runtime
	@echo "==> planning the MotionBenchMaker problems and checking every path (benchmarks/mbm.py $(MBM_ARGS))"
	$(BIN)/python benchmarks/mbm.py $(MBM_ARGS)
	@echo "==> timing the compiled checks and the two RRT-Connect engines (benchmarks/sampling.py)"
	$(BIN)/python benchmarks/sampling.py
