"""A client loads none of the planning stack, and Ctrl-C ends any command with one line.

The client side (``import clients``, ``import armplan``, ``armplan --help`` and ``armplan
plan|sweep|ik|selftest --connect`` against a real service) is run in a fresh interpreter that
reports, as it exits, which of Pinocchio, coal, OMPL, TOPP-RA, matplotlib and meshcat it
loaded: none. Ctrl-C (SIGINT) at several moments of ``armplan plan`` — while it imports, while
it waits for a worker — ends it with exit 130 and one line, no traceback.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Final

import pytest
from benchmark_modules import load
from zenoh_fixtures import RunningProcess, router_command, running, serve_command

from service.ports import free_port, tcp_endpoint

STARTUP = load("startup")
PROBE: Final[str] = STARTUP.REPORT
"""Prefix of a probe program (the start-up benchmark's): at exit, it writes which of the
planning stack's libraries it loaded."""
CLI_PROBE: Final = PROBE + STARTUP.CLI
"""The ``armplan`` command, run under the probe."""
TWO_LINK: Final = (
    '{"robot": "two_link", "planner": "clfcbf", "start": [0.3, 0.2], "goal": [6.0, 3.0]}'
)
TWO_LINK_IK: Final = '{"robot": "two_link", "goal": [6.0, 3.0]}'
SWEEP: Final = (
    '{"robot": "point", "repulsive_weight": [1], "epsilon": [0.01], "nb_steps": 20, '
    '"starts": [0], "goals": [1]}'
)
RUN_TIMEOUT_S: Final = 120.0


def loaded(stderr: str) -> list[str]:
    """The heavy modules a probe reported."""
    reported: list[str] = STARTUP.loaded(stderr)
    return reported


def probe(code: str, *args: str, stdin: str = "") -> subprocess.CompletedProcess[str]:
    """Run ``code`` (after the probe's prefix) with ``args``; its exit code and output."""
    return subprocess.run(
        [sys.executable, "-c", PROBE + code, *args],
        input=stdin,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        check=False,
    )


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningProcess]:
    """``armplan serve`` on a free loopback port, one worker, answering plans."""
    port = free_port()
    log = tmp_path_factory.mktemp("light-client") / "serve.log"
    command = serve_command("--listen", tcp_endpoint(port), "--workers", "1")
    with running(command, log, port) as proc:
        deadline = time.monotonic() + 90.0
        while probe(CLI_PROBE, "plan", "--connect", proc.listening, "--request", "-",
                    stdin=TWO_LINK).returncode:  # fmt: skip
            if time.monotonic() > deadline:
                raise RuntimeError(f"no worker answered:\n{proc.log_text()}")
        yield proc


@pytest.mark.parametrize(
    "code",
    [
        "import clients",
        "from clients import PlanClient, FilterStream, PlanError",
        "import armplan; armplan.PlanClient",
        "import service.protocol, service.keys, service.filter_protocol",
        "import service.moveit_protocol, service.cartesian_protocol",
    ],
)
def test_importing_the_client_side_loads_no_planning_library(code: str) -> None:
    done = probe(code)
    assert done.returncode == 0, done.stderr
    assert loaded(done.stderr) == []


def test_the_public_api_loads_the_planners_when_used() -> None:
    done = probe("import armplan\nrobot = armplan.load_robot('two_link')\nprint(robot.nq)")
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "2"
    assert "pinocchio" in loaded(done.stderr)


def test_every_public_name_and_subpackage_of_armplan_resolves() -> None:
    code = (
        "import armplan\n"
        "names = [getattr(armplan, n) for n in armplan.__all__]\n"
        "subs = ['goals', 'ik', 'trajectories', 'rrt', 'moveit', 'viewer', 'figures', "
        "'selftest', 'replay', 'cli']\n"
        "print(len(names), [getattr(armplan, s).__name__ for s in subs])\n"
        "print(armplan.ik.solve_ik.__name__, armplan.trajectories.time_path.__name__)\n"
    )
    done = probe(code)
    assert done.returncode == 0, done.stderr
    first, second = done.stdout.splitlines()
    assert first.startswith("22 ['armplan.goals', 'armplan.ik'"), first
    assert second == "solve_ik time_path"


def test_help_loads_no_planning_library() -> None:
    for args in (["--help"], ["plan", "--help"], ["serve", "--help"], ["view", "--help"]):
        done = probe(CLI_PROBE.removeprefix(PROBE), *args)
        assert done.returncode == 0, (args, done.stderr)
        assert "usage: armplan" in done.stdout
        assert loaded(done.stderr) == [], args


@pytest.mark.parametrize(
    ("command", "stdin", "answer"),
    [
        (["plan", "--request", "-"], TWO_LINK, "two_link / clfcbf"),
        (["plan", "--request", "-", "--json"], TWO_LINK, '"planner":"clfcbf"'),
        (["sweep", "--request", "-"], SWEEP, "point"),
        (["ik", "--request", "-"], TWO_LINK_IK, "solved"),
        (["selftest"], "", "pass"),
    ],
)
def test_commands_of_a_client_load_no_planning_library(
    service: RunningProcess, command: list[str], stdin: str, answer: str
) -> None:
    args = [*command, "--connect", service.listening]
    done = probe(CLI_PROBE.removeprefix(PROBE), *args, stdin=stdin)
    assert done.returncode == 0, done.stderr
    assert answer in done.stdout, done.stdout
    assert loaded(done.stderr) == [], (command, done.stderr)


def test_python_dash_m_armplan_is_the_command() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "armplan", "--help"],
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("usage: armplan")


def test_a_users_own_modules_named_like_ours_do_not_shadow_armplan(tmp_path: Path) -> None:
    """A working folder holding ik.py, goals.py, cli.py ... (common names) changes nothing."""
    for name in ("ik", "goals", "cli", "rrt", "replay", "selftest", "viewer", "figures",
                 "trajectories", "moveit"):  # fmt: skip
        (tmp_path / f"{name}.py").write_text("raise ImportError('the user\\'s own module')\n")
    done = subprocess.run(
        [sys.executable, "-c", "from service.planning import PlanExecutor; print('ok')"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "ok"


@pytest.fixture(scope="module")
def bare_router(tmp_path_factory: pytest.TempPathFactory) -> Iterator[RunningProcess]:
    """A router that no worker connects to: a client waits there for a worker."""
    port = free_port()
    log = tmp_path_factory.mktemp("light-client-router") / "router.log"
    with running(router_command(port), log, port) as proc:
        yield proc


@pytest.mark.parametrize("delay_s", [0.3, 0.8, 1.5, 3.0])
def test_ctrl_c_at_any_moment_ends_with_one_line_and_130(
    bare_router: RunningProcess, delay_s: float, tmp_path: Path
) -> None:
    """SIGINT while the command imports, parses, connects or waits for a worker (10 s)."""
    request = tmp_path / "request.json"
    request.write_text(TWO_LINK)
    command = [sys.executable, "-m", "armplan", "plan", "--connect", bare_router.listening,
               "--request", str(request), "--discovery-timeout", "10"]  # fmt: skip
    process = subprocess.Popen(
        command,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        time.sleep(delay_s)
        assert process.poll() is None, "the command ended before Ctrl-C"
        os.killpg(process.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        stdout, stderr = process.communicate(timeout=RUN_TIMEOUT_S)
    finally:
        if process.poll() is None:
            process.kill()
            process.wait()
    assert process.returncode == 130, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    assert re.fullmatch(r"armplan( plan)?: interrupted(; .*)?", lines[0]), stderr
    assert stdout == ""
