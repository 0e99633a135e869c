"""Every example of README.md and docs/*.md runs against the current code.

The fenced code blocks of each page are collected in order:

- ``python`` blocks run, each page's blocks in order in one namespace, in a fresh interpreter
  per page (``sys.executable``, the project root as its working directory); the endpoint the
  examples name (``tcp/127.0.0.1:7447``) is replaced by that of a real ``armplan serve`` the
  module starts on a free loopback port. A comment whose first word is a status
  (``# converged ...``) is the output the docs show: a line the block printed must match it
  (words equal, numbers within 5 %, up to ``...`` or `` (``).
- ``sh`` blocks run command by command with ``bash -o pipefail`` in a scratch folder (which
  holds MotionBenchMaker's table_pick problem 1 as ``scene.yaml`` and ``request.yaml``), with
  ``armplan`` being this environment's; ``armplan serve`` lines stand for the module's service,
  and ``armplan plan|sweep|ik`` are sent to it. Each command must exit 0, and each comment
  line after a command (its output in the docs) must begin a line it printed with the same
  word.
- ``json`` and ``yaml`` blocks marked ``<!-- example request: PlanRequest -->`` (a model of
  :mod:`service.protocol`) are validated by that model, as are the requests the ``sh`` blocks
  pipe into ``armplan plan|sweep|ik``.

A block that cannot run here (hardware, TLS certificates, a ``make`` target of minutes, a
server that runs until Ctrl-C) carries ``<!-- example not run: <reason> -->`` on the line
before it; every other block runs, so a new example cannot go untested silently.
"""

from __future__ import annotations

import io
import json
import os
import re
import shlex
import subprocess
import sys
import tarfile
import tokenize
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final, get_args

import pytest
import yaml
from pydantic import BaseModel
from zenoh_fixtures import RunningProcess, serving

import service.protocol
from armplan.ik import CartesianStatus, IkStatus
from planners import Status
from service.filter_protocol import CommandStatusName

ROOT: Final = Path(__file__).resolve().parents[1]
PAGES: Final = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
DOCS_PAGES: Final = (
    "statuses",
    "real-arms",
    "trajectories",
    "sampling",
    "viewing",
    "service",
    "safety-filter",
    "moveit",
    "deployment",
    "figures",
    "benchmarks",
)
"""The topics of docs/, one page each, all linked from the README."""
DOC_ENDPOINT: Final = "tcp/127.0.0.1:7447"
"""The endpoint the examples name, replaced by the test's service."""
LANGUAGES: Final = ("python", "sh", "json", "yaml")
NOT_RUN: Final = re.compile(r"<!-- example not run: (?P<reason>.*?) -->")
REQUEST: Final = re.compile(r"<!-- example request: (?P<model>\w+) -->")
FENCE: Final = re.compile(r"^```(?P<language>\S*)\s*$")
STATUS_WORDS: Final = frozenset(
    {s.value for s in Status}
    | {s.value for s in IkStatus}
    | {s.value for s in CartesianStatus}
    | set(get_args(CommandStatusName))
)
"""First words of a comment that shows what a Python example prints."""
MBM_PROBLEMS: Final = ROOT / "benchmarks" / "mbm" / "problems.tar.bz2"
MOVEIT_FILES: Final = {
    "scene.yaml": "problems/table_pick_panda/scene0001.yaml",
    "request.yaml": "problems/table_pick_panda/request0001.yaml",
}
"""Files the MoveIt examples read, from MotionBenchMaker's table_pick problem 1."""
BLOCK_MARK: Final = "\x1eblock "
"""Printed by the runner before each Python block, to split its output by block."""
COMMAND_TIMEOUT_S: Final = 300.0
"""How long one example (a page's Python, one shell command) may take before it is stopped."""
PLAN_COMMAND: Final = re.compile(r"\barmplan (plan|sweep|ik)\b")
PIPED_REQUEST: Final = re.compile(
    r"^echo '(?P<json>[^']*)'\s*(?:\\\s*)?\|\s*armplan (?P<command>plan|sweep|ik)\b", re.DOTALL
)
MODEL_OF_COMMAND: Final = {"plan": "PlanRequest", "sweep": "SweepRequest", "ik": "IkRequest"}

RUNNER: Final = f"""
import json, sys
namespace = {{"__name__": "__main__"}}
for block in json.load(sys.stdin):
    print({BLOCK_MARK!r} + str(block["line"]), flush=True)
    code = "\\n" * block["line"] + block["code"]
    exec(compile(code, block["page"], "exec"), namespace)
    sys.stdout.flush()
"""
"""Runs a page's Python blocks in order in one namespace (tracebacks name the page's lines)."""


