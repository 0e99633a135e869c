"""Soak: ``armplan serve`` with two workers under mixed load, its workers watched for growth.

Run ``python benchmarks/soak.py`` (10 minutes; ``--duration 60`` is the short version the tests
run, with the same checks). The service runs as a process on a free loopback port (multicast
scouting off, :class:`bench.Service`); ``--clients`` threads, each with its own
:class:`clients.PlanClient` and zenoh session, go round a fixed mix of requests (:data:`MIX`,
each client from its own place in it) until the time is up: plans of every kind (potential
field and CLF-CBF; point robot, two-link arm, Panda with pose and joint goals, timed into
trajectories; RRT-Connect; progress replies; a shared world by name), IK, sweeps, filter
queries, filter streams opened, driven and closed, shared world updates, and bad requests that
must be answered with their error code. Every second, each worker's resident memory, open file
descriptors and threads are read from /proc by its PID (the supervisor's too, which carries
the service's zenoh session). The threads of zenoh's runtime pools (named ``app-N``, ``net-N``,
``rx-N``, ``tx-N``, ``acc-N``) are counted apart: a pool starts threads while the load keeps
it busy and ends them once they idle, up to the pool's configured most, so their count
follows the load, not a leak; ``threads`` are the process's other threads.

Definitions (``--warm-up`` and ``--window`` change them):

- warm-up: the first 20 % of the run, at least 40 s (120 s of 600, 40 s of 60); nothing of it
  is judged. Under this load the workers' and the supervisor's RSS rises by a fifth to a half
  in the first two minutes, most of it in the first, and then levels off (the same requests
  planned in one process add nothing after their first pass): a short run's warm-up must
  cover most of that rise;
- windows: a tenth of the run, at least 10 s (60 s of 600, 10 s of 60); the *first window*
  starts when the warm-up ends, the *last window* ends with the run (in the 60 s run, the
  two are 40–50 s and 50–60 s).

Checks (the script exits 1 when one fails):

- memory: each process's largest RSS in the last window is less than 10 % above its median
  RSS in the first window;
- flat: each process's largest count of open file descriptors (threads outside zenoh's
  runtime pools) in the last window is at most its largest in the first window + 8 (+ 2);
- latency: the p99 of the last window's requests (every kind, by when they started) is at most
  1.5 × the first window's;
- replies: every request got a reply of its kind whose ``id`` is its own, from a worker of the
  service, the same answer (status, steps, trajectory status) as the first time the same
  request was answered (deterministic kinds), and every bad request its documented error
  code: anything else (another code, no reply, a reply that does not follow protocol v1) is a
  failure, and there must be none;
- workers: the same worker PIDs at the end as at the start (none died and was replaced), and
  their own counts of plan, sweep and IK requests answered and rejected, read once no worker
  holds a request any more, equal the clients'. An attempt a client gave up and sent to
  another worker (``PlanClient.retries``: a reply that did not come, a worker that seemed
  gone) is still counted by the worker that had it, once it ends there: with retries, each
  of the workers' counts is at least the clients', and their sum at most the clients' sum
  plus the retries;
- coverage: every kind of the mix ran.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import random
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import bench
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from clients import ClientError, PlanClient, PlanError
from service.protocol import MAX_REQUEST_BYTES, ErrorCode, HealthReply

DURATION_S: Final = 600.0
"""How long the load runs unless told [s]."""
WARM_UP_SHARE: Final = 0.2
"""The share of the run that is warm-up unless told."""
MIN_WARM_UP_S: Final = 40.0
"""Shortest warm-up unless told [s]."""
WINDOW_SHARE: Final = 0.1
"""A window's share of the run unless told."""
MIN_WINDOW_S: Final = 10.0
"""Shortest window unless told [s]."""
RSS_GROWTH_LIMIT: Final = 0.10
"""Largest growth of a process's RSS from the first window to the last."""
FD_SLACK: Final = 8
"""How many more open file descriptors the last window may see than the first."""
THREAD_SLACK: Final = 2
"""How many more threads the last window may see than the first (a plan's progress thread,
a stream being opened)."""
P99_RATIO_LIMIT: Final = 1.5
"""Largest ratio of the last window's p99 latency to the first window's."""
SAMPLE_PERIOD_S: Final = 1.0
"""How often the processes are read unless told [s]."""
REQUEST_TIMEOUT_S: Final = 60.0
"""How long a client waits for one reply before it asks another worker [s]."""
START_TIMEOUT_S: Final = 90.0
"""How long the clients wait for every worker [s]."""
STOP_TIMEOUT_S: Final = 120.0
"""How long the clients may take to finish their last request after the run [s]."""
SHARED_WORLD: Final = "bench"
"""The shared world the mix plans, filters and streams in (``bench.FILTERS``' name)."""
STREAM_STATES: Final = 20
"""States a stream of the mix sends before it is closed."""
PAGE: Final = os.sysconf("SC_PAGE_SIZE")
POOL_THREAD: Final = re.compile(r"(app|net|rx|tx|acc)-\d+")
"""The names of the threads of zenoh's runtime pools (their count follows the load)."""
DRAIN_TIMEOUT_S: Final = 120.0
"""How long the workers may take to end the requests they still hold after the run [s]."""

WORLD = bench.WORLD
FILTERS: Final = bench.FILTERS
"""The benchmark's filter queries, by name (two_link, panda, panda_shared)."""
POINT_STARTS: Final = WORLD.starts[:, :2].tolist()
GOALS: Final = WORLD.goals[:, :2].tolist()
THETA_STARTS: Final = WORLD.theta_starts.tolist()
PANDA_START: Final = bench.FILTER_START
PANDA_TARGETS: Final = (
    [-0.4, -0.5, -0.2, -2.3, 0.0, 1.7, 1.0],
    [0.5, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8],
    [-0.5, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8],
    [0.0, -0.9, 0.3, -2.5, 0.0, 1.9, 0.5],
)
"""Joint goals of the Panda: configurations clear of itself and of the ball by the margin
(the gradient planner's plans to them end short and are answered by the fallback)."""
BALL_SHIFTS: Final = 10
"""How many positions of the Panda's ball the mix uses (more inline worlds than a worker
keeps built, so that its cache turns over)."""


