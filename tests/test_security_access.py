"""The secured deployment: a router with user/password authentication and access control.

A router process runs the ``deploy/router.json5`` template rendered for a free loopback port and
a dictionary file of fresh passwords; the worker runs ``armplan serve --mode client`` with the
rendered ``deploy/worker.json5``; clients use the rendered ``deploy/client.json5``. Besides
the worker and client users, the dictionary knows a ``visitor`` and a ``rogue`` that no rule
names: they log in, and the default deny stops their traffic.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
import zenoh
from reliability_support import ask, comparable, encode
from secure_deployment import CLIENT_USER, WORKER_USER, Deployment
from test_cancel import ANSWERED_SHARE, GIVE_UP_SHARE, killed_client, uncancelled_time
from zenoh_fixtures import (
    RunningProcess,
    configured_router_command,
    plan_with_config,
    running,
    serve_command,
)

import planners
from clients import PlanClient, ServiceUnavailableError
from service.keys import Endpoint, Keys
from service.planning import PlanExecutor
from service.ports import free_port, tcp_endpoint
from service.protocol import PlanResponse
from service.session import SessionSettings
from service.worker import Worker, new_worker_id

VISITOR = "visitor"
"""An authenticated user without any rule."""
ROGUE = "rogue"
"""An authenticated user without any rule that tries to serve the planning keys."""
WAIT_S = 60.0

WORLD = planners.load_world("sphereworld")
REQUEST = {
    "robot": "point",
    "planner": "clfcbf",
    "start": WORLD.starts[0, :2].tolist(),
    "goal": WORLD.goals[0, :2].tolist(),
}
KEYS = Keys()


@dataclass(frozen=True)
class Secured:
    """The running router and worker of the secured deployment."""

    deployment: Deployment
    router: RunningProcess
    worker: RunningProcess
    worker_id: str


@pytest.fixture(scope="module")
def secured(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Secured]:
    directory = tmp_path_factory.mktemp("secured")
    port = free_port()
    deployment = Deployment.create(
        directory, tcp_endpoint(port), [WORKER_USER, CLIENT_USER, VISITOR, ROGUE]
    )
    router_command = configured_router_command(deployment.router_config, deployment.endpoint)
    worker_config = deployment.node_config(WORKER_USER, "worker")
    serve = serve_command("--mode", "client", "--config", str(worker_config), "--workers", "1")
    with (
        running(router_command, directory / "router.log", port) as router,
        running(serve, directory / "service.log") as worker,
        PlanClient(config_file=deployment.node_config(CLIENT_USER)) as probe,
    ):
        found = probe.workers(1, timeout=WAIT_S)
        if len(found) != 1:
            raise RuntimeError(f"no worker appeared:\n{worker.log_text()}\n{router.log_text()}")
        yield Secured(deployment, router, worker, found[0])


def answered(secured: Secured) -> int:
    """Plans the worker has answered so far, as its health reply says."""
    with PlanClient(config_file=secured.deployment.node_config(CLIENT_USER)) as client:
        client.workers(1, timeout=WAIT_S)
        (health,) = client.health()
    assert health.worker == secured.worker_id
    return health.answered


def test_the_allowed_client_gets_its_plan_from_the_allowed_worker(secured: Secured) -> None:
    expected = comparable(PlanExecutor("in-process").plan(encode(REQUEST)))
    with PlanClient(config_file=secured.deployment.node_config(CLIENT_USER)) as client:
        assert client.workers(1, timeout=WAIT_S) == [secured.worker_id]
        replies = [client.plan(REQUEST) for _ in range(3)]
    assert all(r.worker == secured.worker_id for r in replies)
    assert all(comparable(r) == expected for r in replies)


def test_the_plan_command_works_with_the_client_config(secured: Secured) -> None:
    config = secured.deployment.node_config(CLIENT_USER)
    done = plan_with_config(config, encode(REQUEST).decode())
    assert done.returncode == 0, done.stderr
    assert PlanResponse.model_validate_json(done.stdout).worker == secured.worker_id


@pytest.mark.parametrize("login", ["none", "wrong-password", "unknown-user"])
def test_a_client_that_does_not_authenticate_cannot_connect(secured: Secured, login: str) -> None:
    deployment = secured.deployment
    if login == "none":
        config = SessionSettings.for_client(connect=(deployment.endpoint,)).config()
    elif login == "wrong-password":
        path = deployment.node_config(
            CLIENT_USER, password="not-" + deployment.passwords[CLIENT_USER]
        )
        config = zenoh.Config.from_file(str(path))
    else:
        path = deployment.node_config("mallory", password=deployment.passwords[CLIENT_USER])
        config = zenoh.Config.from_file(str(path))
    with pytest.raises(zenoh.ZError):
        zenoh.open(config)


def test_the_client_library_reports_a_refused_login(secured: Secured) -> None:
    deployment = secured.deployment
    path = deployment.node_config(CLIENT_USER, password="not-" + deployment.passwords[CLIENT_USER])
    with pytest.raises(ServiceUnavailableError), PlanClient(config_file=path):
        pass


def test_an_authenticated_client_without_a_rule_gets_no_plan(secured: Secured) -> None:
    before = answered(secured)
    config = secured.deployment.node_config(VISITOR)
    with PlanClient(config_file=config, timeout=3.0, discovery_timeout=2.0) as visitor:
        assert visitor.workers() == []
        with pytest.raises(ServiceUnavailableError):
            visitor.plan(REQUEST)
    with zenoh.open(zenoh.Config.from_file(str(config))) as session:
        assert session.info.routers_zid(), "the visitor is not connected to the router"
        for key in (KEYS.shared(Endpoint.PLAN), KEYS.worker(secured.worker_id, Endpoint.PLAN)):
            assert ask(session, key, encode(REQUEST), 3.0, zenoh.QueryTarget.ALL) == []
        assert ask(session, KEYS.worker("*", Endpoint.HEALTH), b"", 3.0) == []
    assert answered(secured) == before


def test_a_rogue_worker_without_a_rule_is_never_asked(secured: Secured) -> None:
    config = secured.deployment.node_config(ROGUE, "worker")
    with zenoh.open(zenoh.Config.from_file(str(config))) as session:
        assert session.info.routers_zid(), "the rogue is not connected to the router"
    rogue = Worker(SessionSettings(config_file=str(config)), KEYS, PlanExecutor(new_worker_id()))
    with rogue, PlanClient(config_file=secured.deployment.node_config(CLIENT_USER)) as client:
        assert client.workers(1, timeout=WAIT_S) == [secured.worker_id]
        replies = [client.plan(REQUEST) for _ in range(4)]
        client_config = secured.deployment.node_config(CLIENT_USER)
        with zenoh.open(zenoh.Config.from_file(str(client_config))) as raw:
            plan = encode(REQUEST)
            everyone = ask(raw, KEYS.shared(Endpoint.PLAN), plan, 10.0, zenoh.QueryTarget.ALL)
            own_key = ask(raw, KEYS.worker(rogue.worker_id, Endpoint.PLAN), plan, 3.0)
            health = ask(raw, KEYS.worker(rogue.worker_id, Endpoint.HEALTH), b"", 3.0)
        seen = client.workers()
        state = rogue.health()
    assert seen == [secured.worker_id]
    assert {r.worker for r in replies} == {secured.worker_id}
    assert len(everyone) == 1 and not everyone[0].is_error
    assert PlanResponse.model_validate_json(everyone[0].payload).worker == secured.worker_id
    assert own_key == [] and health == []
    assert (state.pending, state.answered, state.rejected) == (0, 0, 0)


class TokenWatch:
    """The client liveliness tokens one user's session sees appear and disappear.

    Args:
        config: The user's node config file.
    """

    def __init__(self, config: Path) -> None:
        self.config = config
        self.changes: list[tuple[str, zenoh.SampleKind]] = []
        self._cond = threading.Condition()

    def on_sample(self, sample: zenoh.Sample) -> None:
        """Liveliness callback: record the change."""
        with self._cond:
            self.changes.append((str(sample.key_expr), sample.kind))
            self._cond.notify_all()

    def wait_for(self, change: tuple[str, zenoh.SampleKind], timeout: float) -> bool:
        """Whether ``change`` was seen within ``timeout`` [s]."""
        with self._cond:
            return self._cond.wait_for(lambda: change in self.changes, timeout)


def test_workers_follow_the_clients_tokens_and_nobody_else_does(secured: Secured) -> None:
    deployment = secured.deployment
    watches = {
        user: TokenWatch(deployment.node_config(user, template))
        for user, template in [
            (WORKER_USER, "worker"),
            (CLIENT_USER, "client"),
            (VISITOR, "client"),
        ]
    }
    sessions = [zenoh.open(zenoh.Config.from_file(str(w.config))) for w in watches.values()]
    try:
        for session, watch in zip(sessions, watches.values(), strict=True):
            assert session.info.routers_zid(), f"{watch.config} is not connected to the router"
            session.liveliness().declare_subscriber(KEYS.client_tokens, watch.on_sample)
        with PlanClient(config_file=deployment.node_config(CLIENT_USER)) as client:
            token = KEYS.client_token(client.client_id)
            assert watches[WORKER_USER].wait_for((token, zenoh.SampleKind.PUT), 10.0)
        assert watches[WORKER_USER].wait_for((token, zenoh.SampleKind.DELETE), 10.0)
        # A client user may not pose as a worker: its token under armplan/worker/ is refused.
        with zenoh.open(zenoh.Config.from_file(str(deployment.node_config(CLIENT_USER)))) as fake:
            fake.liveliness().declare_token(KEYS.token("posing-as-a-worker"))
            time.sleep(1.0)
            with PlanClient(config_file=deployment.node_config(CLIENT_USER)) as client:
                assert client.workers(1, timeout=WAIT_S) == [secured.worker_id]
                time.sleep(1.0)
                assert client.workers() == [secured.worker_id]
    finally:
        for session in sessions:
            session.close()  # type: ignore[no-untyped-call]
    assert watches[CLIENT_USER].changes == []
    assert watches[VISITOR].changes == []


def test_a_killed_client_s_plan_is_cancelled_through_the_router(
    secured: Secured, tmp_path: Path
) -> None:
    config = secured.deployment.node_config(CLIENT_USER)
    with PlanClient(config_file=config) as client:
        client.workers(1, timeout=WAIT_S)
        long_s = uncancelled_time(client)  # how long the worker would be busy uncancelled
    after = GIVE_UP_SHARE * long_s
    with killed_client({"config_file": str(config)}, tmp_path / "client.log", after) as killed:
        with PlanClient(config_file=config) as client:
            client.workers(1, timeout=WAIT_S)
            reply = client.plan(REQUEST, timeout=60.0)
        answered = time.monotonic()
    assert reply.worker == secured.worker_id
    # Answered while the killed client's plan, had it not been cancelled, would still run.
    assert answered - killed.asked < ANSWERED_SHARE * long_s, (answered - killed.asked, long_s)
    log = secured.worker.log_text()
    assert f"the client {killed.client_id} went away: cancelled request(s)" in log


def test_shared_worlds_and_filter_streams_pass_the_access_control(secured: Secured) -> None:
    world = {"spheres": [], "obstacles": [
        {"type": "sphere", "position": [0.5, 0.03, 0.47], "radius": 0.08, "influence": 0.1}
    ]}  # fmt: skip
    start = [0.0, -0.6, 0.0, -2.2, 0.0, 1.6, 0.8]
    with PlanClient(config_file=secured.deployment.node_config(CLIENT_USER)) as client:
        client.workers(1, timeout=WAIT_S)
        stamp = client.put_world("secured-cell", world)
        with client.open_stream({"robot": "panda", "world": "secured-cell"}) as stream:
            command = stream.step(start, tool_velocity=[0.3, 0.0, 0.0], timeout=5.0)
            assert command.status == "modified", command
            assert command.command is not None and command.command.world_version == stamp
        client.delete_world("secured-cell")
        assert client.world_copies("secured-cell") == []
