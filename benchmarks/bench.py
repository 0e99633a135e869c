"""armplan against a plain reference, in one run: per-step costs, sweeps and the service.

Run ``python benchmarks/bench.py`` (a few minutes; ``--quick`` checks answers and times a
little; ``--skip-service`` leaves the zenoh part out). Every timing is a median over repeats,
with its spread (min–max), and every comparison is a ratio measured in the same run. Before
any timing the project's answers are checked against the reference's: same final points to
1e-9 (a path the reference itself cannot reproduce from a start moved by 1e-12 is reported as
ill-conditioned instead).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import statistics
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
import zenoh

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import reference as ref

import robots
from clients import PlanClient
from planners import (
    ClfCbfParams,
    ClfCbfPlanner,
    DescentParams,
    GradientPlanner,
    PotentialParams,
    Problem,
    Shape,
    load_world,
)
from planners.classic import ARM_GRADIENT, POINT_CLFCBF, POINT_GRADIENT
from planners.clfcbf import ClfCbfController
from planners.descent import descend
from planners.sweep import SweepGrid, plan_cell, sweep
from service.filter_protocol import StreamCommand
from service.keys import Endpoint
from service.planning import PlanExecutor, parse_request
from service.ports import free_port, tcp_endpoint

WORLD = load_world("sphereworld")
SPHERES = [
    {"center": s.center[:2], "radius": s.radius, "influence": s.influence} for s in WORLD.spheres
]


@dataclass(frozen=True)
class Timing:
    """Median and spread of repeated measurements [s]."""

    median: float
    low: float
    high: float

    @classmethod
    def of(cls, samples: list[float]) -> Timing:
        """The timing of ``samples`` [s]."""
        return cls(statistics.median(samples), min(samples), max(samples))

    def us(self, per: float = 1.0) -> str:
        """``median [min–max] µs``, divided by ``per``."""
        f = 1e6 / per
        return f"{self.median * f:8.2f} µs [{self.low * f:.2f}–{self.high * f:.2f}]"


def _gradient_plan(problem: Problem, desc: DescentParams) -> object:
    """A gradient plan of ``problem``, planner built and run (one timed repeat)."""
    return GradientPlanner(desc).plan(problem)


def repeat(fn: Callable[[], object], n: int) -> Timing:
    """Time ``fn`` ``n`` times."""
    out = []
    for _ in range(n):
        t = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t)
    return Timing.of(out)


def check(name: str, ours: np.ndarray, theirs: np.ndarray, redo: Callable[[float], Any]) -> str:
    """``ok``, ``ill-conditioned`` or raise: same number of points and final point to 1e-9."""
    if len(ours) == len(theirs) and np.abs(ours[-1] - theirs[-1]).max() <= 1e-9:
        return "ok"
    moved = redo(1e-12)
    if len(moved) != len(theirs) or np.abs(moved[-1] - theirs[-1]).max() > 1e-9:
        return "ill-conditioned (the reference moves too)"
    raise SystemExit(f"{name}: armplan and the reference disagree")


def gradient_part(repeats: int) -> list[str]:
    """Gradient planner per step, point robot and two-link arm."""
    lines = []
    cases = [
        ("point", robots.load("point"), WORLD.starts[:, :2], POINT_GRADIENT, False),
        ("two_link", robots.load("two_link"), WORLD.theta_starts, ARM_GRADIENT, True),
    ]
    for name, robot, starts, (pot, desc), arm in cases:
        notes = []
        goals = range(len(WORLD.goals)) if not arm else [1]
        for s, start in enumerate(starts):
            for g in goals:
                goal = WORLD.goals[g, :2]

                def run_ref(
                    shift: float,
                    start: Any = start,
                    goal: Any = goal,
                    pot: PotentialParams = pot,
                    desc: DescentParams = desc,
                    arm: bool = arm,
                ) -> np.ndarray:
                    return ref.gradient_plan(
                        start + shift, SPHERES, goal, pot.repulsive_weight,
                        pot.shape.power, desc.epsilon, desc.nb_steps, desc.tolerance, arm,
                    )  # fmt: skip

                ours = GradientPlanner(desc).plan(Problem.create(robot, WORLD, start, goal, pot))
                verdict = check(f"{name} {s} {g}", ours.path, run_ref(0.0), run_ref)
                if verdict != "ok":
                    notes.append(f"start {s} goal {g}: {verdict}")
        start, goal = starts[1], WORLD.goals[1, :2]
        problem = Problem.create(robot, WORLD, start, goal, pot)
        steps = GradientPlanner(desc).plan(problem).steps
        t_ours = repeat(partial(_gradient_plan, problem, desc), repeats)
        t_ref = repeat(
            partial(
                ref.gradient_plan, start, SPHERES, goal, pot.repulsive_weight, pot.shape.power,
                desc.epsilon, desc.nb_steps, desc.tolerance, arm,
            ),
            repeats,
        )  # fmt: skip
        lines.append(
            f"gradient {name:8s} per step: armplan {t_ours.us(steps)}  reference "
            f"{t_ref.us(steps)}  reference/armplan {t_ref.median / t_ours.median:5.2f}×"
            f"  answers: {'ok' if not notes else '; '.join(notes)}"
        )
    return lines


def clfcbf_part(repeats: int) -> list[str]:
    """CLF-CBF per step against a fresh OSQP problem per step."""
    robot = robots.load("point")
    pot, desc = POINT_CLFCBF
    for start in WORLD.starts[:, :2]:
        for goal in WORLD.goals[:, :2]:
            ours = ClfCbfPlanner(desc).plan(Problem.create(robot, WORLD, start, goal, pot))

            def run_ref(shift: float, start: Any = start, goal: Any = goal) -> np.ndarray:
                return ref.clfcbf_plan(
                    start + shift, SPHERES, goal, pot.repulsive_weight, desc.epsilon,
                    desc.nb_steps, desc.tolerance,
                )  # fmt: skip

            check("clfcbf", ours.path, run_ref(0.0), run_ref)
    problem = Problem.create(robot, WORLD, WORLD.starts[0, :2], WORLD.goals[1, :2], pot)
    steps = ClfCbfPlanner(desc).plan(problem).steps
    t_ours = repeat(lambda: ClfCbfPlanner(desc).plan(problem), repeats)
    t_ref = repeat(
        lambda: ref.clfcbf_plan(
            WORLD.starts[0, :2], SPHERES, WORLD.goals[1, :2], 1.0, desc.epsilon,
            desc.nb_steps, desc.tolerance,
        ),
        repeats,
    )  # fmt: skip
    return [
        f"clfcbf   point    per step: armplan {t_ours.us(steps)}  reference "
        f"{t_ref.us(steps)}  reference/armplan {t_ref.median / t_ours.median:5.2f}×  "
        f"{steps}-step plan {t_ours.median * 1e3:.3f} ms  answers: ok"
    ]


def sweep_part(repeats: int) -> list[str]:
    """The classic grid (5 starts × 2 goals × 20 cells) batched against one at a time."""
    robot = robots.load("point")
    grid = SweepGrid((0.1, 1.0, 10.0, 50.0, 100.0), (0.005, 0.01, 0.02, 0.05), (Shape.QUADRATIC,))
    result = sweep(robot, WORLD, grid)
    alone = [plan_cell(robot, WORLD, grid, c) for c in result.cells]
    for a, b in zip(result.cells, alone, strict=True):
        if (a.status, a.steps) != (b.status, b.steps) or max(
            abs(x - y) for x, y in zip(a.final, b.final, strict=True)
        ) > 1e-9:
            raise SystemExit(f"sweep cell {a} differs from its plan {b}")
    t_batch = repeat(lambda: sweep(robot, WORLD, grid), repeats)
    t_one = repeat(lambda: [plan_cell(robot, WORLD, grid, c) for c in result.cells], 1)
    return [
        f"sweep    point    {len(result.cells)} cells ({grid.n_parameter_cells} parameter "
        f"cells × 10), {grid.nb_steps} steps: batched {t_batch.median * 1e3:.1f} ms "
        f"[{t_batch.low * 1e3:.1f}–{t_batch.high * 1e3:.1f}], one at a time "
        f"{t_one.median * 1e3:.0f} ms, ratio {t_one.median / t_batch.median:5.1f}×  "
        "answers: ok"
    ]


REQUEST = {"robot": "point", "planner": "potential", "start": [-7.5, 1.5], "goal": [8.25, 0.0]}
SMALL = {**REQUEST, "nb_steps": 2}
"""The small plan of the round trips: two points, the start and one step."""
PANDA = robots.load("panda")
HEAVY = {
    "robot": "panda",
    "planner": "clfcbf",
    "start": [-0.9, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8],
    "goal": PANDA.tool_position([0.9, 0.2, 0.0, -1.8, 0.0, 2.0, 0.8]).tolist(),
    "world": {
        "spheres": [],
        "obstacles": [
            {"type": "sphere", "radius": 0.08, "position": [0.35, 0.0, 0.6], "influence": 0.1}
        ],
    },
}
"""The Panda's whole-body CLF-CBF plan around a ball (400 steps, ~0.1 s of planning, a ~100 kB
reply): planning outweighs the round trip, so throughput measures the workers."""


def plain_body_rows(scene: robots.BodyScene, state: robots.KinematicState) -> robots.BodyDistances:
    """A plain reading of a scene's rows: Pinocchio and coal from Python, one pair at a time.

    This is how armplan read them before ``robots/_scene.cpp``: placements and distances
    through ``pin``'s Python API, each result read by its accessors into arrays allocated
    once per call, the joint Jacobians from :meth:`robots.Robot.joint_jacobians`, and the
    gradient ``−nᵀ v₁(p₁) + nᵀ v₂(p₂)`` by numpy, ``v(p) = J_v − [p − o]× J_ω`` of each
    body's joint (the second one the universe for an obstacle; filled obstacles and self pairs
    only: the benchmark's world has no enclosure).
    """
    robot = scene.robot
    n = scene.n_pairs
    dist = np.empty(n)
    p1 = np.empty((n, 3))
    p2 = np.empty((n, 3))
    normal = np.empty((n, 3))
    pin.updateGeometryPlacements(robot.model, robot.data, scene.geometry_model, scene.geometry_data)
    pin.computeDistances(scene.geometry_model, scene.geometry_data)
    for k, res in enumerate(scene.geometry_data.distanceResults):
        dist[k] = res.min_distance
        p1[k] = res.getNearestPoint1()
        p2[k] = res.getNearestPoint2()
        normal[k] = res.normal
    origins, jacs = robot.joint_jacobians(state)  # jacs[0], the universe, is zero
    first, second = scene.rows.row_joint, scene.rows.row_joint2
    gradient = -np.einsum("ni,nij->nj", normal, jacs[first, :3]) + np.einsum(
        "ni,nij->nj", np.cross(normal, p1 - origins[first]), jacs[first, 3:]
    )
    gradient += np.einsum("ni,nij->nj", normal, jacs[second, :3]) - np.einsum(
        "ni,nij->nj", np.cross(normal, p2 - origins[second]), jacs[second, 3:]
    )
    return robots.BodyDistances(dist, gradient, p1, p2, normal)


class PythonClfCbf(ClfCbfController):
    """The CLF-CBF controller with every step in the Python loop (the compiled rows kept)."""

    def compiled_loop(self, problem: Problem, params: DescentParams) -> None:
        """None: the Python loop takes every step."""
        return None


def body_part(repeats: int) -> list[str]:
    """Whole-body rows of the Panda (compiled against :func:`plain_body_rows`) and its plan.

    The rows are checked equal first (both read the same coal results, to 1e-12). The plan
    (whole body, joint limits) is timed in the compiled loop and in the Python loop, after
    checking both give the same path (1e-9).
    """
    executor = PlanExecutor("bench")
    problem = executor.problem(parse_request(json.dumps(HEAVY).encode()))
    scene = problem.protection.scene  # type: ignore[attr-defined]
    robot = problem.robot
    state = robot.kinematics(problem.start)
    plain = plain_body_rows(scene, state)
    ours = scene.distances(state)
    # The obstacle rows (closed forms against the Panda's spheres and capsules) agree to
    # 1e-12; the self pairs (GJK between capsules, warm-started from the previous call) to
    # GJK's tolerance in distance and its noise in the witness points.
    rows = scene.self_rows
    for name in ("distance", "gradient", "body_point", "obstacle_point", "normal"):
        gap = np.abs(getattr(ours, name) - getattr(plain, name))
        self_bound = 1e-8 if name == "distance" else 1e-3
        if np.delete(gap, np.arange(scene.n_pairs)[rows], axis=0).max() > 1e-12 or (
            gap[rows].size and gap[rows].max() > self_bound
        ):
            raise SystemExit(f"whole-body rows: {name} differs from the plain reading")
    t_ours = repeat(lambda: scene.distances(state), repeats * 100)
    t_plain = repeat(lambda: plain_body_rows(scene, state), repeats * 100)
    descent = parse_request(json.dumps(HEAVY).encode()).descent_params(
        ClfCbfPlanner.default_descent(robot)
    )
    qp = ClfCbfParams()
    m = qp.slack_weight(1.0, robot.spatial)
    limits = (robot.lower_limits, robot.upper_limits)
    compiled = descend(problem, ClfCbfController(qp, m, limits), descent)
    python = descend(problem, PythonClfCbf(qp, m, limits), descent)
    if python.steps != compiled.steps or np.abs(python.path - compiled.path).max() > 1e-9:
        raise SystemExit("the Panda plan differs between the compiled and the Python loop")
    runs = max(repeats // 3, 2)
    t_plan = repeat(lambda: descend(problem, ClfCbfController(qp, m, limits), descent), runs)
    t_python = repeat(lambda: descend(problem, PythonClfCbf(qp, m, limits), descent), runs)
    steps = compiled.steps
    per_step = t_plan.median / steps * 1e6
    return [
        f"body     panda    {scene.n_pairs} rows: compiled {t_ours.us()}  plain "
        f"{t_plain.us()}  plain/compiled {t_plain.median / t_ours.median:5.1f}×  answers: ok",
        f"body     panda    whole-body CLF-CBF plan with joint limits ({steps} steps, "
        f"{ClfCbfController(qp, m, limits).layout(robot.nv, scene.n_pairs).n_rows} QP rows): "
        f"compiled loop {t_plan.median * 1e3:.1f} ms ({per_step:.0f} µs/step, target ≤ 30), "
        f"Python loop {t_python.median * 1e3:.1f} ms ({t_python.median / steps * 1e6:.0f} "
        f"µs/step): {t_python.median / t_plan.median:.2f}×  answers: ok",
    ]


class Service:
    """``armplan serve --workers N`` on a free loopback port, stopped by its PID.

    Args:
        workers: Worker processes.
        log: A file for the service's output (warnings and errors); none: discarded.
    """

    def __init__(self, workers: int, log: Path | None = None) -> None:
        self.port = free_port()
        self.endpoint = tcp_endpoint(self.port)
        with open(log or os.devnull, "wb") as out:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "armplan.cli.main", "serve", "--workers", str(workers),
                 "--listen", self.endpoint, "--log-level", "WARNING"],
                stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
            )  # fmt: skip
        self.workers = workers
        deadline = time.monotonic() + 60.0
        try:
            while time.monotonic() < deadline and self.process.poll() is None:
                with socket.socket() as sock:
                    if sock.connect_ex(("127.0.0.1", self.port)) == 0:
                        return
                time.sleep(0.05)
        except BaseException:  # Ctrl-C while it starts: it is stopped all the same
            self.stop()
            raise
        self.stop()
        raise SystemExit(f"armplan serve did not listen on {self.endpoint}")

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after 10 s."""
        self.process.terminate()
        try:
            self.process.wait(10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait(10)


def raw_session(endpoint: str) -> zenoh.Session:
    """A plain zenoh client session to ``endpoint``."""
    config = zenoh.Config()
    config.insert_json5("mode", '"client"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)


def quantiles(samples: list[float]) -> str:
    """Median and p99 [ms]."""
    arr = np.array(samples) * 1e3
    return f"median {np.median(arr):.3f} ms p99 {np.percentile(arr, 99):.3f} ms"


def service_part(n: int) -> list[str]:
    """Round trip against a raw zenoh echo, throughput with 1 and 2 workers, first request.

    The round trips alternate a small plan through :class:`PlanClient` and a raw zenoh get of
    the answering worker's ``echo`` key with the plan's request bytes as payload, from the same
    process to the same worker; both stop at the first reply. ``10 n`` of each are timed,
    back-to-back and paced. Throughput runs a 1-worker and a 2-worker service side by side
    and alternates bursts between them (9 each), so that both see the same machine.
    """
    lines = []
    payload = json.dumps(SMALL).encode()
    services: list[Service] = []
    try:
        began = time.perf_counter()
        services.append(Service(1))
        with PlanClient(services[0].endpoint, timeout=30.0) as client:
            client.workers(1, timeout=60.0)
            ready = time.perf_counter() - began
            link = _warm_link(client)
            t = time.perf_counter()
            client.plan(REQUEST)
            first = time.perf_counter() - t
            warm = [repeat(lambda: client.plan(REQUEST), 1).median for _ in range(n)]
            lines.append(
                f"service  first request {first * 1e3:.1f} ms after start-up "
                f"({ready:.1f} s to ready; the client's own new link first carried "
                f"one 64 KiB echo in {link * 1e3:.1f} ms) against warm median "
                f"{statistics.median(warm) * 1e3:.1f} ms: "
                f"{first / statistics.median(warm):.2f}×"
            )
            lines += _round_trips(client, services[0].endpoint, payload, 10 * n)
        services.append(Service(2))
        lines.append(_throughputs(services, per_client=max(n // 20, 2)))
    finally:
        for service in services:
            service.stop()
    return lines


def _throughputs(services: list[Service], per_client: int, rounds: int = 9) -> str:
    """Plans/s of each service under 4 concurrent clients, in alternating bursts.

    The ratio is the median of each round's ratio (a 2-worker burst over the 1-worker burst
    just before it), so that slow spells of the machine fall on both sides of a ratio.
    """
    clients = [PlanClient(s.endpoint, timeout=60.0) for s in services]
    rates: list[list[float]] = [[] for _ in services]
    try:
        for client, service in zip(clients, services, strict=True):
            client.open()
            client.workers(service.workers, timeout=60.0)
            _throughput(client, clients=2 * service.workers, per_client=1)  # every worker warm
        for _ in range(rounds):
            for client, found in zip(clients, rates, strict=True):
                found.append(_throughput(client, clients=4, per_client=per_client))
    finally:
        for client in clients:
            client.close()
    one, two = (Timing.of(r) for r in rates)
    ratio = Timing.of([b / a for a, b in zip(*rates, strict=True)])
    return (
        f"service  throughput (4 concurrent clients, Panda whole-body CLF-CBF plans, {rounds} "
        f"alternating bursts of {4 * per_client}): 1 worker {one.median:.1f} plans/s "
        f"[{one.low:.1f}–{one.high:.1f}], 2 workers {two.median:.1f} plans/s "
        f"[{two.low:.1f}–{two.high:.1f}]: ratio median {ratio.median:.2f}× "
        f"[{ratio.low:.2f}–{ratio.high:.2f}]"
    )


def _warm_link(client: PlanClient) -> float:
    """One 64 KiB echo through the client's session: its time [s].

    A new zenoh link carries its first large message slowly (~10 ms here); the first request
    after start-up is then timed on a link as warm as the later ones, so that it measures
    the service's start-up, not the client's connection.
    """
    key = client.keys.worker(client.workers()[0], Endpoint.ECHO)
    t = time.perf_counter()
    if not any(r.ok is not None for r in client.session.get(key, payload=bytes(65536))):
        raise SystemExit(f"{key} did not answer")
    return time.perf_counter() - t


def _round_trips(client: PlanClient, endpoint: str, payload: bytes, rounds: int) -> list[str]:
    """Small plans against raw gets of the same worker's echo key, back-to-back and paced.

    Args:
        client: A client of a one-worker service.
        endpoint: The service's endpoint (for the raw session).
        payload: The small plan's request, also the echo's payload.
        rounds: How many of each are timed per pace.
    """
    worker = client.workers()[0]
    key = client.keys.worker(worker, Endpoint.ECHO)
    raw = raw_session(endpoint)
    try:
        echoed = raw.get(key, payload=payload, timeout=10.0).recv()
        if echoed.ok is None or echoed.ok.payload.to_bytes() != payload:
            raise SystemExit(f"{key} did not echo the request")
        reply = client.plan(SMALL).model_dump_json().encode()
        lines = []
        for pace in (0.0, 0.02):
            plans, gets = [], []
            for _ in range(rounds):
                t = time.perf_counter()
                client.plan(SMALL)
                plans.append(time.perf_counter() - t)
                time.sleep(pace)
                t = time.perf_counter()
                raw.get(key, payload=payload, timeout=10.0).recv()
                gets.append(time.perf_counter() - t)
                time.sleep(pace)
            median = statistics.median(plans) / statistics.median(gets)
            p99 = float(np.percentile(plans, 99) / np.percentile(gets, 99))
            lines.append(
                f"service  {'paced 20 ms' if pace else 'back-to-back'} ({rounds} each): plan "
                f"({len(payload)} B request, {len(reply)} B reply) {quantiles(plans)}; raw zenoh "
                f"get of {key.rsplit('/', 1)[-1]} ({len(payload)} B payload and reply) "
                f"{quantiles(gets)}; ratio median {median:.2f}× p99 {p99:.2f}×"
            )
        return lines
    finally:
        raw.close()  # type: ignore[no-untyped-call]


def _throughput(client: PlanClient, clients: int, per_client: int) -> float:
    """Plans per second with ``clients`` threads each sending ``per_client`` requests."""

    def work() -> None:
        for _ in range(per_client):
            client.plan(HEAVY)

    threads = [threading.Thread(target=work) for _ in range(clients)]
    t = time.perf_counter()
    for th in threads:
        th.start()
    for th in threads:
        th.join(300)
    return clients * per_client / (time.perf_counter() - t)


FILTER_CELL = {
    "spheres": [],
    "obstacles": [
        {"type": "sphere", "radius": 0.08, "position": [0.5, 0.03, 0.47], "influence": 0.1}
    ],
}
"""A ball just ahead of the Panda's tool at ``FILTER_START``."""
FILTER_START = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]
FILTERS: dict[str, dict[str, Any]] = {
    "two_link": {"robot": "two_link", "q": [0.3, 0.5], "qdot_ref": [1.0, 1.0]},
    "panda": {
        "robot": "panda", "world": FILTER_CELL, "q": FILTER_START,
        "tool_velocity": [0.3, 0.0, 0.0],
    },
    "panda_shared": {
        "robot": "panda", "world": "bench", "q": FILTER_START, "tool_velocity": [0.3, 0.0, 0.0],
    },
}  # fmt: skip
"""Filter queries: the two-link arm's tool in the classic world (the reference kept), and the
Panda's whole body with its self pairs against the ball (the reference modified), the ball
inline or in the shared world ``bench``."""
STREAM_RATES = {"two_link": 1000.0, "panda": 500.0}
"""The rate each robot's stream is driven at [Hz]."""
STREAM_VALIDITY_PERIODS = 5
"""How long a benchmark stream's commands are valid, in periods of its rate."""
STREAM_WATCHDOG_S = 0.1
"""A benchmark stream's watchdog [s]: the client's own pauses stay far below it."""


def filter_part(n: int, stream_s: float) -> list[str]:
    """Filter queries and echoes, streams at their rates, a quiet stream's stop, a worker's loss.

    The filter queries alternate with raw echoes of the same payload; the last rows time a
    quiet stream's stop by its watchdog and how soon a stream sees its killed worker lost.

    Args:
        n: ``10 n`` alternating filter queries and echoes per robot.
        stream_s: How long each stream is driven [s].
    """
    service = Service(1)
    try:
        with PlanClient(service.endpoint, timeout=30.0) as client:
            client.workers(1, timeout=60.0)
            _warm_link(client)
            client.put_world("bench", FILTER_CELL)
            raw = raw_session(service.endpoint)
            try:
                lines = [_filter_round_trips(client, raw, name, 10 * n) for name in FILTERS]
            finally:
                raw.close()  # type: ignore[no-untyped-call]
            lines += [_stream_rate(client, name, stream_s) for name in STREAM_RATES]
            lines.append(_world_update(client, max(n // 2, 5)))
            lines.append(_watchdog_stop(client, max(n // 5, 5)))
            lines.append(_worker_loss(client, max(n // 20, 3)))
    finally:
        service.stop()
    return lines


def _filter_round_trips(client: PlanClient, raw: zenoh.Session, name: str, rounds: int) -> str:
    """Filter queries of ``FILTERS[name]`` against raw gets of the worker's echo key."""
    payload = json.dumps(FILTERS[name]).encode()
    key = client.keys.worker(client.workers()[0], Endpoint.ECHO)
    answer = client.filter(payload)
    filters, gets, inside = [], [], []
    for _ in range(rounds):
        t = time.perf_counter()
        inside.append(client.filter(payload).filter_time_s)
        filters.append(time.perf_counter() - t)
        t = time.perf_counter()
        raw.get(key, payload=payload, timeout=10.0).recv()
        gets.append(time.perf_counter() - t)
    median = statistics.median(filters) / statistics.median(gets)
    p99 = float(np.percentile(filters, 99)) * 1e3
    return (
        f"filter   {name:12} query ({len(payload)} B, {answer.status}, median "
        f"{statistics.median(inside) * 1e6:.0f} µs in the worker) {quantiles(filters)}; raw "
        f"echo {quantiles(gets)}; ratio median {median:.2f}× (target ≤ 1.3), p99 {p99:.2f} ms "
        "(target ≤ 2)"
    )


def _stream_rate(client: PlanClient, name: str, seconds: float) -> str:
    """Drive a stream of ``name`` at its rate, open loop, and count the late commands.

    States go out on a fixed clock, whatever the commands do; the stream's commands are valid
    :data:`STREAM_VALIDITY_PERIODS` periods after their state, so a command is late when it
    arrives after its ``valid_until`` (the client's watchdog would have given zero velocity
    instead). The row also gives the share of commands not back within one period.
    """
    rate = STREAM_RATES[name]
    period = 1.0 / rate
    query = {k: v for k, v in FILTERS[name].items() if k not in ("q", "qdot_ref", "tool_velocity")}
    reference = {k: v for k, v in FILTERS[name].items() if k in ("qdot_ref", "tool_velocity")}
    count = int(seconds * rate)
    arrivals: dict[int, tuple[float, float | None]] = {}

    def arrived(command: StreamCommand, at: float) -> None:
        if command.seq is not None and command.status in ("ok", "modified"):
            arrivals[command.seq] = (at, command.valid_until)

    validity = STREAM_VALIDITY_PERIODS * period
    opening = {**query, "watchdog_s": STREAM_WATCHDOG_S, "validity_s": validity}
    sent: dict[int, float] = {}
    with client.open_stream(opening, on_command=arrived) as stream:
        q = FILTERS[name]["q"]
        for _ in range(50):  # warm
            stream.step(q, **reference, timeout=1.0)
        arrivals.clear()
        tick = time.monotonic()
        for _ in range(count):
            tick += period
            time.sleep(max(tick - time.monotonic(), 0.0))
            at = time.monotonic()
            sent[stream.send(q, **reference)] = at
        time.sleep(0.1)
    late = sum(
        1 for seq in sent if seq not in arrivals or arrivals[seq][0] > (arrivals[seq][1] or 0.0)
    )
    latencies = [arrivals[seq][0] - at for seq, at in sent.items() if seq in arrivals]
    slow = sum(1 for d in latencies if d > period) + count - len(latencies)
    span = max(sent.values()) - min(sent.values())
    return (
        f"stream   {name:8} {rate:.0f} Hz for {seconds:g} s ({count} states sent in "
        f"{span:.2f} s, commands valid {validity * 1e3:.0f} ms): {late} late "
        f"({late / count * 100:.2f} %, target < 1 %), {slow} not back within one period "
        f"({slow / count * 100:.1f} %); "
        f"state to command {quantiles(latencies)}"
    )


def _world_update(client: PlanClient, rounds: int) -> str:
    """Time a shared world's update until every worker holds it."""
    times = []
    for k in range(rounds):
        world = json.loads(json.dumps(FILTER_CELL))
        world["obstacles"][0]["position"][1] = 0.03 + 0.001 * k
        t = time.perf_counter()
        client.put_world("bench", world)
        times.append(time.perf_counter() - t)
    return (
        f"worlds   shared world update until every worker holds it ({rounds}): {quantiles(times)}"
    )


def _watchdog_stop(client: PlanClient, rounds: int) -> str:
    """Time a quiet stream's stop: from its last state to its ``stopped`` command's arrival.

    Each round opens a Panda stream with the watchdog :data:`STREAM_WATCHDOG_S`, sends ten
    states and then none; the figure is how long after the watchdog the last command came.
    """
    late = []
    for _ in range(rounds):
        stopped: list[float] = []

        def arrived(command: StreamCommand, at: float, into: list[float] = stopped) -> None:
            if command.status == "stopped":
                into.append(at)

        opening = {"robot": "panda", "world": FILTER_CELL, "watchdog_s": STREAM_WATCHDOG_S}
        with client.open_stream(opening, on_command=arrived) as stream:
            sent = time.monotonic()
            for _ in range(10):
                sent = time.monotonic()
                stream.step(FILTER_START, qdot_ref=[0.0] * 7, timeout=1.0)
            deadline = sent + 10 * STREAM_WATCHDOG_S + 5.0
            while not stopped and time.monotonic() < deadline:
                time.sleep(0.001)
        if not stopped:
            raise SystemExit("a quiet stream was not stopped by its watchdog")
        late.append(stopped[0] - sent - STREAM_WATCHDOG_S)
    return (
        f"stream   watchdog {STREAM_WATCHDOG_S * 1e3:.0f} ms: a quiet stream's stop arrives "
        f"after its watchdog plus {quantiles(late)} ({rounds} streams; target ≤ 20 ms)"
    )


def _worker_loss(client: PlanClient, rounds: int) -> str:
    """Time how soon a stream reports its killed worker lost (SIGKILL to ``lost_at``).

    Each round opens a stream on the service's one worker, kills that worker by its PID and
    waits for the supervisor's replacement before the next round.
    """
    lost = []
    for _ in range(rounds):
        opening = {"robot": "panda", "world": FILTER_CELL, "watchdog_s": 10.0}
        with client.open_stream(opening) as stream:
            stream.step(FILTER_START, qdot_ref=[0.0] * 7, timeout=5.0)
            pid = next(h.pid for h in client.health() if h.worker == stream.worker)
            killed = time.monotonic()
            os.kill(pid, signal.SIGKILL)
            while stream.lost_at is None and time.monotonic() < killed + 10.0:
                time.sleep(0.0005)
            if stream.lost_at is None:
                raise SystemExit(f"the killed worker {stream.worker} was never reported lost")
            lost.append(stream.lost_at - killed)
        deadline = time.monotonic() + 120.0
        while stream.worker in client.workers() or not client.workers():
            if time.monotonic() > deadline:
                raise SystemExit("the supervisor did not replace the killed worker")
            time.sleep(0.1)
        client.workers(1, timeout=120.0)
    return (
        f"stream   killed worker: reported lost {quantiles(lost)} after its SIGKILL "
        f"({rounds} kills; target ≤ 100 ms)"
    )


def main() -> int:
    """Print the table."""
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--quick", action="store_true", help="check answers, time a little")
    parser.add_argument("--skip-service", action="store_true", help="leave the zenoh part out")
    args = parser.parse_args()
    repeats = 3 if args.quick else 15
    lines = gradient_part(repeats) + clfcbf_part(repeats * 4) + sweep_part(max(repeats // 3, 1))
    lines += body_part(repeats)
    if not args.skip_service:
        lines += service_part(20 if args.quick else 100)
        lines += filter_part(20 if args.quick else 100, 2.0 if args.quick else 10.0)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