def ball_world(shift: int) -> dict[str, Any]:
    """The README's ball beside the Panda, moved ``shift`` cm along y."""
    center = [0.5, 0.12 + 0.01 * shift, 0.62]
    return {"spheres": [{"center": center, "radius": 0.08, "influence": 0.1}]}


POSE_GOAL: Final = {"position": [0.45, 0.25, 0.35], "rpy": [3.1, -0.4, -0.2]}


def _plans() -> dict[str, list[dict[str, Any]]]:
    """The plan requests of the mix, by kind."""
    pairs = [(s, g) for s in POINT_STARTS for g in GOALS]
    two_link_gradient = {
        "potential": {"shape": "quadratic", "repulsive_weight": 0.005},
        "epsilon": 0.0005,
        "nb_steps": 5000,
    }
    return {
        "point potential": [
            {"robot": "point", "planner": "potential", "start": s, "goal": g} for s, g in pairs
        ],
        "point clfcbf": [
            {"robot": "point", "planner": "clfcbf", "start": s, "goal": g} for s, g in pairs
        ],
        "two_link potential": [
            {"robot": "two_link", "planner": "potential", "start": t, "goal": GOALS[1]}
            | two_link_gradient
            for t in THETA_STARTS
        ],
        "two_link clfcbf": [
            {"robot": "two_link", "planner": "clfcbf", "start": t, "goal": g}
            for t in THETA_STARTS
            for g in GOALS
        ],
        "panda pose": [
            {
                "robot": "panda",
                "planner": "clfcbf",
                "start": PANDA_START,
                "goal": POSE_GOAL,
                "world": ball_world(k),
            }
            for k in range(BALL_SHIFTS)
        ],
        "panda joint": [
            {
                "robot": "panda",
                "planner": planner,
                "start": PANDA_START,
                "goal": {"configuration": target},
                "world": ball_world(k),
            }
            for k, target in enumerate(PANDA_TARGETS)
            for planner in ("clfcbf", "potential")
        ],
        "panda progress": [{**bench.HEAVY, "progress": True}],
        "rrtconnect": [
            {
                "robot": "panda",
                "planner": "rrtconnect",
                "start": PANDA_START,
                "goal": {"configuration": target},
                "world": ball_world(0),
                "seed": seed,
            }
            for target in PANDA_TARGETS
            for seed in range(2)
        ],
        "panda shared world": [
            {
                "robot": "panda",
                "planner": "clfcbf",
                "start": PANDA_START,
                "goal": POSE_GOAL,
                "world": SHARED_WORLD,
            }
        ],
    }


PLANS: Final = _plans()
IKS: Final = [
    {"robot": "panda", "goal": POSE_GOAL, "world": ball_world(k), "seed": k, "time_limit": 10.0}
    for k in range(3)
]
SWEEPS: Final = [
    {
        "robot": "point",
        "planner": ["potential", "clfcbf"],
        "repulsive_weight": [1.0, 50.0],
        "epsilon": [epsilon],
        "starts": [0, 2],
    }
    for epsilon in (0.01, 0.02)
]
CHANGING: Final = frozenset({"panda shared world"})
"""Kinds whose answers may change during the run (their shared world moves)."""

GOOD_POINT: Final = {"robot": "point", "planner": "potential", "start": [-7.5, 1.5]}
BAD_REQUESTS: Final[tuple[tuple[str, bytes, ErrorCode], ...]] = (
    ("plan", b'{"robot": "point", "planner": ', ErrorCode.MALFORMED_JSON),
    ("plan", b"", ErrorCode.MALFORMED_JSON),
    ("plan", json.dumps({**GOOD_POINT, "robot": "r2d2", "goal": [8.25, 0]}).encode(),
     ErrorCode.UNKNOWN_ROBOT),
    ("plan", json.dumps({**GOOD_POINT, "goal": [8.25, 0], "world": "mars"}).encode(),
     ErrorCode.UNKNOWN_WORLD),
    ("plan", json.dumps({**GOOD_POINT, "goal": [8.25, 0, 1]}).encode(), ErrorCode.WRONG_DIMENSION),
    ("plan", b'{"robot": "point", "planner": "potential", "start": [NaN, 1.5], "goal": [8, 0]}',
     ErrorCode.NON_FINITE),
    ("plan", json.dumps({"robot": "panda", "planner": "clfcbf", "start": [4.0, *PANDA_START[1:]],
                         "goal": [0.4, 0.0, 0.5]}).encode(), ErrorCode.OUT_OF_LIMITS),
    ("plan", json.dumps({**GOOD_POINT, "start": [3.75, 0.0], "goal": [8.25, 0]}).encode(),
     ErrorCode.START_IN_COLLISION),
    ("plan", json.dumps({**GOOD_POINT, "goal": [8.25, 0], "nb_steps": 20_001}).encode(),
     ErrorCode.TOO_LARGE),
    ("plan", json.dumps({**GOOD_POINT, "goal": [8.25, 0]}).encode() + b" " * MAX_REQUEST_BYTES,
     ErrorCode.TOO_LARGE),
    ("plan", json.dumps(GOOD_POINT).encode(), ErrorCode.INVALID_REQUEST),
    ("plan", json.dumps({**GOOD_POINT, "robot": {"urdf": "/etc/passwd", "tool_frame": "tool"},
                         "goal": [8.25, 0]}).encode(), ErrorCode.FORBIDDEN),
    ("sweep", json.dumps({"robot": "point", "repulsive_weight": [1.0] * 300,
                          "epsilon": [0.01]}).encode(), ErrorCode.TOO_LARGE),
    ("ik", json.dumps({"robot": "r2d2", "goal": [0.4, 0.0, 0.5]}).encode(),
     ErrorCode.UNKNOWN_ROBOT),
    ("filter", json.dumps({"robot": "panda", "q": [0.0, 0.0], "qdot_ref": [0.0, 0.0]}).encode(),
     ErrorCode.WRONG_DIMENSION),
    ("filter", json.dumps({**FILTERS["two_link"], "world": "mars"}).encode(),
     ErrorCode.UNKNOWN_WORLD),
    ("stream", json.dumps({"robot": "r2d2"}).encode(), ErrorCode.UNKNOWN_ROBOT),
)  # fmt: skip
"""Bad requests and the error code each must get: (key, payload, code)."""

