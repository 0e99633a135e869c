"""What a user meets in a first hour with the command line: its messages, help, pipes and make.

Every command runs as its own process against real zenoh on loopback ports chosen free at run
time (multicast scouting off): a bare router with no worker, a router with user/password
authentication, and one ``armplan serve`` peer. Each is stopped by its PID when the module
ends.
"""

from __future__ import annotations

import os
import re
import shutil
import stat
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from secure_deployment import CLIENT_USER, Deployment
from zenoh_fixtures import (
    RunningProcess,
    cli_command,
    configured_router_command,
    plan_command,
    router_command,
    running,
    serve_command,
)

import planners
import robots
from armplan.cli.main import EXIT_BROKEN_PIPE, build_parser
from service.ports import free_port, tcp_endpoint
from service.protocol import SweepRequest, SweepRow

ROOT = Path(__file__).resolve().parent.parent
WORLD = planners.load_world("sphereworld")
PLAN = (
    '{"robot": "point", "planner": "clfcbf", "start": '
    f"{WORLD.starts[0, :2].tolist()}, "
    f'"goal": {WORLD.goals[0, :2].tolist()}}}'
)
ARM_PLAN = (
    '{"robot": "two_link", "planner": "clfcbf", "start": [-1.6237, -1.1756], '
    '"goal": [8.25, 0], "visualize": true}'
)
SWEEP = (
    '{"robot": "point", "repulsive_weight": [0.1, 1], "epsilon": [0.01], "nb_steps": 50, '
    '"starts": [0, 4], "goals": [1]}'
)
RUN_TIMEOUT_S = 120.0


def run(
    command: list[str], stdin: str = "", timeout: float = RUN_TIMEOUT_S
) -> subprocess.CompletedProcess[str]:
    """Run ``command`` to its end with ``stdin``; its exit code and output."""
    return subprocess.run(
        command, input=stdin, capture_output=True, text=True, timeout=timeout, check=False
    )


@pytest.fixture(scope="module")
def logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("first-hour")


@pytest.fixture(scope="module")
def bare_router(logs: Path) -> Iterator[RunningProcess]:
    """A router that no worker connects to."""
    port = free_port()
    with running(router_command(port), logs / "bare-router.log", port) as proc:
        yield proc


@pytest.fixture(scope="module")
def peer_service(logs: Path) -> Iterator[RunningProcess]:
    """``armplan serve`` as a peer on a free port, one worker, answering plans."""
    port = free_port()
    with running(
        serve_command("--listen", tcp_endpoint(port), "--workers", "1"), logs / "serve.log", port
    ) as proc:
        # The worker is ready once a plan comes back.
        deadline = time.monotonic() + 60.0
        while run(plan_command("--connect", proc.listening, "--request", "-"), PLAN).returncode:
            if time.monotonic() > deadline:
                raise RuntimeError(f"no worker answered:\n{proc.log_text()}")
        yield proc


# Item 8: a failed connection names the endpoint or file, the likely cause and the next step.


def test_no_service_names_the_endpoint_and_what_to_do() -> None:
    endpoint = tcp_endpoint(free_port())
    done = run(plan_command("--connect", endpoint, "--request", "-"), PLAN)
    assert done.returncode == 3
    assert done.stderr == (
        f"armplan plan: cannot connect to {endpoint}: nothing is listening there; start the "
        "service (armplan serve) or a router there, or give the right endpoint with --connect\n"
    )
    assert done.stdout == ""


def test_client_mode_workers_with_no_router_say_so_without_a_traceback() -> None:
    endpoint = tcp_endpoint(free_port())
    done = run(
        cli_command("serve", "--mode", "client", "--connect", endpoint, "--workers", "1"),
        timeout=60.0,
    )
    assert done.returncode == 1
    assert (
        f"worker could not start: cannot connect to {endpoint}: nothing is listening there"
        in done.stderr
    )
    assert "Traceback" not in done.stderr


def test_a_missing_config_file_is_named(tmp_path: Path) -> None:
    missing = tmp_path / "client.json5"
    done = run(plan_command("--config", str(missing), "--request", "-"), PLAN)
    assert done.returncode == 2
    assert done.stderr == (
        f"armplan plan: the zenoh config file {missing} does not exist (from --config); "
        "check the path\n"
    )


def test_serve_names_a_missing_config_file(tmp_path: Path) -> None:
    missing = tmp_path / "worker.json5"
    done = run(serve_command("--mode", "client", "--config", str(missing)), timeout=60)
    assert done.returncode == 1
    (line,) = [x for x in done.stderr.splitlines() if " ERROR " in x]
    assert line.endswith(
        f"ERROR the zenoh config file {missing} does not exist (from --config); check the path"
    )


