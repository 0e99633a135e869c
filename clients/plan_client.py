"""``PlanClient``: plan requests over zenoh, spread over the live workers, with failover.

Example::

    from clients import PlanClient, PlanError

    with PlanClient("tcp/127.0.0.1:7447") as client:
        reply = client.plan({"robot": "point", "planner": "potential",
                             "start": [-7.5, 1.5], "goal": [8.25, 0.0]})
        print(reply.status, reply.steps, reply.worker)
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, TypeVar

import zenoh
from pydantic import BaseModel, ValidationError

from clients.backoff import Backoff
from clients.deadlines import Deadlines
from clients.discovery import InFlight, WorkerRegistry
from clients.errors import (
    ConfigFileError,
    NoWorkerError,
    PlanError,
    ReplyFormatError,
    RequestFormatError,
    ServiceUnavailableError,
)
from clients.filter_stream import FilterStream
from planners import shipped_worlds
from service.cancel import (
    CancelReply,
    CancelRequest,
    new_client_id,
    new_request_id,
    request_attachment,
)
from service.errors import RequestError
from service.filter_protocol import (
    FilterReply,
    SharedWorldDocument,
    SharedWorldReply,
    StreamCommand,
    StreamOpened,
)
from service.keys import DEFAULT_PREFIX, Endpoint, Keys
from service.protocol import (
    JSON_ENCODING,
    MAX_PENDING_PLANS,
    MAX_TIME_LIMIT_S,
    PROGRESS_ATTACHMENT,
    QUEUED_ATTACHMENT,
    RETRYABLE_CODES,
    ErrorReply,
    HealthReply,
    IkRequest,
    IkResponse,
    PlanRequest,
    PlanResponse,
    ProgressReply,
    QueuedReply,
    RobotsReply,
    SelfTestReply,
    SweepRequest,
    SweepResponse,
    WorldSpec,
    WorldVersion,
)
from service.session import SessionOpenError, SessionSettings, open_session
from service.worlds import check_name, world_hash

if TYPE_CHECKING:  # the MoveIt and Cartesian messages load with their first request
    from service.cartesian_protocol import CartesianRequest, CartesianResponse
    from service.moveit_protocol import MoveItPlanReply

LOG = logging.getLogger(__name__)

DEFAULT_TIMEOUT_S: Final = 60.0
"""How long one attempt waits for its reply before another worker is asked [s], besides the
time of the requests queued ahead of it (see :meth:`PlanClient._ask`)."""
DEFAULT_ATTEMPTS: Final = 3
"""How many workers a request is sent to, at most, before giving up."""
DISCOVERY_TIMEOUT_S: Final = 5.0
"""How long the first request waits for a worker's liveliness token [s]."""
HEALTH_TIMEOUT_S: Final = 5.0
"""How long :meth:`PlanClient.health` waits for the workers' replies [s]."""
SELFTEST_TIMEOUT_S: Final = 30.0
"""How long :meth:`PlanClient.selftest` waits for the workers' replies [s] (a worker answers
after the plan it is busy with)."""
CANCEL_TIMEOUT_S: Final = 1.0
"""How long a cancel waits for the worker's answer [s] (it is answered at once)."""
QUEUE_ALLOWANCE_S: Final = (MAX_PENDING_PLANS - 1) * MAX_TIME_LIMIT_S
"""The most time an attempt adds to its wait for the requests queued ahead of it on its
worker [s]: a full queue's, 15 × 30 s (see :meth:`PlanClient._ask`)."""

ANSWERED_AT_ONCE: Final = frozenset({Endpoint.FILTER})
"""Endpoints a worker answers in its zenoh callback, at once: their queries carry no request
id (there is nothing to cancel)."""

Request = PlanRequest | SweepRequest | IkRequest | Mapping[str, Any] | str | bytes
"""A plan, sweep or IK request: a model, a JSON-like mapping, or JSON text sent as it is."""

M = TypeVar("M", bound=BaseModel)
W = TypeVar("W", HealthReply, SelfTestReply)
"""A reply every worker gives about itself (it names the worker)."""
"""A reply model."""


def _json_default(value: object) -> Any:
    tolist = getattr(value, "tolist", None)
    if callable(tolist):
        return tolist()
    raise TypeError(f"{type(value).__name__} is not JSON serializable")


_ENCODER: Final = json.JSONEncoder(default=_json_default)
"""Writes mappings as ``json.dumps(mapping, default=_json_default)`` does, built once."""
_JSON: Final = zenoh.Encoding(JSON_ENCODING)
"""The encoding of every request, built once."""