MIX: Final = (
    ("point potential", 3), ("point clfcbf", 3), ("two_link potential", 2),
    ("two_link clfcbf", 2), ("panda pose", 2), ("panda joint", 2), ("panda progress", 1),
    ("rrtconnect", 1), ("panda shared world", 1), ("ik", 1), ("sweep", 1), ("filter", 6),
    ("stream", 1), ("world update", 1), ("bad request", 4),
)  # fmt: skip
"""The kinds of request of one round of a client, and how many of each a round sends."""


@dataclass(frozen=True)
class Sample:
    """One reading of a process from /proc.

    Attributes:
        at: When, since the load started [s].
        rss: Resident memory [bytes].
        fds: Open file descriptors.
        threads: Threads outside zenoh's runtime pools.
        pool_threads: Threads of zenoh's runtime pools (see :data:`POOL_THREAD`).
    """

    at: float
    rss: int
    fds: int
    threads: int
    pool_threads: int = 0


def read_process(pid: int, at: float) -> Sample | None:
    """Process ``pid``'s RSS, open descriptors and threads, or ``None`` once it is gone."""
    try:
        statm = Path(f"/proc/{pid}/statm").read_text().split()
        fds = len(os.listdir(f"/proc/{pid}/fd"))
        names = []
        for task in os.listdir(f"/proc/{pid}/task"):
            with contextlib.suppress(OSError):  # a thread that ended meanwhile
                names.append(Path(f"/proc/{pid}/task/{task}/comm").read_text().strip())
    except OSError:
        return None
    pool = sum(1 for name in names if POOL_THREAD.fullmatch(name))
    return Sample(at, int(statm[1]) * PAGE, fds, len(names) - pool, pool)


def _stat(pid: int) -> list[str] | None:
    """The fields of ``/proc/<pid>/stat`` after the command name (state first), if it exists."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return stat[stat.rindex(")") + 2 :].split()


def parent_of(pid: int) -> int | None:
    """The parent of process ``pid`` (from /proc), or ``None`` once it is gone."""
    fields = _stat(pid)
    return None if fields is None else int(fields[1])


def is_alive(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie."""
    fields = _stat(pid)
    return fields is not None and fields[0] != "Z"


@dataclass(frozen=True)
class Call:
    """One request of the load.

    Attributes:
        kind: Its kind (an entry of :data:`MIX`).
        at: When it was sent, since the load started [s].
        seconds: How long until its reply [s].
        failure: What was wrong with its reply, or ``None``.
        outcome: The plan's status, or the error code it got.
        answered: Plan, sweep and IK replies it got (the workers count them).
        rejected: Plan, sweep and IK error replies it got.
        retried: Attempts its client gave up and sent to another worker.
    """

    kind: str
    at: float
    seconds: float
    failure: str | None
    outcome: str
    answered: int = 0
    rejected: int = 0
    retried: int = 0


@dataclass(frozen=True)
class Outcome:
    """What an action found: a failure or ``None``, the outcome and the workers' counts."""

    failure: str | None
    outcome: str
    answered: int = 0
    rejected: int = 0


class Shared:
    """What the clients share: the workers, first answers, the world lock, the calls."""

    def __init__(self, workers: Sequence[str]) -> None:
        self.workers = frozenset(workers)
        self.world_lock = threading.Lock()
        self.world_shift = 0
        self._lock = threading.Lock()
        self._first: dict[str, str] = {}
        self.calls: list[Call] = []

    def same_as_first(self, request: str, answer: str) -> str | None:
        """``None`` if ``answer`` is the first answer to ``request`` seen, else what changed."""
        with self._lock:
            first = self._first.setdefault(request, answer)
        return None if first == answer else f"answered {answer}, first {first}"

    def record(self, call: Call) -> None:
        """Keep one call."""
        with self._lock:
            self.calls.append(call)

    def snapshot(self) -> list[Call]:
        """The calls so far."""
        with self._lock:
            return list(self.calls)


@dataclass
class Driver:
    """One client thread's side: its client, its generator and its request numbers."""

    index: int
    client: PlanClient
    shared: Shared
    rng: random.Random
    sent: int = 0

    def next_id(self) -> str:
        """A request id of this client's own."""
        self.sent += 1
        return f"soak-{self.index}-{self.sent}"

    def pick(self, choices: Sequence[Any]) -> Any:
        """One of ``choices``, by this client's generator."""
        return choices[self.rng.randrange(len(choices))]


def _reply_problem(driver: Driver, reply: Any, request_id: str) -> str | None:
    """What is wrong with a reply's id or worker, or ``None``."""
    if reply.id != request_id:
        return f"the reply's id is {reply.id!r}, not {request_id!r}"
    if reply.worker not in driver.shared.workers:
        return f"answered by {reply.worker!r}, not a worker of the service"
    return None


Answer = Callable[[Any], tuple[str, str]]
"""A reply's outcome (a status) and its answer (what must be the same every time)."""