def test_an_invalid_config_file_is_named_without_zenoh_source_paths(tmp_path: Path) -> None:
    broken = tmp_path / "client.json5"
    broken.write_text("{mode: ")
    done = run(cli_command("sweep", "--config", str(broken), "--request", "-"), SWEEP)
    assert done.returncode == 2
    assert done.stderr.startswith(f"armplan sweep: the zenoh config file {broken} cannot be read")
    assert ".rs:" not in done.stderr and "/.cargo/" not in done.stderr


def test_a_wrong_password_says_the_login_was_refused(tmp_path: Path) -> None:
    port = free_port()
    deployment = Deployment.create(tmp_path, tcp_endpoint(port), [CLIENT_USER])
    router = configured_router_command(deployment.router_config, deployment.endpoint)
    wrong = deployment.node_config(CLIENT_USER, password="not-" + deployment.passwords[CLIENT_USER])
    with running(router, tmp_path / "router.log", port):
        done = run(plan_command("--config", str(wrong), "--request", "-"), PLAN)
    assert done.returncode == 3
    assert done.stderr == (
        f"armplan plan: cannot connect to {deployment.endpoint}: authentication refused for "
        f"user '{CLIENT_USER}': check the user and password in {wrong} against the router's "
        "dictionary file\n"
    )


# Item 9: a router without workers.


DEFAULT_DISCOVERY_S = 5.0
SHORT_DISCOVERY_S = 0.5


@pytest.fixture(scope="module")
def discovery_waits(
    bare_router: RunningProcess,
) -> dict[str, tuple[subprocess.CompletedProcess[str], float]]:
    """``armplan plan`` with the default discovery wait and ``armplan sweep`` with a short one,
    against a router without workers: each run and its wall time [s], measured in the same run
    (so that their start-up costs, whatever the machine's speed, are alike)."""
    runs = {
        "default": (plan_command("--connect", bare_router.listening, "--request", "-"), PLAN),
        "short": (
            cli_command("sweep", "--connect", bare_router.listening, "--discovery-timeout",
                        str(SHORT_DISCOVERY_S), "--request", "-"),
            SWEEP,
        ),
    }  # fmt: skip
    out = {}
    for name, (command, payload) in runs.items():
        began = time.monotonic()
        done = run(command, payload)
        out[name] = (done, time.monotonic() - began)
    return out


def test_a_router_without_workers_says_so_at_once(
    bare_router: RunningProcess,
    discovery_waits: dict[str, tuple[subprocess.CompletedProcess[str], float]],
) -> None:
    done, elapsed = discovery_waits["default"]
    assert done.returncode == 3
    assert done.stderr == (
        f"armplan plan: no worker is registered on {bare_router.listening}: it answers, but no "
        "worker's liveliness token armplan/worker/* appeared within 5 s; start workers there "
        "(armplan serve --mode client --connect <router>), or check the key prefix (--prefix, "
        "here 'armplan')\n"
    )
    assert "no reply" not in done.stderr
    assert elapsed >= DEFAULT_DISCOVERY_S  # it waited for a worker to register
    # The discovery wait and nothing more (no further attempts): beyond the short run, whose
    # start-up is the same, it took the difference of the waits, and less than one more wait
    # on top (a second attempt would wait for discovery again).
    extra = elapsed - discovery_waits["short"][1] - (DEFAULT_DISCOVERY_S - SHORT_DISCOVERY_S)
    assert extra < DEFAULT_DISCOVERY_S, extra


def test_a_shorter_discovery_wait_fails_sooner(
    bare_router: RunningProcess,
    discovery_waits: dict[str, tuple[subprocess.CompletedProcess[str], float]],
) -> None:
    done, elapsed = discovery_waits["short"]
    assert done.returncode == 3
    assert f"armplan sweep: no worker is registered on {bare_router.listening}: " in done.stderr
    assert "appeared within 0.5 s" in done.stderr
    assert SHORT_DISCOVERY_S <= elapsed < discovery_waits["default"][1]


# Item 10: a second service on a taken port.


def test_a_second_serve_on_a_taken_port_says_how_to_choose_another(
    peer_service: RunningProcess,
) -> None:
    done = run(serve_command("--listen", peer_service.listening, "--workers", "1"), timeout=60)
    assert done.returncode == 1
    (line,) = [x for x in done.stderr.splitlines() if " ERROR " in x]
    assert line.endswith(
        f"ERROR cannot listen on {peer_service.listening}: the port is taken (another armplan "
        "serve, a router or another program listens there); stop it, or choose another "
        "endpoint with --listen tcp/127.0.0.1:<port>"
    )
    assert ".rs:" not in done.stderr