def encode_request(request: Request) -> bytes:
    """The JSON payload of ``request``.

    Text and bytes are sent as they are (the service reports malformed JSON); mappings may
    hold numpy arrays and non-finite floats (the service reports them).

    Raises:
        RequestFormatError: A mapping holds a value that has no JSON form.
    """
    if isinstance(request, bytes):
        return request
    if isinstance(request, str):
        return request.encode()
    if isinstance(request, PlanRequest | SweepRequest | IkRequest):
        return request.model_dump_json(exclude_none=True).encode()
    try:
        return _ENCODER.encode(request if type(request) is dict else dict(request)).encode()
    except (TypeError, ValueError) as exc:
        raise RequestFormatError(f"the request cannot be written as JSON: {exc}") from exc


@dataclass(frozen=True)
class _Retry:
    """An attempt that another worker may answer: why it failed.

    Attributes:
        reason: Why.
        answered: Whether the worker answered (an error reply): the request is over there.
        waited: Whether the attempt waited its whole time (no pause before the next one).
    """

    reason: str
    answered: bool = False
    waited: bool = False


class PlanClient:
    """A client of the planning service.

    Opens a zenoh session in client mode (unless a config file says otherwise), follows the
    workers' liveliness tokens, sends each request to the live worker with the fewest requests
    in flight from this client, and sends it to another worker when one times out, disappears
    or is stopping. Error replies raise :class:`PlanError` with the service's code. Safe to use
    from several threads.

    While open, the client holds the liveliness token ``<prefix>/client/<client_id>`` and names
    itself in every request's attachment: if the client vanishes without a word (killed, its
    host lost), its token disappears and the workers cancel its requests.

    Failover: every request (plans, sweeps, IK, filters; they are idempotent: the same request
    gives the same answer) is sent again to another worker when its worker answers
    ``unavailable`` (full or stopping), times out, or vanishes with it (killed, its link cut,
    the router restarted: its token disappears, within zenoh's lease, 3 s with the default
    settings). A retry after an attempt that failed before its time ran out waits first
    (:attr:`backoff`: exponential, capped, with jitter). When no worker lives, the request
    waits for one to come back, up to the attempt's ``timeout`` (its session connects again on
    its own when the router returns, see :class:`service.session.LinkTiming`);
    ``discovery_timeout`` for a client that has not seen one yet.

    Args:
        connect: Endpoint(s) of a router or of the service, e.g. ``tcp/127.0.0.1:7447``.
        config_file: A zenoh JSON5 config file (credentials, TLS, ...).
        prefix: Key prefix of the service.
        timeout: How long one attempt waits for its reply [s], besides the time of the
            requests queued ahead of it on its worker (see :meth:`_ask`); and how long a
            request waits for a worker to come back when none lives.
        attempts: Most workers a request is sent to.
        discovery_timeout: How long the first request waits for a worker to appear [s].
        backoff: The pauses before retries; a :class:`Backoff` with its own random
            generator if omitted.

    Attributes:
        client_id: This client's id (32 hex digits, new for each client), the key of its
            liveliness token.
        backoff: The pauses before retries.
    """

    def __init__(
        self,
        connect: str | Sequence[str] = (),
        *,
        config_file: str | Path | None = None,
        prefix: str = DEFAULT_PREFIX,
        timeout: float = DEFAULT_TIMEOUT_S,
        attempts: int = DEFAULT_ATTEMPTS,
        discovery_timeout: float = DISCOVERY_TIMEOUT_S,
        backoff: Backoff | None = None,
    ) -> None:
        endpoints = (connect,) if isinstance(connect, str) else tuple(connect)
        self.settings = SessionSettings.for_client(connect=endpoints, config_file=config_file)
        self.keys = Keys(prefix)
        self.timeout = timeout
        self.attempts = max(1, attempts)
        self.discovery_timeout = discovery_timeout
        self.backoff = backoff or Backoff()
        self._deadlines = Deadlines()
        self.registry = WorkerRegistry(self.keys)
        self.client_id = new_client_id()
        self._session: zenoh.Session | None = None
        self._subscriber: Any = None
        self._token: zenoh.LivelinessToken | None = None
        self._lock = threading.Lock()
        self._retries = 0
        self._open: dict[str, str] = {}

    def __enter__(self) -> PlanClient:
        self.open()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def open(self) -> None:
        """Open the zenoh session, declare this client's token and start following the workers.

        Raises:
            ConfigFileError: The zenoh config file is missing or invalid.
            ServiceUnavailableError: No router or service could be reached, or the login was
                refused (the message says which).
        """
        try:
            session = open_session(self.settings)
        except SessionOpenError as exc:
            if exc.cause == "config_file":
                raise ConfigFileError(str(exc)) from exc
            raise ServiceUnavailableError(str(exc)) from exc
        self._session = session
        self._token = session.liveliness().declare_token(self.keys.client_token(self.client_id))
        self._subscriber = session.liveliness().declare_subscriber(
            self.keys.tokens, self.registry.on_sample, history=True
        )

    def close(self) -> None:
        """Cancel the requests in flight on their workers, withdraw the token, close."""
        with self._lock:
            still_open = list(self._open)
        for request_id in still_open:
            self._cancel_open(request_id, "the client closed")
        if self._token is not None:
            self._token.undeclare()  # type: ignore[no-untyped-call]
            self._token = None
        if self._subscriber is not None:
            self._subscriber.undeclare()
            self._subscriber = None
        if self._session is not None:
            self._session.close()  # type: ignore[no-untyped-call]
            self._session = None
        self._deadlines.close()

    @property
    def session(self) -> zenoh.Session:
        """The open zenoh session (e.g. to query a worker's ``echo`` key).

        Raises:
            ServiceUnavailableError: The client is not open.
        """
        return self._require_session()

    @property
    def retries(self) -> int:
        """How many times a request was sent again to another worker."""
        with self._lock:
            return self._retries

    def workers(self, count: int = 1, timeout: float = 0.0) -> list[str]:
        """The live workers, after waiting up to ``timeout`` [s] for ``count`` of them."""
        return self.registry.wait_for(count, timeout)

    def plan(
        self,
        request: Request,
        *,
        timeout: float | None = None,
        on_progress: Callable[[ProgressReply], None] | None = None,
    ) -> PlanResponse:
        """Plan ``request`` on one of the workers.

        Args:
            request: The request (see :class:`service.protocol.PlanRequest`).
            timeout: How long one attempt waits [s]; the client's ``timeout`` if omitted.
            on_progress: Called with each intermediate reply of a request with
                ``"progress": true`` (in the calling thread, before the plan is returned).

        Returns:
            The plan, whatever its status (``converged``, ``stalled``, ...).

        Raises:
            PlanError: The service rejected the request (``.code``, ``.field``).
            ServiceUnavailableError: No worker answered (:class:`NoWorkerError` when none
                registered within ``discovery_timeout``).
            ReplyFormatError: The reply does not follow protocol v1.
            RequestFormatError: The request cannot be written as JSON.
        """
        return self._reply(
            Endpoint.PLAN, PlanResponse, encode_request(request), timeout, on_progress
        )

    def sweep(self, request: Request, *, timeout: float | None = None) -> SweepResponse:
        """Plan every cell of a sweep on one of the workers.

        Args:
            request: The request (see :class:`service.protocol.SweepRequest`).
            timeout: How long one attempt waits [s]; the client's ``timeout`` if omitted.

        Returns:
            One row per cell, whatever its status.

        Raises:
            PlanError: The service rejected the request (``.code``, ``.field``).
            ServiceUnavailableError: No worker answered (:class:`NoWorkerError` when none
                registered within ``discovery_timeout``).
            ReplyFormatError: The reply does not follow protocol v1.
            RequestFormatError: The request cannot be written as JSON.
        """
        return self._reply(Endpoint.SWEEP, SweepResponse, encode_request(request), timeout)

    def ik(self, request: Request, *, timeout: float | None = None) -> IkResponse:
        """Solve the inverse kinematics of ``request`` on one of the workers.

        Args:
            request: The request (see :class:`service.protocol.IkRequest`).
            timeout: How long one attempt waits [s]; the client's ``timeout`` if omitted.

        Returns:
            A verified configuration, or why none was found (``status``, ``reason``).

        Raises:
            PlanError: The service rejected the request (``.code``, ``.field``).
            ServiceUnavailableError: No worker answered (:class:`NoWorkerError` when none
                registered within ``discovery_timeout``).
            ReplyFormatError: The reply does not follow protocol v1.
            RequestFormatError: The request cannot be written as JSON.
        """
        return self._reply(Endpoint.IK, IkResponse, encode_request(request), timeout)

    def cartesian_path(
        self, request: Request | CartesianRequest, *, timeout: float | None = None
    ) -> CartesianResponse:
        """Follow a Cartesian path on one of the workers (MoveIt's ``GetCartesianPath``).

        Args:
            request: The request (see :class:`service.cartesian_protocol.CartesianRequest`).
            timeout: How long one attempt waits [s]; the client's ``timeout`` if omitted.

        Returns:
            The path as far as it was followed (``fraction``, ``status``, ``reason``), timed.

        Raises:
            PlanError: The service rejected the request (``.code``, ``.field``).
            ServiceUnavailableError: No worker answered (:class:`NoWorkerError` when none
                registered within ``discovery_timeout``).
            ReplyFormatError: The reply does not follow protocol v1.
            RequestFormatError: The request cannot be written as JSON.
        """
        from service.cartesian_protocol import CartesianRequest, CartesianResponse

        payload = (
            request.model_dump_json(exclude_none=True).encode()
            if isinstance(request, CartesianRequest)
            else encode_request(request)
        )
        return self._reply(Endpoint.CARTESIAN, CartesianResponse, payload, timeout)

    def moveit_plan(
        self,
        planning_scene: Mapping[str, Any],
        motion_plan_request: Mapping[str, Any],
        *,
        options: Mapping[str, Any] | None = None,
        request_id: str | None = None,
        timeout: float | None = None,
    ) -> MoveItPlanReply:
        """Plan a MoveIt problem: a planning scene and a motion plan request, as MoveIt's.

        Args:
            planning_scene: A ``moveit_msgs/PlanningScene`` (ROS 2's field names; parsed
                YAML as robowflex writes it is read too).
            motion_plan_request: A ``moveit_msgs/MotionPlanRequest``.
            options: armplan's options (:class:`service.moveit_protocol.MoveItOptions`).
            request_id: Echoed in the reply.
            timeout: How long one attempt waits [s]; the client's ``timeout`` if omitted.

        Returns:
            ``motion_plan_response`` (MoveIt's, ``error_code.val`` one of MoveIt's codes) and
            ``armplan`` (the native status, reason, planner and clearance).

        Raises:
            PlanError: The service rejected the messages (``.code``, ``.field``).
            ServiceUnavailableError: No worker answered.
            ReplyFormatError: The reply does not follow protocol v1.
            RequestFormatError: The messages cannot be written as JSON.
        """
        request: dict[str, Any] = {
            "planning_scene": dict(planning_scene),
            "motion_plan_request": dict(motion_plan_request),
        }
        if options:
            request["armplan"] = dict(options)
        if request_id is not None:
            request["id"] = request_id
        from service.moveit_protocol import MoveItPlanReply

        return self._reply(Endpoint.MOVEIT_PLAN, MoveItPlanReply, encode_request(request), timeout)

    def filter(self, request: Request, *, timeout: float | None = None) -> FilterReply:
        """The safe joint velocity closest to a wanted one, at one configuration.

        Args:
            request: The query (see :class:`service.filter_protocol.FilterRequest`).
            timeout: How long one attempt waits [s]; the client's ``timeout`` if omitted.

        Raises:
            PlanError: The service rejected the query (``.code``, ``.field``).
            ServiceUnavailableError: No worker answered.
            ReplyFormatError: The reply does not follow protocol v1.
            RequestFormatError: The query cannot be written as JSON.
        """
        return self._reply(Endpoint.FILTER, FilterReply, encode_request(request), timeout)

    def open_stream(
        self,
        request: Request,
        *,
        timeout: float | None = None,
        clock: Callable[[], float] = time.monotonic,
        on_lost: Callable[[], None] | None = None,
        on_command: Callable[[StreamCommand, float], None] | None = None,
    ) -> FilterStream:
        """Open a filter stream on one of the workers (see :mod:`clients.filter_stream`).

        Args:
            request: The opening (see :class:`service.filter_protocol.StreamOpenRequest`).
            timeout: How long one attempt waits [s]; the client's ``timeout`` if omitted.
            clock: The clock that stamps the states [s].
            on_lost: Called once when the stream's worker disappears.
            on_command: Called with every command and its arrival time on ``clock``.

        Raises:
            PlanError: The service refused the stream (e.g. ``unknown_robot``).
            ServiceUnavailableError: No worker answered.
            ReplyFormatError: The reply does not follow protocol v1.
        """
        opened = self._reply(Endpoint.STREAM, StreamOpened, encode_request(request), timeout)
        return FilterStream(
            self._require_session(), self.keys, opened, clock=clock, on_lost=on_lost,
            on_command=on_command,
        )  # fmt: skip

    def world_copies(
        self, name: str = "*", timeout: float = HEALTH_TIMEOUT_S
    ) -> list[SharedWorldReply]:
        """Every worker's copy of shared world ``name`` (``*``: of every shared world)."""
        found = self._gather(self.keys.world(name), SharedWorldReply, timeout, "shared world")
        return sorted(found, key=lambda r: (r.world_version.name, r.worker))

    def put_world(
        self, name: str, world: WorldSpec | Mapping[str, Any], *, timeout: float = HEALTH_TIMEOUT_S
    ) -> WorldVersion:
        """Put (or update) shared world ``name``; plans, IK and filters may then name it.

        The version is one more than the highest any worker holds. Waits up to ``timeout``
        [s] until every live worker holds it.

        Raises:
            RequestFormatError: Not a world, or a name that is not allowed.
            ServiceUnavailableError: Not every worker took it within ``timeout``.
        """
        try:
            check_name(name, shipped_worlds())
            spec = world if isinstance(world, WorldSpec) else WorldSpec.model_validate(world)
        except (ValidationError, RequestError) as exc:
            raise RequestFormatError(f"shared world {name!r}: {exc}") from exc
        held = [c.world_version.version for c in self.world_copies(name)]
        document = SharedWorldDocument(version=max(held, default=0) + 1, world=spec)
        stamp = WorldVersion(name=name, version=document.version, sha256=world_hash(spec))
        self._require_session().put(
            self.keys.world(name), document.model_dump_json().encode(), encoding=_JSON
        )

        def everywhere(copies: list[SharedWorldReply], live: set[str]) -> bool:
            return {c.worker for c in copies if c.world_version == stamp} >= live

        self._await_worlds(name, everywhere, timeout)
        return stamp

    def delete_world(self, name: str, *, timeout: float = HEALTH_TIMEOUT_S) -> None:
        """Delete shared world ``name`` everywhere (its streams end with ``world_deleted``).

        Raises:
            ServiceUnavailableError: A worker still holds it after ``timeout`` [s].
        """
        self._require_session().delete(self.keys.world(name))
        self._await_worlds(name, lambda copies, live: not copies, timeout)

    def _await_worlds(
        self,
        name: str,
        done: Callable[[list[SharedWorldReply], set[str]], bool],
        timeout: float,
    ) -> None:
        """Wait until the live workers' copies of ``name`` satisfy ``done(copies, live)``."""
        deadline = time.monotonic() + timeout
        while True:
            live = set(self.workers())
            copies = [c for c in self.world_copies(name, timeout=1.0) if c.worker in live]
            if done(copies, live):
                return
            if time.monotonic() > deadline:
                raise ServiceUnavailableError(
                    f"shared world {name!r}: the workers did not all take the change within "
                    f"{timeout:g} s (copies: "
                    + ", ".join(f"{c.worker} v{c.world_version.version}" for c in copies)
                    + ")"
                )
            time.sleep(0.01)

    def robots(self) -> RobotsReply:
        """The robots the service can load, with their joints, limits and tool frames."""
        return self._reply(Endpoint.ROBOTS, RobotsReply, b"", None)

    def _reply(
        self,
        endpoint: Endpoint,
        model: type[M],
        payload: bytes,
        timeout: float | None,
        on_progress: Callable[[ProgressReply], None] | None = None,
    ) -> M:
        """Ask ``endpoint`` (with failover) and read its reply as ``model``.

        Raises:
            ReplyFormatError: The reply does not follow protocol v1.
        """
        body, _ = self._call(endpoint, payload, timeout, on_progress)
        try:
            return model.model_validate_json(body)
        except ValidationError as exc:
            raise ReplyFormatError(
                f"the {endpoint} reply does not follow protocol v1: {exc}"
            ) from exc

    def schema(self) -> dict[str, Any]:
        """The JSON Schemas of the messages, the caps and the shipped worlds."""
        body, _ = self._call(Endpoint.SCHEMA, b"", None)
        try:
            found = json.loads(body)
        except ValueError as exc:
            raise ReplyFormatError(f"the schema reply is not JSON: {exc}") from exc
        if not isinstance(found, dict):
            raise ReplyFormatError("the schema reply is not a JSON object")
        return found

    def health(self, timeout: float = HEALTH_TIMEOUT_S) -> list[HealthReply]:
        """The state of every worker that answers within ``timeout`` [s], by worker id."""
        return self._every_worker(Endpoint.HEALTH, HealthReply, timeout)

    def selftest(self, timeout: float = SELFTEST_TIMEOUT_S) -> list[SelfTestReply]:
        """Every worker's self-test, of those that answer within ``timeout`` [s], by worker id.

        Each worker runs the checks on its own installation (its own key, so that every
        worker answers); a deployment may ask them before it routes traffic to them.
        """
        return self._every_worker(Endpoint.SELFTEST, SelfTestReply, timeout)

    def _every_worker(self, endpoint: Endpoint, model: type[W], timeout: float) -> list[W]:
        """The ``endpoint`` reply of every worker (its own key) within ``timeout`` [s], by id.

        Replies that do not follow protocol v1 are left out, with a warning.
        """
        found = self._gather(self.keys.worker("*", endpoint), model, timeout, endpoint)
        return sorted(found, key=lambda r: r.worker)

    def _gather(self, key: str, model: type[M], timeout: float, what: str) -> list[M]:
        """Every reply to a get of ``key`` within ``timeout`` [s], read as ``model``.

        Replies that do not follow protocol v1 are left out, with a warning naming ``what``.
        """
        replies = self._require_session().get(
            key,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=timeout,
        )
        found = []
        for reply in replies:
            if reply.ok is not None:
                try:
                    found.append(model.model_validate_json(reply.ok.payload.to_bytes()))
                except ValidationError:
                    LOG.warning("ignoring a %s reply that does not follow protocol v1", what)
        return found

    def _require_session(self) -> zenoh.Session:
        if self._session is None:
            raise ServiceUnavailableError("the client is not open; use it as a context manager")
        return self._session

    def _call(
        self,
        endpoint: Endpoint,
        payload: bytes,
        timeout: float | None,
        on_progress: Callable[[ProgressReply], None] | None = None,
    ) -> tuple[bytes, str]:
        """Ask the workers in turn until one answers; the reply payload and who answered.

        An attempt that failed before its wait ran out (``unavailable``, the worker vanished,
        no queryable) is followed by a pause of :attr:`backoff`; when no worker lives, the
        next attempt waits for one to come back (see :meth:`_reserve`).

        Raises:
            ServiceUnavailableError: Every attempt failed, or no worker came back in time.
        """
        session = self._require_session()
        wait = timeout or self.timeout
        tried: set[str] = set()
        failures: list[str] = []
        quick = 0
        for attempt in range(self.attempts):
            if attempt:
                with self._lock:
                    self._retries += 1
            flight = self._reserve(tried, wait)
            if flight is None:
                failures.append(f"no worker came back within {wait:g} s")
                break
            worker = flight.worker
            key = self.keys.worker(worker, endpoint)
            outcome = (
                self._ask_at_once(session, key, flight, payload, wait)
                if endpoint in ANSWERED_AT_ONCE
                else self._ask(session, key, flight, payload, wait, on_progress)
            )
            if isinstance(outcome, bytes):
                return outcome, worker
            failures.append(f"{worker}: {outcome.reason}")
            LOG.info("no answer from %s (%s)", worker, outcome.reason)
            tried.add(worker)
            if not outcome.waited and attempt + 1 < self.attempts:
                quick += 1
                time.sleep(self.backoff.delay(quick))
        raise ServiceUnavailableError(
            f"no worker answered on {self.keys.shared(endpoint)} after {len(failures)} "
            f"attempt(s): {'; '.join(failures)}"
        )

    def _reserve(self, tried: set[str], wait: float) -> InFlight | None:
        """The next attempt's worker, waiting for one to live if none does.

        A client that has never seen a worker waits ``discovery_timeout``; one whose workers
        all vanished (a restarted router, lost links) waits up to ``wait``, the attempt's
        timeout, for one to come back.

        Returns:
            The request counted in flight to its worker; ``None`` if none came back.

        Raises:
            NoWorkerError: No worker ever registered within ``discovery_timeout``.
        """
        flight = self.registry.reserve(tried)
        if flight is not None:
            return flight
        seen = self.registry.ever_seen
        self.registry.wait_for(1, wait if seen else self.discovery_timeout)
        flight = self.registry.reserve(tried)
        if flight is None and not seen:
            raise self._no_worker()
        return flight

    def _no_worker(self) -> NoWorkerError:
        """The error of a session that reached the service's network but no worker on it."""
        where = ", ".join(self.settings.connect_endpoints()) or "the configured endpoints"
        return NoWorkerError(
            f"no worker is registered on {where}: it answers, but no worker's liveliness "
            f"token {self.keys.tokens} appeared within {self.discovery_timeout:g} s; start "
            f"workers there (armplan serve --mode client --connect <router>), or check the "
            f"key prefix (--prefix, here {self.keys.prefix!r})"
        )

    def _ask(
        self,
        session: zenoh.Session,
        key: str,
        flight: InFlight,
        payload: bytes,
        timeout: float,
        on_progress: Callable[[ProgressReply], None] | None = None,
    ) -> bytes | _Retry:
        """One attempt on ``key``: the reply payload, or why another worker should be asked.

        Args:
            session: The open session.
            key: The worker's key (or the shared one).
            flight: The request, counted in flight to its worker until it ends.
            payload: The request's JSON.
            timeout: How long to wait for the reply [s], once the requests queued ahead of
                this one on the worker had their time (see below).
            on_progress: Given each intermediate (progress) reply; the wait goes on for the
                final one. Progress replies that do not follow protocol v1 are ignored.

        A worker holds up to :data:`service.protocol.MAX_PENDING_PLANS` requests and plans
        them one at a time, each for up to :data:`service.protocol.MAX_TIME_LIMIT_S`. A request
        queued behind others gets a queue notice at once (:class:`QueuedReply`: ``ahead``
        requests, which may take ``wait_s``); the attempt then waits ``wait_s + timeout`` from
        the notice, so that a request is never given up for the queue it waits in while its
        worker lives (a worker that vanishes ends the wait at once).

        A request to a worker carries a request id and this client's id (the query's
        attachment, see :mod:`service.cancel`); if the attempt ends without the worker's
        answer (the wait timed out, or the caller was interrupted, e.g. by Ctrl-C's
        ``KeyboardInterrupt``), the worker is told to cancel it (see :meth:`cancel`), so that it
        does not keep planning for nobody; if this process dies, the worker cancels it when
        the client's token disappears.

        Raises:
            PlanError: The worker answered with a non-retryable error reply.
        """
        worker = flight.worker
        request_id = new_request_id()
        with self._lock:
            self._open[request_id] = worker
        started = time.monotonic()
        answered = False  # an error reply raised: nothing is left to cancel
        try:
            with flight as token:
                attachment = request_attachment(request_id, self.client_id, queue_notices=True)
                longest = timeout + QUEUE_ALLOWANCE_S
                replies = _start_get(session, key, payload, longest, token, attachment)
                if isinstance(replies, _Retry):
                    return replies
                watch = self._deadlines.watch(token, started + timeout)
                outcome: bytes | _Retry | None = None
                try:
                    for reply in replies:
                        if reply.ok is not None and _is_queued(reply.ok):
                            watch.extend(_queued_deadline(reply.ok, timeout))
                            continue
                        if reply.ok is not None and _is_progress(reply.ok):
                            if on_progress is not None:
                                _report(on_progress, reply.ok.payload.to_bytes())
                            continue
                        if reply.ok is not None:
                            outcome = reply.ok.payload.to_bytes()
                        elif reply.err is not None:
                            answered = True
                            outcome = self._error(reply.err.payload.to_bytes(), worker)
                        if outcome is not None:
                            break
                finally:
                    watch.end()
                if outcome is None and watch.expired:
                    outcome = _Retry("no reply", waited=True)
                elif outcome is None:
                    gone = token.is_cancelled
                    outcome = _Retry("the worker disappeared" if gone else "no reply", gone)
            if isinstance(outcome, _Retry) and not outcome.answered:
                waited = time.monotonic() - started
                self._cancel_open(
                    request_id,
                    f"the client stopped waiting ({outcome.reason}, after {waited:.3g} s)",
                )
            return outcome
        except BaseException as exc:  # KeyboardInterrupt or a failure here: the caller gives up
            if not answered:
                self._cancel_open(request_id, _gave_up(exc))
            raise
        finally:
            with self._lock:
                self._open.pop(request_id, None)

    def _ask_at_once(
        self,
        session: zenoh.Session,
        key: str,
        flight: InFlight,
        payload: bytes,
        timeout: float,
    ) -> bytes | _Retry:
        """One attempt on a key the worker answers at once (see :data:`ANSWERED_AT_ONCE`).

        Such a query has nothing to cancel: it carries no request id, and an attempt that ends
        without an answer sends no cancel message. Otherwise as :meth:`_ask`.

        Raises:
            PlanError: The worker answered with a non-retryable error reply.
        """
        with flight as token:
            replies = _start_get(session, key, payload, timeout, token)
            if isinstance(replies, _Retry):
                return replies
            for reply in replies:
                ok = reply.ok
                if ok is not None:
                    return ok.payload.to_bytes()
                err = reply.err
                if err is not None:
                    return self._error(err.payload.to_bytes(), flight.worker)
            gone = token.is_cancelled
            return _Retry("the worker disappeared" if gone else "no reply", gone)

    def _cancel_open(self, request_id: str, reason: str) -> None:
        """Tell the worker of an open request to cancel it (best effort, never raises)."""
        with self._lock:
            worker = self._open.pop(request_id, None)
            session = self._session
        if worker is None or session is None:
            return
        try:
            self.cancel(worker, request_id, reason, session=session)
        except (zenoh.ZError, ReplyFormatError) as exc:
            LOG.info("could not cancel request %s on %s: %s", request_id, worker, exc)

    def cancel(
        self,
        worker: str,
        request_id: str,
        reason: str = "the client cancelled the request",
        *,
        session: zenoh.Session | None = None,
    ) -> bool:
        """Ask ``worker`` to cancel the request ``request_id`` (its plan ends ``cancelled``).

        Waits at most :data:`CANCEL_TIMEOUT_S` for the worker's answer.

        Args:
            worker: The worker the request was sent to.
            request_id: The request's id (its query's attachment).
            reason: Why, in a few words (the cancelled plan's reason quotes it).
            session: The session to send it on; the client's own if omitted.

        Returns:
            Whether the worker had the request queued or planning (``False``: unknown there,
            already answered, or no answer).

        Raises:
            ReplyFormatError: The answer does not follow protocol v1.
        """
        session = session or self._require_session()
        message = CancelRequest(request=request_id, reason=reason[:200])
        replies = session.get(
            self.keys.worker(worker, Endpoint.CANCEL),
            payload=message.model_dump_json().encode(),
            encoding=_JSON,
            timeout=CANCEL_TIMEOUT_S,
        )
        for reply in replies:
            if reply.ok is None:
                return False
            try:
                return CancelReply.model_validate_json(reply.ok.payload.to_bytes()).cancelled
            except ValidationError as exc:
                raise ReplyFormatError(
                    f"the cancel reply does not follow protocol v1: {exc}"
                ) from exc
        return False

    @staticmethod
    def _error(body: bytes, worker: str) -> _Retry:
        """Raise the service's error reply, or say why another worker should be asked."""
        try:
            error = ErrorReply.model_validate_json(body)
        except ValidationError:
            text = body.decode("utf-8", "replace")[:200]
            return _Retry(f"transport error: {text}")
        if error.error.code in RETRYABLE_CODES:
            return _Retry(f"{error.error.code.value}: {error.error.message}", answered=True)
        raise PlanError(error.error, error.worker or worker)