def _planned(
    driver: Driver, kind: str, call: Callable[..., Any], request: Mapping[str, Any], answer: Answer
) -> Outcome:
    """Send ``request`` with an id of its own; check the reply's id, worker and answer."""
    request_id = driver.next_id()
    reply = call({**request, "id": request_id})
    outcome, found = answer(reply)
    problem = _reply_problem(driver, reply, request_id)
    if problem is None and kind not in CHANGING:
        problem = driver.shared.same_as_first(json.dumps(request, sort_keys=True), found)
    return Outcome(problem, outcome, answered=1)


def plan_answer(reply: Any) -> tuple[str, str]:
    """A plan's status (with its trajectory's), and its status, steps and trajectory status."""
    timed = reply.trajectory.status if reply.trajectory is not None else None
    outcome = reply.status if timed is None else f"{reply.status} ({timed})"
    return outcome, f"{reply.status} {reply.steps} {timed}"


def plan_action(kind: str) -> Callable[[Driver], Outcome]:
    """A plan of ``kind`` from :data:`PLANS`, checked against its first answer."""
    requests = PLANS[kind]

    def run(driver: Driver) -> Outcome:
        request = driver.pick(requests)
        progress: list[int] = []
        outcome = _planned(
            driver, kind,
            lambda r: driver.client.plan(r, on_progress=lambda p: progress.append(p.step)),
            request, plan_answer,
        )  # fmt: skip
        if outcome.failure is None and progress and progress != sorted(progress):
            return Outcome(f"progress steps out of order: {progress}", outcome.outcome, 1)
        return outcome

    return run


def ik_action(driver: Driver) -> Outcome:
    """An IK request of :data:`IKS`."""
    return _planned(
        driver,
        "ik",
        driver.client.ik,
        driver.pick(IKS),
        lambda r: (r.status, f"{r.status} {r.found}"),
    )


def sweep_action(driver: Driver) -> Outcome:
    """A sweep of :data:`SWEEPS`."""

    def cells(reply: Any) -> tuple[str, str]:
        statuses = "/".join(sorted({c.status for c in reply.cells}))
        return statuses, f"{[(c.status, c.steps) for c in reply.cells]}"

    return _planned(driver, "sweep", driver.client.sweep, driver.pick(SWEEPS), cells)


def filter_action(driver: Driver) -> Outcome:
    """A filter query of :data:`FILTERS`."""
    name = driver.pick(sorted(FILTERS))
    reply = driver.client.filter(FILTERS[name])
    if reply.status not in ("ok", "modified"):
        return Outcome(f"filter {name}: {reply.status} ({reply.reason})", reply.status)
    if reply.worker not in driver.shared.workers:
        return Outcome(f"filter answered by {reply.worker!r}", reply.status)
    return Outcome(None, reply.status)


def stream_action(driver: Driver) -> Outcome:
    """Open a stream, drive it, send one state of the wrong size, close it.

    Every state must get its command (``ok`` or ``modified``), the bad one an ``error``
    command with the code ``wrong_dimension``.
    """
    name = driver.pick(["two_link", "panda_shared"])
    fields = dict(FILTERS[name])
    q = fields.pop("q")
    reference = {k: fields.pop(k) for k in ("qdot_ref", "tool_velocity") if k in fields}
    with driver.client.open_stream({**fields, "watchdog_s": 2.0}) as stream:
        if stream.worker not in driver.shared.workers:
            return Outcome(f"stream opened on {stream.worker!r}", "opened")
        for k in range(STREAM_STATES):
            if k == STREAM_STATES // 2:
                bad = stream.wait(stream.send([*q, 0.0], **reference), timeout=5.0)
                code = bad.command.error.code if bad.command and bad.command.error else None
                if bad.status != "error" or code != ErrorCode.WRONG_DIMENSION:
                    return Outcome(f"a state of the wrong size got {bad.status} {code}", "error")
            command = stream.step(q, **reference, timeout=5.0)
            if command.status not in ("ok", "modified"):
                return Outcome(f"stream state {k}: {command.status} ({command.reason})", "error")
    return Outcome(None, "closed")


def world_action(driver: Driver) -> Outcome:
    """Move the shared world's ball (one client at a time) until every worker holds it."""
    shared = driver.shared
    with shared.world_lock:
        shared.world_shift = (shared.world_shift + 1) % 5
        world = json.loads(json.dumps(bench.FILTER_CELL))
        world["obstacles"][0]["position"][1] = 0.03 + 0.002 * shared.world_shift
        stamp = driver.client.put_world(SHARED_WORLD, world, timeout=30.0)
    return Outcome(None if stamp.name == SHARED_WORLD else f"put {stamp}", "held everywhere")


def bad_action(driver: Driver) -> Outcome:
    """A bad request of :data:`BAD_REQUESTS`: its error code, or a failure."""
    key, payload, code = driver.pick(BAD_REQUESTS)
    planned = key in ("plan", "sweep", "ik")
    senders: dict[str, Callable[[bytes], Any]] = {
        "plan": driver.client.plan,
        "sweep": driver.client.sweep,
        "ik": driver.client.ik,
        "filter": driver.client.filter,
        "stream": driver.client.open_stream,
    }
    send = senders[key]
    try:
        reply = send(payload)
    except PlanError as exc:
        wrong = None if exc.code == code else f"{key}: {exc.code.value}, not {code.value}: {exc}"
        return Outcome(wrong, exc.code.value, rejected=int(planned))
    if key == "stream":
        reply.close()
    return Outcome(f"{key}: a reply to a bad request, not {code.value}", "answered", int(planned))


ACTIONS: Final[dict[str, Callable[[Driver], Outcome]]] = {
    **{kind: plan_action(kind) for kind in PLANS},
    "ik": ik_action,
    "sweep": sweep_action,
    "filter": filter_action,
    "stream": stream_action,
    "world update": world_action,
    "bad request": bad_action,
}