@dataclass(frozen=True)
class Block:
    """A fenced code block of a page.

    Attributes:
        page: The Markdown file.
        line: The line of its first code line (1-based).
        language: The fence's language.
        code: The code, without the fences.
        not_run: The reason it is not run, from its ``example not run`` comment, if any.
        request_model: The protocol model it is a request of, from its ``example request``.
    """

    page: Path
    line: int
    language: str
    code: str
    not_run: str | None
    request_model: str | None

    @property
    def name(self) -> str:
        """``page:line``, relative to the project root."""
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def blocks_of(page: Path) -> list[Block]:
    """The fenced code blocks of ``page``, in order, with the comment on the line before each."""
    lines = page.read_text().splitlines()
    found: list[Block] = []
    index = 0
    while index < len(lines):
        opening = FENCE.match(lines[index])
        if opening is None:
            index += 1
            continue
        end = next(i for i in range(index + 1, len(lines)) if lines[i].startswith("```"))
        before = lines[index - 1] if index > 0 else ""
        not_run, request = NOT_RUN.search(before), REQUEST.search(before)
        found.append(
            Block(
                page=page,
                line=index + 2,
                language=opening["language"],
                code="\n".join(lines[index + 1 : end]) + "\n",
                not_run=not_run["reason"].strip() if not_run else None,
                request_model=request["model"] if request else None,
            )
        )
        index = end + 1
    return found


ALL_BLOCKS: Final = [block for page in PAGES for block in blocks_of(page)]
PYTHON_PAGES: Final = sorted(
    {b.page for b in ALL_BLOCKS if b.language == "python" and b.not_run is None}
)
SHELL_BLOCKS: Final = [b for b in ALL_BLOCKS if b.language == "sh" and b.not_run is None]


def matches(expected: str, printed: str) -> bool:
    """Whether ``printed`` begins as ``expected`` does: words equal, numbers within 5 %.

    ``expected`` is read up to its first ``...`` (or ``…``) or `` (``.
    """
    shown = re.split(r"\.\.\.|…| \(", expected, maxsplit=1)[0].split()
    words = printed.split()
    if not shown or len(words) < len(shown):
        return False
    for want, got in zip(shown, words, strict=False):
        if "." in want and re.fullmatch(r"-?\d+\.\d+(e-?\d+)?", want):
            try:
                if abs(float(got) - float(want)) > 0.05 * abs(float(want)):
                    return False
            except ValueError:
                return False
        elif want != got:
            return False
    return True


def shown_outputs(code: str) -> list[str]:
    """The comments of a Python block that show what it prints (their first word a status)."""
    shown = []
    for token in tokenize.generate_tokens(io.StringIO(code).readline):
        if token.type == tokenize.COMMENT:
            text = token.string.lstrip("#").strip()
            if text and text.split()[0] in STATUS_WORDS:
                shown.append(text)
    return shown


def python_code(block: Block, endpoint: str, scratch: Path) -> str:
    """The block's code with the test's endpoint and the scratch copies of the files it reads."""
    code = block.code.replace(DOC_ENDPOINT, endpoint)
    for name in MOVEIT_FILES:
        code = code.replace(json.dumps(name), json.dumps(str(scratch / name)))
    return code


@dataclass
class Command:
    """One command of a shell block, and the output lines the docs show after it.

    Attributes:
        text: The command, continuation lines included.
        shown: The comment lines that follow it.
    """

    text: str
    shown: list[str] = field(default_factory=list)


def commands_of(code: str) -> list[Command]:
    """The commands of a shell block: lines joined across ``\\`` and open single quotes."""
    commands: list[Command] = []
    pending = ""
    for line in code.splitlines():
        if not pending and line.lstrip().startswith("#"):
            if commands:
                commands[-1].shown.append(line.lstrip("# ").rstrip())
            continue
        if not pending and not line.strip():
            continue
        pending = f"{pending}\n{line}" if pending else line
        if pending.count("'") % 2 == 0 and not pending.endswith("\\"):
            commands.append(Command(pending))
            pending = ""
    assert not pending, f"unfinished command: {pending!r}"
    return commands


def piped_requests() -> list[tuple[str, str, str]]:
    """(block, model name, JSON) of every request shown in a block: piped, or a marked block."""
    found = []
    for block in ALL_BLOCKS:
        if block.language == "sh":
            for command in commands_of(block.code):
                piped = PIPED_REQUEST.match(command.text)
                if piped is not None:
                    model = MODEL_OF_COMMAND[piped["command"]]
                    found.append((block.name, model, piped["json"]))
        elif block.request_model is not None:
            text = block.code
            if block.language == "yaml":
                text = json.dumps(yaml.safe_load(text))
            found.append((block.name, block.request_model, text))
    return found