# Item 11: the worker's viewer URL in the summary.


def test_the_summary_shows_the_workers_viewer_url(peer_service: RunningProcess) -> None:
    done = run(plan_command("--connect", peer_service.listening, "--request", "-"), ARM_PLAN)
    assert done.returncode == 0, done.stderr
    viewer = [line for line in done.stdout.splitlines() if line.startswith("  viewer: ")]
    assert len(viewer) == 1, done.stdout
    assert re.fullmatch(
        r"  viewer: http://127\.0\.0\.1:\d+/scenes/[0-9a-f]{32}  "
        r"\(this plan's page on the answering worker, kept 600 s\)",
        viewer[0],
    ), viewer[0]


# Item 13: a closed pipe ends the command quietly with 141.


@pytest.mark.parametrize(
    ("command", "stdin"), [("plan", PLAN), ("sweep", SWEEP)], ids=["plan", "sweep"]
)
def test_a_closed_pipe_ends_the_command_quietly(
    peer_service: RunningProcess, command: str, stdin: str
) -> None:
    args = cli_command(command, "--connect", peer_service.listening, "--request", "-")
    proc = subprocess.Popen(
        args,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert proc.stdout is not None and proc.stdin is not None and proc.stderr is not None
    proc.stdout.close()  # the reader is gone before the command writes anything
    proc.stdin.write(stdin)
    proc.stdin.close()
    try:
        code = proc.wait(RUN_TIMEOUT_S)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.stderr.read() == ""
    proc.stderr.close()
    assert code == EXIT_BROKEN_PIPE == 141


def test_head_of_a_pipe_sees_no_traceback(peer_service: RunningProcess) -> None:
    sweep = " ".join(cli_command("sweep", "--connect", peer_service.listening, "--request", "-"))
    script = f'{sweep} | head -2; echo "exit=${{PIPESTATUS[0]}}" >&2'
    done = subprocess.run(
        ["bash", "-c", script],
        input=SWEEP,
        capture_output=True,
        text=True,
        timeout=RUN_TIMEOUT_S,
        check=False,
    )
    assert len(done.stdout.splitlines()) == 2
    assert re.fullmatch(r"exit=(0|141)\n", done.stderr), done.stderr


# Item 14: the sweep's table numbers starts and goals as the demo does.


def test_the_sweep_table_numbers_starts_from_1_and_goals_g1_g2(
    peer_service: RunningProcess,
) -> None:
    done = run(cli_command("sweep", "--connect", peer_service.listening, "--request", "-"), SWEEP)
    assert done.returncode == 0, done.stderr
    rows = [line.split() for line in done.stdout.splitlines() if "potential" in line.split()]
    assert len(rows) == 4, done.stdout
    header = next(line.split() for line in done.stdout.splitlines() if "planner" in line)
    start, goal = header.index("start"), header.index("goal")
    assert sorted({(r[start], r[goal]) for r in rows}) == [("1", "g2"), ("5", "g2")]


def test_the_wire_indices_stay_0_based_and_say_the_tables_count_from_1() -> None:
    request = SweepRequest.model_json_schema()["properties"]
    assert "printed tables number them from 1" in request["starts"]["description"]
    assert "g1" in request["goals"]["description"]
    cell = SweepRow.model_json_schema()["properties"]
    assert "from 0" in cell["start"]["description"] and "from 0" in cell["goal"]["description"]
    readme = (ROOT / "README.md").read_text()
    assert "printed tables number starts and goals from 1" in readme


# Item 12: every subcommand's help shows every default.


def _subcommands() -> dict[str, object]:
    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.dest == "command"]
    return dict(sub.choices)  # type: ignore[arg-type]


def _option_help(text: str, option: str) -> str:
    """The help of ``option`` in an ``--help`` text, whitespace collapsed."""
    flat = " ".join(text.split())
    start = flat.index(f" {option} ", flat.index("options:"))
    nxt = re.search(r" --[a-z][a-z-]* ", flat[start + len(option) + 2 :])
    end = start + len(option) + 2 + nxt.start() if nxt else len(flat)
    return flat[start:end]