def round_of(index: int, seed: int) -> list[str]:
    """Client ``index``'s round: the kinds of :data:`MIX`, in an order of its own."""
    kinds = [kind for kind, count in MIX for _ in range(count)]
    random.Random(seed * 1000 + index).shuffle(kinds)
    return kinds


def drive(driver: Driver, kinds: Sequence[str], start: float, stop: threading.Event) -> None:
    """Send ``kinds`` round after round until ``stop``; record every call."""
    shared = driver.shared
    while not stop.is_set():
        for kind in kinds:
            if stop.is_set():
                return
            began = time.monotonic()
            retries = driver.client.retries
            try:
                outcome = ACTIONS[kind](driver)
            except PlanError as exc:
                outcome = Outcome(f"error reply to a good request: {exc}", exc.code.value)
            except ClientError as exc:
                outcome = Outcome(f"no reply: {type(exc).__name__}: {exc}", "lost")
            except Exception as exc:  # anything else is an undocumented answer
                outcome = Outcome(f"{type(exc).__name__}: {exc}", "undocumented")
            ended = time.monotonic()
            shared.record(
                Call(kind, began - start, ended - began, outcome.failure, outcome.outcome,
                     outcome.answered, outcome.rejected, driver.client.retries - retries)
            )  # fmt: skip


@dataclass(frozen=True)
class Check:
    """One verdict of the soak.

    Attributes:
        name: What is checked.
        subject: Of what (a process, the requests).
        figure: The measured figure.
        limit: What it must meet.
        passed: Whether it does.
    """

    name: str
    subject: str
    figure: str
    limit: str
    passed: bool


@dataclass(frozen=True)
class Windows:
    """The run's warm-up and its first and last windows [s] since the load started."""

    duration: float
    warm_up: float
    window: float

    @classmethod
    def of(cls, duration: float, warm_up: float | None, window: float | None) -> Windows:
        """The module's defaults where ``warm_up`` or ``window`` is ``None``.

        Raises:
            ValueError: The warm-up and two windows do not fit in the run.
        """
        found = cls(
            duration,
            max(WARM_UP_SHARE * duration, MIN_WARM_UP_S) if warm_up is None else warm_up,
            max(WINDOW_SHARE * duration, MIN_WINDOW_S) if window is None else window,
        )
        if found.warm_up < 0 or found.window <= 0 or found.first[1] > found.last[0]:
            raise ValueError(
                f"a warm-up of {found.warm_up:g} s and windows of {found.window:g} s do not fit "
                f"in {duration:g} s"
            )
        return found

    @property
    def first(self) -> tuple[float, float]:
        """The first window after the warm-up [s]."""
        return self.warm_up, self.warm_up + self.window

    @property
    def last(self) -> tuple[float, float]:
        """The last window of the run [s]."""
        return self.duration - self.window, self.duration


def within(at: float, window: tuple[float, float]) -> bool:
    """Whether ``at`` falls in ``window`` [s]."""
    return window[0] <= at < window[1]


def process_checks(subject: str, samples: Sequence[Sample], windows: Windows) -> list[Check]:
    """Memory growth and flat descriptors and threads of one process's samples."""
    first = [s for s in samples if within(s.at, windows.first)]
    last = [s for s in samples if within(s.at, windows.last)]
    if not first or not last:
        return [Check("samples", subject, f"{len(first)} / {len(last)}", "≥ 1 in each window",
                      False)]  # fmt: skip
    base = float(np.median([s.rss for s in first]))
    peak = max(s.rss for s in last)
    growth = peak / base - 1.0
    checks = [
        Check("RSS growth", subject,
              f"{base / 2**20:.1f} → {peak / 2**20:.1f} MiB ({growth * 100:+.1f} %)",
              f"< {RSS_GROWTH_LIMIT * 100:.0f} %", growth < RSS_GROWTH_LIMIT)
    ]  # fmt: skip
    for name, slack in (("fds", FD_SLACK), ("threads", THREAD_SLACK)):
        before = max(getattr(s, name) for s in first)
        after = max(getattr(s, name) for s in last)
        checks.append(
            Check(f"{name} flat", subject, f"max {before} → {after}", f"≤ {before} + {slack}",
                  after <= before + slack)
        )  # fmt: skip
    return checks


def percentile(calls: Sequence[Call], q: float) -> float:
    """The ``q``-th percentile of the calls' latencies [s] (nan without calls)."""
    return float(np.percentile([c.seconds for c in calls], q)) if calls else float("nan")


def p99(calls: Sequence[Call]) -> float:
    """The 99th percentile of the calls' latencies [s] (nan without calls)."""
    return percentile(calls, 99)


P99_MIN_CALLS: Final = 1000
"""Fewest calls per window whose p99 is compared (at least 10 above it); windows with fewer
(the short run's 10 s ones) compare their p95, which a few slow calls do not move."""


def latency_check(calls: Sequence[Call], windows: Windows) -> Check:
    """The last window's p99 latency against the first window's (p95 of small windows)."""
    first = [c for c in calls if within(c.at, windows.first)]
    last = [c for c in calls if within(c.at, windows.last)]
    q = 99 if min(len(first), len(last)) >= P99_MIN_CALLS else 95
    a, b = percentile(first, q), percentile(last, q)
    ratio = b / a if first and last else float("inf")
    return Check(
        f"p{q} latency", "every request",
        f"{a * 1e3:.1f} → {b * 1e3:.1f} ms ({ratio:.2f}×; {len(first)} / {len(last)} requests)",
        f"≤ {P99_RATIO_LIMIT:g}×", ratio <= P99_RATIO_LIMIT,
    )  # fmt: skip