def _gave_up(exc: BaseException) -> str:
    """Why a request is cancelled when its attempt ends by ``exc`` (the cancel's reason)."""
    if isinstance(exc, KeyboardInterrupt):
        return "the client was interrupted"
    return f"the client failed: {type(exc).__name__}"


def _start_get(
    session: zenoh.Session,
    key: str,
    payload: bytes,
    timeout: float,
    token: zenoh.CancellationToken,
    attachment: bytes | None = None,
) -> zenoh.Handler[zenoh.Reply] | _Retry:
    """Start one attempt's query: its replies, or why another worker should be asked."""
    try:
        return session.get(
            key,
            payload=payload or None,
            encoding=_JSON,
            # No consolidation: progress replies share the final reply's key.
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=timeout,
            cancellation_token=token,
            attachment=attachment,
        )
    except zenoh.ZError:
        # The worker vanished between its reservation and the query: zenoh refuses to start a
        # query whose token is already cancelled.
        if token.is_cancelled:
            return _Retry("the worker disappeared", answered=True)
        raise


def _is_queued(sample: zenoh.Sample) -> bool:
    """Whether a reply's sample is a queue notice."""
    attachment = sample.attachment
    return attachment is not None and attachment.to_bytes() == QUEUED_ATTACHMENT


def _queued_deadline(sample: zenoh.Sample, timeout: float) -> float:
    """When an attempt told it waits in a queue gives up: ``wait_s + timeout`` from now [s].

    A notice that does not follow protocol v1 is ignored (the deadline is now + ``timeout``).
    """
    try:
        wait_s = QueuedReply.model_validate_json(sample.payload.to_bytes()).wait_s
    except ValidationError:
        LOG.warning("ignoring a queue notice that does not follow protocol v1")
        wait_s = 0.0
    return time.monotonic() + min(wait_s, QUEUE_ALLOWANCE_S) + timeout


def _is_progress(sample: zenoh.Sample) -> bool:
    """Whether a reply's sample is an intermediate (progress) reply."""
    attachment = sample.attachment
    return attachment is not None and attachment.to_bytes() == PROGRESS_ATTACHMENT


def _report(on_progress: Callable[[ProgressReply], None], body: bytes) -> None:
    """Give ``on_progress`` the progress reply ``body`` (ignored if it is not protocol v1)."""
    try:
        progress = ProgressReply.model_validate_json(body)
    except ValidationError:
        LOG.warning("ignoring a progress reply that does not follow protocol v1")
        return
    on_progress(progress)