@pytest.fixture(scope="module")
def endpoint(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Where the module's ``armplan serve`` (one worker, a peer on loopback) listens."""
    logs = tmp_path_factory.mktemp("docs-service")
    proc: RunningProcess
    with serving(logs / "serve.log") as (proc, _client):
        yield proc.listening


@pytest.fixture(scope="module")
def scratch(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shell examples' folder, with the files the MoveIt examples read."""
    folder = tmp_path_factory.mktemp("docs-scratch")
    with tarfile.open(MBM_PROBLEMS, "r:bz2") as archive:
        for name, member in MOVEIT_FILES.items():
            extracted = archive.extractfile(member)
            assert extracted is not None, member
            (folder / name).write_bytes(extracted.read())
    return folder


def shell_environment() -> dict[str, str]:
    """This environment's ``armplan`` and ``python`` first on the PATH."""
    bin_dir = str(Path(sys.executable).parent)
    return {**os.environ, "PATH": f"{bin_dir}{os.pathsep}{os.environ.get('PATH', '')}"}


def test_every_block_is_run_or_says_why_not() -> None:
    assert ALL_BLOCKS, "no code blocks found"
    for block in ALL_BLOCKS:
        if block.not_run is not None:
            assert block.not_run, f"{block.name}: 'example not run' without a reason"
            continue
        assert block.language in LANGUAGES, (
            f"{block.name}: a ```{block.language} block is neither run nor marked "
            "<!-- example not run: <reason> -->"
        )
        if block.language in ("json", "yaml"):
            assert block.request_model is not None, (
                f"{block.name}: a {block.language} block is neither a marked request "
                "(<!-- example request: PlanRequest -->) nor marked not run"
            )


def test_the_readme_links_every_docs_page_and_every_link_resolves() -> None:
    assert sorted(p.stem for p in (ROOT / "docs").glob("*.md")) == sorted(DOCS_PAGES)
    readme = (ROOT / "README.md").read_text()
    for name in DOCS_PAGES:
        assert f"](docs/{name}.md)" in readme, f"README does not link docs/{name}.md"
    for page in PAGES:
        for target in re.findall(r"\]\(([^)\s]+)\)", page.read_text()):
            if re.match(r"[a-z]+://", target):
                continue
            path, _, anchor = target.partition("#")
            linked = (page.parent / path).resolve() if path else page
            assert linked.is_file(), f"{page.relative_to(ROOT)}: {target} names no file"
            if anchor:
                assert anchor in anchors(linked), f"{page.relative_to(ROOT)}: no #{anchor}"


def anchors(page: Path) -> set[str]:
    """The anchors of a page's headings, as GitHub makes them."""
    found = set()
    fenced = False
    for line in page.read_text().splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and (heading := re.match(r"#+ (.*)", line)):
            found.add(re.sub(r"[^\w\- ]", "", heading[1].lower()).replace(" ", "-"))
    return found


@pytest.mark.parametrize(("name", "model", "text"), piped_requests(), ids=lambda v: str(v)[:40])
def test_the_requests_shown_are_valid_messages(name: str, model: str, text: str) -> None:
    message = getattr(service.protocol, model)
    assert issubclass(message, BaseModel), model
    message.model_validate_json(text)


@pytest.mark.parametrize("page", PYTHON_PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_the_python_examples_of_a_page_run(page: Path, endpoint: str, scratch: Path) -> None:
    blocks = [b for b in blocks_of(page) if b.language == "python" and b.not_run is None]
    payload = [
        {"page": str(page), "line": b.line - 1, "code": python_code(b, endpoint, scratch)}
        for b in blocks
    ]
    done = subprocess.run(
        [sys.executable, "-c", RUNNER],
        input=json.dumps(payload),
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=COMMAND_TIMEOUT_S,
        check=False,
    )
    assert done.returncode == 0, f"{page.name}:\n{done.stdout}\n{done.stderr}"
    printed = done.stdout.split(BLOCK_MARK)[1:]
    assert len(printed) == len(blocks), done.stdout
    for block, output in zip(blocks, printed, strict=True):
        lines = output.splitlines()[1:]
        for shown in shown_outputs(block.code):
            assert any(matches(shown, line) for line in lines), (
                f"{block.name}: the docs show {shown!r}, the example printed:\n{output}"
            )


@pytest.mark.parametrize("block", SHELL_BLOCKS, ids=lambda b: b.name)
def test_the_shell_examples_run(block: Block, endpoint: str, scratch: Path) -> None:
    ran = 0
    for command in commands_of(block.code):
        if re.match(r"armplan serve\b", command.text):
            continue  # the module's service stands for it
        text = command.text.replace(DOC_ENDPOINT, endpoint)
        if "--connect" not in text:
            text = PLAN_COMMAND.sub(rf"\g<0> --connect {endpoint}", text)
        done = subprocess.run(
            ["bash", "-o", "pipefail", "-c", text],
            cwd=scratch,
            env=shell_environment(),
            capture_output=True,
            text=True,
            timeout=COMMAND_TIMEOUT_S,
            check=False,
        )
        ran += 1
        assert done.returncode == 0, f"{block.name}: {shlex.quote(text)}\n{done.stderr}"
        printed = [line.strip() for line in done.stdout.splitlines()]
        for shown in command.shown:
            first = re.split(r"\.\.\.|…", shown, maxsplit=1)[0].split()
            if not first:
                continue
            assert any(line.split()[:1] == first[:1] for line in printed), (
                f"{block.name}: the docs show {shown!r} after {command.text!r}, it printed:\n"
                f"{done.stdout}"
            )
    assert ran, f"{block.name}: no command ran"