def reply_checks(calls: Sequence[Call]) -> list[Check]:
    """No failed reply, and every kind of the mix ran."""
    failed = [c for c in calls if c.failure is not None]
    ran = {c.kind for c in calls}
    missing = [kind for kind, _ in MIX if kind not in ran]
    return [
        Check("replies as documented", "every request",
              f"{len(failed)} failed of {len(calls)}", "0 failed", not failed and bool(calls)),
        Check("coverage", "kinds of the mix", f"{len(ran)} of {len(MIX)} ran"
              + (f" (missing: {', '.join(missing)})" if missing else ""), "all", not missing),
    ]  # fmt: skip


def worker_checks(
    before: Sequence[HealthReply], after: Sequence[HealthReply], calls: Sequence[Call]
) -> list[Check]:
    """Same workers and PIDs at the end, and their counts of planned requests equal ours.

    ``after`` is read once no worker holds a request. Every attempt a client gave up and sent
    elsewhere (``retried``) may be counted by the worker that had it as well: with retries,
    the workers' counts may exceed the clients' by at most the retries (see the module).
    """
    pids = sorted(h.pid for h in before)
    now = sorted(h.pid for h in after)
    same = sorted((h.worker, h.pid) for h in before) == sorted((h.worker, h.pid) for h in after)
    answered = sum(h.answered for h in after) - sum(h.answered for h in before)
    rejected = sum(h.rejected for h in after) - sum(h.rejected for h in before)
    ours = (sum(c.answered for c in calls), sum(c.rejected for c in calls))
    retried = sum(c.retried for c in calls if c.answered or c.rejected)
    held = sum(h.pending for h in after)
    figure = f"answered {answered}, rejected {rejected}; clients {ours[0]}, {ours[1]}"
    if retried:
        figure += f" after {retried} retried attempt(s)"
        limit = "each ≥ the clients', the sum ≤ theirs + the retries"
        counted = (
            answered >= ours[0]
            and rejected >= ours[1]
            and answered + rejected <= ours[0] + ours[1] + retried
        )
    else:
        limit, counted = "equal", (answered, rejected) == ours
    if held:
        figure += f"; {held} still held"
    return [
        Check("same workers", "workers", f"pids {pids} → {now}", "unchanged", same),
        Check("requests counted", "workers", figure, limit, counted and not held),
    ]  # fmt: skip


def drained_health(probe: PlanClient, workers: int, timeout: float) -> list[HealthReply]:
    """The workers' health once none holds a request (or the last reading at ``timeout``).

    After the run, a worker may still plan an attempt its client gave up (a cancelled request
    ends at its next step): its counts are read once it ended.
    """
    deadline = time.monotonic() + timeout
    while True:
        health = probe.health()
        drained = len(health) == workers and not any(h.pending for h in health)
        if drained or time.monotonic() > deadline:
            return health
        time.sleep(0.1)


@dataclass(frozen=True)
class SoakOptions:
    """What a soak runs.

    Attributes:
        duration: How long the load runs [s].
        workers: Worker processes of the service.
        clients: Client threads, each with its own client and session.
        warm_up: Warm-up [s]; ``None``: :data:`WARM_UP_SHARE` of the run, at least
            :data:`MIN_WARM_UP_S`.
        window: Window [s]; ``None``: :data:`WINDOW_SHARE` of the run, at least
            :data:`MIN_WINDOW_S`.
        sample_period: How often the processes are read [s].
        seed: Seed of the clients' orders and picks.
        log: Where the service's output goes (``None``: nowhere).
    """

    duration: float = DURATION_S
    workers: int = 2
    clients: int = 4
    warm_up: float | None = None
    window: float | None = None
    sample_period: float = SAMPLE_PERIOD_S
    seed: int = 0
    log: Path | None = None

    @property
    def windows(self) -> Windows:
        """The run's warm-up and windows."""
        return Windows.of(self.duration, self.warm_up, self.window)


@dataclass(frozen=True)
class SoakResult:
    """A soak's figures and verdicts.

    Attributes:
        status: ``passed`` when every check passed.
        checks: Every verdict.
        samples: Each process's readings, by its name (``worker 0``, …, ``supervisor``).
        pids: Each process's PID, by its name.
        calls: Every request of the load.
        windows: The warm-up and windows the checks used.
    """

    status: Literal["passed", "failed"]
    checks: tuple[Check, ...]
    samples: Mapping[str, tuple[Sample, ...]]
    pids: Mapping[str, int]
    calls: tuple[Call, ...]
    windows: Windows

    @property
    def passed(self) -> bool:
        """Whether every check passed."""
        return self.status == "passed"


@dataclass
class Sampler:
    """Reads each process every ``period`` [s] in a thread of its own, until stopped."""

    pids: Mapping[str, int]
    start: float
    period: float
    samples: dict[str, list[Sample]] = field(default_factory=dict)
    gone: dict[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.samples = {name: [] for name in self.pids}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="soak-sampler", daemon=True)

    def begin(self) -> None:
        """Start reading."""
        self._thread.start()

    def end(self) -> None:
        """Stop reading."""
        self._stop.set()
        self._thread.join(10.0)

    def _run(self) -> None:
        tick = time.monotonic()
        while not self._stop.is_set():
            at = time.monotonic() - self.start
            for name, pid in self.pids.items():
                sample = read_process(pid, at)
                if sample is not None:
                    self.samples[name].append(sample)
                else:
                    self.gone.setdefault(name, at)
            tick += self.period
            self._stop.wait(max(tick - time.monotonic(), 0.0))