@pytest.mark.parametrize("name", sorted(_subcommands()))
def test_every_option_of_every_subcommand_shows_its_default(name: str) -> None:
    done = run(cli_command(name, "--help"), timeout=30)
    assert done.returncode == 0, done.stderr
    parser = _subcommands()[name]
    for action in parser._actions:  # type: ignore[attr-defined]
        if not action.option_strings or action.dest == "help":
            continue
        option = action.option_strings[-1]
        text = _option_help(done.stdout, option)
        assert action.help, f"armplan {name} {option} has no help"
        if action.default is not None and action.default is not False:
            assert f"(default: {action.default})" in text, text
        elif action.nargs != 0 and not action.required and option != "--html":
            assert "default: " in text, text  # an unset option says what it means


def test_the_help_texts_say_what_each_command_has() -> None:
    sweep = " ".join(run(cli_command("sweep", "--help"), timeout=30).stdout.split())
    assert "--view" not in sweep and "--html" not in sweep
    figures = " ".join(run(cli_command("figures", "--help"), timeout=30).stdout.split())
    assert "--only N [N ...] regenerate only these figures, numbered 1-19 (default: all 19)" in (
        figures
    )
    assert "--out OUT output folder (default: docs/figures)" in figures
    view = " ".join(run(cli_command("view", "--help"), timeout=30).stdout.split())
    assert "--robot {panda,point,two_link,ur5}" in view
    assert "robot (default: two_link)" in view
    assert "until Ctrl-C" in _option_help(view, "--view")
    plan = " ".join(run(cli_command("plan", "--help"), timeout=30).stdout.split())
    assert "(default: 60.0)" in _option_help(plan, "--timeout")
    assert "(default: 3)" in _option_help(plan, "--attempts")


# Item 15: make says what it does before each long step.


def _stub_python(path: Path, log: Path) -> None:
    """A ``python3`` that logs its arguments; ``-m venv DIR`` makes DIR/bin stubs."""
    path.write_text(
        "#!/bin/sh\n"
        f'echo "python $*" >> {log}\n'
        'if [ "$1" = "-m" ] && [ "$2" = "venv" ]; then\n'
        '  mkdir -p "$3/bin"\n'
        f'  cp "$0" "$3/bin/python"\n'
        f'  printf \'#!/bin/sh\\necho "armplan $*" >> {log}\\necho "demo table"\\n\' '
        '> "$3/bin/armplan"\n'
        '  chmod +x "$3/bin/armplan"\n'
        "fi\n"
    )
    path.chmod(path.stat().st_mode | stat.S_IXUSR)


def test_make_demo_says_what_it_does_at_each_step(tmp_path: Path) -> None:
    work = tmp_path / "tree"
    work.mkdir()
    shutil.copy(ROOT / "Makefile", work / "Makefile")
    for name in (
        "pyproject.toml",
        "setup.py",
        "planners/_native.cpp",
        "robots/_scene.cpp",
        "armplan/trajectories/_advance.cpp",
        "armplan/rrt/_sampling.cpp",
    ):
        (work / name).parent.mkdir(parents=True, exist_ok=True)
        (work / name).write_text("")
    log = tmp_path / "calls.log"
    python = tmp_path / "python3"
    _stub_python(python, log)
    env = {**os.environ, "PATH": f"{tmp_path}:{os.environ['PATH']}"}
    done = subprocess.run(
        ["make", "--no-print-directory", "-s", "demo", f"PYTHON={python}"],
        cwd=work,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if line.startswith(("==>", "    "))]
    assert lines == [
        f"==> creating the environment .venv ({python} -m venv) and upgrading pip",
        "==> installing armplan and its dependencies into .venv (pip install -e .) and",
        "    compiling the extensions planners/_native.cpp, robots/_scene.cpp,",
        "    armplan/trajectories/_advance.cpp and armplan/rrt/_sampling.cpp (a few minutes)",
        "==> running the classic scenarios through the service (armplan demo)",
    ]
    assert done.stdout.rstrip().endswith("demo table")
    calls = log.read_text().splitlines()
    assert calls[-1] == "armplan demo"
    assert any(c.endswith("pip install -q -e .") for c in calls)


def test_the_demo_table_meets_a_closed_pipe_with_a_broken_pipe_not_an_exit(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from armplan.cli.demo import print_table
    from planners import load_world
    from planners.classic import demo_scenarios

    world = load_world("sphereworld")
    point = robots.load("point")
    scenario = demo_scenarios(world)[0]
    rows = [(scenario, scenario.run(world, point))]
    read, write = os.pipe()
    os.close(read)  # the reader of the pipe is gone
    closed = os.fdopen(write, "w")
    monkeypatch.setattr(sys, "stdout", closed)
    try:
        with pytest.raises(BrokenPipeError):
            print_table(rows)
    finally:
        monkeypatch.undo()
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, write)  # what is left in the file's buffer goes nowhere
        os.close(devnull)
        closed.close()