def stop_workers(pids: Sequence[int], timeout: float = 15.0) -> None:
    """Wait for the workers to exit after their supervisor; SIGKILL, by PID, any left."""
    deadline = time.monotonic() + timeout
    while any(is_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    for pid in pids:
        try:
            command = Path(f"/proc/{pid}/cmdline").read_bytes() if is_alive(pid) else b""
            if b"service.worker" in command:  # still the worker, not a new process
                os.kill(pid, signal.SIGKILL)
        except OSError:  # it exited meanwhile
            continue


def run_soak(
    options: SoakOptions, on_tick: Callable[[float, list[Call]], None] | None = None
) -> SoakResult:
    """Start the service, load it for ``options.duration``, stop it by PID, judge.

    The service and its workers are stopped by their PIDs also when the run ends otherwise
    (an error, Ctrl-C's ``KeyboardInterrupt``).

    Args:
        options: What to run.
        on_tick: Called about twice a second with the time since the load started [s] and
            the calls so far (a progress display).

    Raises:
        SystemExit: The service or its workers did not start.
    """
    windows = options.windows
    service = bench.Service(options.workers, log=options.log)
    worker_pids: list[int] = []
    try:
        with PlanClient(service.endpoint, timeout=REQUEST_TIMEOUT_S) as probe:
            workers = probe.workers(options.workers, timeout=START_TIMEOUT_S)
            before = probe.health()
            if len(workers) < options.workers or len(before) != options.workers:
                raise SystemExit(f"{options.workers} workers did not appear: {workers}")
            worker_pids = [h.pid for h in before]
            strangers = [p for p in worker_pids if parent_of(p) != service.process.pid]
            if strangers:
                raise SystemExit(f"health names pids that are not the service's: {strangers}")
            probe.put_world(SHARED_WORLD, bench.FILTER_CELL, timeout=30.0)
            shared = Shared(workers)
            calls, samples, gone = _load(options, service, before, shared, on_tick)
            after = drained_health(probe, options.workers, DRAIN_TIMEOUT_S)
    finally:
        service.stop()
        stop_workers(worker_pids)
    pids = {**{f"worker {k}": h.pid for k, h in enumerate(before)},
            "supervisor": service.process.pid}  # fmt: skip
    checks = [c for name in pids for c in process_checks(name, samples[name], windows)]
    checks += [Check("alive", name, f"gone at {at:.1f} s", "sampled to the end", False)
               for name, at in gone.items()]  # fmt: skip
    checks += [latency_check(calls, windows), *reply_checks(calls)]
    checks += worker_checks(before, after, calls)
    status: Literal["passed", "failed"] = "passed" if all(c.passed for c in checks) else "failed"
    return SoakResult(
        status, tuple(checks), {n: tuple(s) for n, s in samples.items()}, pids, tuple(calls),
        windows,
    )  # fmt: skip


def _load(
    options: SoakOptions,
    service: bench.Service,
    health: Sequence[HealthReply],
    shared: Shared,
    on_tick: Callable[[float, list[Call]], None] | None,
) -> tuple[list[Call], dict[str, list[Sample]], dict[str, float]]:
    """Run the clients and the sampler for the duration; the calls and samples."""
    clients = [
        PlanClient(service.endpoint, timeout=REQUEST_TIMEOUT_S) for _ in range(options.clients)
    ]
    stop = threading.Event()
    threads = []
    try:
        for client in clients:
            client.open()
            client.workers(options.workers, timeout=START_TIMEOUT_S)
        start = time.monotonic()
        pids = {**{f"worker {k}": h.pid for k, h in enumerate(health)},
                "supervisor": service.process.pid}  # fmt: skip
        sampler = Sampler(pids, start, options.sample_period)
        sampler.begin()
        for k, client in enumerate(clients):
            driver = Driver(k, client, shared, random.Random(options.seed * 1000 + k))
            thread = threading.Thread(
                target=drive, args=(driver, round_of(k, options.seed), start, stop),
                name=f"soak-client-{k}", daemon=True,
            )  # fmt: skip
            thread.start()
            threads.append(thread)
        while (elapsed := time.monotonic() - start) < options.duration:
            if on_tick is not None:
                on_tick(elapsed, shared.snapshot())
            time.sleep(min(0.5, max(options.duration - elapsed, 0.0)))
        stop.set()
        for thread in threads:
            thread.join(STOP_TIMEOUT_S)
        sampler.end()
    finally:
        stop.set()
        for client in clients:
            client.close()
    # Every call counts for the replies and the workers' counts, also one a client sent
    # just as the time was up; the windows leave those out.
    return shared.snapshot(), sampler.samples, sampler.gone


def summary(result: SoakResult) -> list[Table]:
    """The soak's tables: processes, requests by kind, checks."""
    w = result.windows
    processes = Table(
        title=f"processes (first window {w.first[0]:g}–{w.first[1]:g} s, last "
        f"{w.last[0]:g}–{w.last[1]:g} s; warm-up {w.warm_up:g} s)"
    )
    for column in ("process", "pid", "samples", "RSS first (median)", "RSS last (max)",
                   "fds first / last (max)", "threads first / last (max)"):  # fmt: skip
        processes.add_column(column, justify="right")
    for name, samples in result.samples.items():
        first = [s for s in samples if within(s.at, w.first)] or list(samples)
        last = [s for s in samples if within(s.at, w.last)] or list(samples)
        if not samples:
            processes.add_row(name, str(result.pids[name]), "0", "—", "—", "—", "—")
            continue
        processes.add_row(
            name, str(result.pids[name]), str(len(samples)),
            f"{np.median([s.rss for s in first]) / 2**20:.1f} MiB",
            f"{max(s.rss for s in last) / 2**20:.1f} MiB",
            f"{max(s.fds for s in first)} / {max(s.fds for s in last)}",
            f"{max(s.threads for s in first)} / {max(s.threads for s in last)}",
        )  # fmt: skip
    kinds = Table(title=f"requests ({len(result.calls)} in {w.duration:g} s)")
    for column in ("kind", "requests", "failed", "median", "p99", "outcomes"):
        kinds.add_column(column, justify="left" if column in ("kind", "outcomes") else "right")
    for kind, _ in MIX:
        calls = [c for c in result.calls if c.kind == kind]
        outcomes: dict[str, int] = {}
        for c in calls:
            outcomes[c.outcome] = outcomes.get(c.outcome, 0) + 1
        kinds.add_row(
            kind, str(len(calls)), str(sum(c.failure is not None for c in calls)),
            f"{np.median([c.seconds for c in calls]) * 1e3:.1f} ms" if calls else "—",
            f"{p99(calls) * 1e3:.1f} ms" if calls else "—",
            ", ".join(f"{o} {n}" for o, n in sorted(outcomes.items())),
        )  # fmt: skip
    checks = Table(title=f"checks: {result.status}")
    for column in ("check", "subject", "figure", "limit", "verdict"):
        checks.add_column(column)
    for check in result.checks:
        verdict = "ok" if check.passed else "FAILED"
        checks.add_row(check.name, check.subject, check.figure, check.limit, verdict)
    return [processes, kinds, checks]


def figures(result: SoakResult) -> dict[str, Any]:
    """The soak's figures as JSON-ready data: windows, checks, readings, requests by kind."""
    kinds: dict[str, dict[str, Any]] = {}
    for kind, _ in MIX:
        calls = [c for c in result.calls if c.kind == kind]
        kinds[kind] = {
            "requests": len(calls),
            "failed": sum(c.failure is not None for c in calls),
            "median_s": float(np.median([c.seconds for c in calls])) if calls else None,
            "p99_s": p99(calls) if calls else None,
        }
    windows = result.windows
    return {
        "status": result.status,
        "windows": {
            "duration_s": windows.duration,
            "warm_up_s": windows.warm_up,
            "window_s": windows.window,
        },
        "checks": [vars(c) for c in result.checks],
        "pids": dict(result.pids),
        "samples": {
            name: [[s.at, s.rss, s.fds, s.threads, s.pool_threads] for s in samples]
            for name, samples in result.samples.items()
        },
        "kinds": kinds,
        "failures": failures(result, most=100),
    }


def failures(result: SoakResult, most: int = 10) -> list[str]:
    """The first ``most`` failed requests, one line each."""
    return [f"{c.at:7.1f} s  {c.kind}: {c.failure}" for c in result.calls if c.failure is not None][
        :most
    ]


def parser() -> argparse.ArgumentParser:
    """The script's options."""
    found = argparse.ArgumentParser(
        prog="python benchmarks/soak.py", description=__doc__.splitlines()[0]
    )
    add = found.add_argument
    add(
        "--duration",
        type=float,
        default=DURATION_S,
        help=f"how long the load runs [s] (default: {DURATION_S:g})",
    )
    add("--workers", type=int, default=2, help="worker processes of the service (default: 2)")
    add(
        "--clients",
        type=int,
        default=4,
        help="client threads, each with its own zenoh session (default: 4)",
    )
    add(
        "--warm-up",
        type=float,
        default=None,
        help=f"warm-up, left out of the checks [s] (default: {WARM_UP_SHARE:.0%} of the run, "
        f"at least {MIN_WARM_UP_S:g} s)",
    )
    add(
        "--window",
        type=float,
        default=None,
        help=f"the first and last windows [s] (default: {WINDOW_SHARE:.0%} of the run, at "
        f"least {MIN_WINDOW_S:g} s)",
    )
    add(
        "--sample-period",
        type=float,
        default=SAMPLE_PERIOD_S,
        help=f"how often each process is read from /proc [s] (default: {SAMPLE_PERIOD_S:g})",
    )
    add("--seed", type=int, default=0, help="seed of the clients' orders and picks (default: 0)")
    add(
        "--log",
        type=Path,
        default=None,
        help="file for the service's output (default: none, discarded)",
    )
    add(
        "--out",
        type=Path,
        default=None,
        help="also write the figures and every reading as JSON here (default: none)",
    )
    add(
        "--no-progress",
        action="store_true",
        help="no progress bar on standard error (default: shown)",
    )
    return found  # fmt: skip


def _interrupt(signum: int, _frame: object) -> None:
    """SIGTERM ends the soak as Ctrl-C does (the service is stopped first).

    Raises:
        KeyboardInterrupt: Always.
    """
    raise KeyboardInterrupt(f"signal {signum}")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the soak, print its tables; 0 when every check passed, 1 if not, 130 on Ctrl-C.

    SIGTERM is taken as Ctrl-C: the service and its workers are stopped by their PIDs.
    """
    args = parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _interrupt)
    options = SoakOptions(
        args.duration, args.workers, args.clients, args.warm_up, args.window,
        args.sample_period, args.seed, args.log,
    )  # fmt: skip
    try:
        options.windows  # noqa: B018 (checks that the windows fit)
    except ValueError as exc:
        print(f"soak: {exc}", file=sys.stderr)
        return 2
    progress = Progress(
        TextColumn("soak"), BarColumn(), TimeElapsedColumn(), TextColumn("{task.description}"),
        console=Console(stderr=True), disable=args.no_progress,
    )  # fmt: skip
    task = progress.add_task("starting the service", total=options.duration)

    def tick(elapsed: float, calls: list[Call]) -> None:
        failed = sum(c.failure is not None for c in calls)
        progress.update(
            task, completed=elapsed, description=f"{len(calls)} requests, {failed} failed"
        )

    try:
        with progress:
            result = run_soak(options, tick)
    except KeyboardInterrupt:
        print("soak: interrupted; the service was stopped", file=sys.stderr)
        return 130
    console = Console()
    if not console.is_terminal:
        console.width = max(console.width, 150)
    for table in summary(result):
        console.print(table)
    for line in failures(result):
        console.print(line, markup=False)
    if args.out is not None:
        args.out.write_text(json.dumps(figures(result), indent=1))
    return 0 if result.passed else 1


if __name__ == "__main__":
    sys.exit(main())
