"""One planner worker: a zenoh session, its queryables, its liveliness token and a plan thread.

A worker answers ``<prefix>/{plan,sweep,robots,health,schema,echo}`` (shared by every worker)
and ``<prefix>/worker/<id>/{plan,sweep,robots,health,schema,echo}`` (its own), and holds the
liveliness token ``<prefix>/worker/<id>``. Plan and sweep queries are queued to one planning thread
(planning is CPU-bound; parallelism comes from several worker processes); a worker holds at most
:data:`service.protocol.MAX_PENDING_PLANS` of them and answers the next ones ``unavailable`` at
once. A query queued behind others whose client asks for it first gets a queue notice
(:class:`service.protocol.QueuedReply`: how many are ahead, and how long they may take). A
worker whose router goes away keeps serving: its session connects again on its own (see
:class:`service.session.LinkTiming`), with its queryables and token. The other keys are
answered at once, so a busy worker still reports its health; ``echo`` replies with the
query's payload unchanged (a diagnostic: the cost of a round trip to this worker without any
planning), or ``too_large`` above
:data:`service.protocol.MAX_REQUEST_BYTES`. ``<prefix>/worker/<id>/cancel`` (its own key only)
sets the cancel flag of a plan or sweep request whose client gave up on it (see
:mod:`service.cancel`): the plan ends ``cancelled`` at its next step and the worker moves on.
The worker follows the clients' liveliness tokens ``<prefix>/client/*`` too: when one
disappears (its client closed, was killed or lost its host), every request of that client it
holds is cancelled the same way.
Every query gets exactly one final reply (after its progress replies and queue notice, if any):
a plan, or an error reply whose payload is an :class:`service.protocol.ErrorReply`.
"""

from __future__ import annotations

import argparse
import gc
import json
import logging
import os
import queue
import socket
import sys
import threading
import time
import uuid
from collections.abc import Callable, Sequence
from dataclasses import replace
from functools import partial
from typing import Final, NamedTuple

import zenoh
from pydantic import BaseModel

from armplan.viewer.scene_pages import DEFAULT_MAX_PAGES, DEFAULT_TTL_S, PageLimits
from planners import CancelFlag
from service.cancel import CancelFlags, CancelReply, CancelRequest, parse_attachment
from service.cartesian import cartesian
from service.cartesian_protocol import cartesian_schemas
from service.errors import (
    PayloadTooLargeError,
    WorkerBusyError,
    WorkerStoppingError,
    error_reply,
)
from service.filter_protocol import SharedWorldDocument, SharedWorldReply, filter_schemas
from service.filtering import FilterEngine
from service.keys import Endpoint, Keys
from service.moveit_plan import moveit_plan
from service.moveit_protocol import MoveItPlanReply, moveit_schemas
from service.planning import PlanExecutor
from service.protocol import (
    JSON_ENCODING,
    MAX_PENDING_PLANS,
    MAX_REQUEST_BYTES,
    MAX_TIME_LIMIT_S,
    PROGRESS_ATTACHMENT,
    QUEUED_ATTACHMENT,
    HealthReply,
    ProgressReply,
    QueuedReply,
    WorldSpec,
    schemas,
)
from service.session import SessionOpenError, SessionSettings, open_session
from service.signals import StopRequest
from service.streams import StreamHub
from service.urdf_robots import ALLOW_OPTION, UrdfAccess
from service.worker_view import WorkerView
from service.worlds import SharedWorld

LOG = logging.getLogger(__name__)

STOP_GRACE_S: Final = 5.0
"""How long a stopping worker waits for the plan in progress before closing its session [s]."""
PARENT_POLL_S: Final = 1.0
"""How often a worker process checks that its supervisor is still alive [s]."""
READY_LINE: Final = "ready"
"""What a worker process writes on its standard output once it answers queries."""
SCENE_TTL_OPTION: Final = "--scene-ttl"
"""The worker's option: how long a page of a plan drawn for ``visualize`` is kept [s]."""
MAX_SCENES_OPTION: Final = "--max-scenes"
"""The worker's option: how many pages of plans it keeps at most."""

WARM_ECHOES: Final = 3
"""Largest echoes a starting worker sends itself through its zenoh link (see
:meth:`Worker.warm_transport`)."""
WARM_ECHO_TIMEOUT_S: Final = 1.0
WORLD_SYNC_TIMEOUT_S: Final = 1.0
"""How long a starting worker waits for the other workers' shared worlds [s]."""
_JSON: Final = zenoh.Encoding(JSON_ENCODING)
"""The encoding of every reply but the echo's, built once."""


def new_worker_id() -> str:
    """A new, unique worker id (12 hex digits)."""
    return uuid.uuid4().hex[:12]


class _Pending(NamedTuple):
    """A plan or sweep query waiting for the plan thread, with its request id and cancel flag."""

    endpoint: Endpoint
    key: str
    query: zenoh.Query
    request_id: str | None
    cancel: CancelFlag


def _capped_payload(query: zenoh.Query, what: str) -> bytes:
    """A query's payload (empty if none).

    Raises:
        PayloadTooLargeError: It is above :data:`MAX_REQUEST_BYTES`; ``what`` names it.
    """
    payload = query.payload
    body = payload.to_bytes() if payload is not None else b""
    if len(body) > MAX_REQUEST_BYTES:
        raise PayloadTooLargeError(
            f"the {what} payload is {len(body)} bytes, above the cap of {MAX_REQUEST_BYTES} bytes"
        )
    return body


class Worker:
    """Serves plan requests on a zenoh session until stopped.

    Args:
        settings: How to open the zenoh session.
        keys: The service's keys.
        executor: Plans the requests; its ``worker_id`` names this worker.
        max_pending: Most plan requests held at once (planning and queued); the next ones are
            answered ``unavailable``.
    """

    def __init__(
        self,
        settings: SessionSettings,
        keys: Keys,
        executor: PlanExecutor,
        max_pending: int = MAX_PENDING_PLANS,
    ) -> None:
        self.settings = settings
        self.keys = keys
        self.executor = executor
        self.max_pending = max_pending
        self.worker_id = executor.worker_id
        self._queue: queue.SimpleQueue[_Pending | None] = queue.SimpleQueue()
        self._lock = threading.Lock()
        self._stopping = False
        self._pending = 0
        self._answered = 0
        self._rejected = 0
        self._started = time.monotonic()
        self._planned: dict[Endpoint, Callable[[bytes, CancelFlag], BaseModel]] = {
            Endpoint.PLAN: executor.plan,
            Endpoint.SWEEP: executor.sweep,
            Endpoint.IK: executor.ik,
            Endpoint.CARTESIAN: partial(cartesian, executor),
            Endpoint.SELFTEST: executor.selftest,
            Endpoint.MOVEIT_PLAN: self._moveit_plan,
        }
        self._answered_at_once: dict[Endpoint, Callable[[zenoh.Query, str], None]] = {
            Endpoint.ECHO: self._echo,
            Endpoint.CANCEL: self._cancel,
            Endpoint.FILTER: self._filter,
            Endpoint.STREAM: self._open_stream,
        }
        self._cancels = CancelFlags()
        self._static = {
            Endpoint.ROBOTS: executor.robots_reply.model_dump_json().encode(),
            Endpoint.SCHEMA: json.dumps(
                {**schemas(), **filter_schemas(), **moveit_schemas(), **cartesian_schemas()}
            ).encode(),
        }
        self.worlds = executor.shared_worlds
        self.filters = FilterEngine(self.worker_id, self.worlds, executor.urdf_robots.access)
        self.streams = StreamHub(keys, self.worker_id, self.filters, self._reply)
        self.worlds.listen(self.streams.world_changed)
        self._world_entities: list[zenoh.Subscriber[None] | zenoh.Queryable[None]] = []
        self._session: zenoh.Session | None = None
        self._queryables: list[zenoh.Queryable[None]] = []
        self._token: zenoh.LivelinessToken | None = None
        self._clients: zenoh.Subscriber[None] | None = None
        self._thread = threading.Thread(
            target=self._plan_loop, name=f"plan-{self.worker_id}", daemon=True
        )

    def __enter__(self) -> Worker:
        self.start()
        return self

    def __exit__(self, *_exc: object) -> None:
        self.stop()

    def start(self) -> None:
        """Warm the executor up, open the session, declare the queryables and the token.

        Raises:
            SessionOpenError: The session could not be opened (e.g. no router to connect to,
                the login refused); the message says which and what to do next.
        """
        self.executor.warm_up()
        self._session = session = open_session(self.settings)
        self._clients = session.liveliness().declare_subscriber(
            self.keys.client_tokens, self._on_client_token
        )
        self._follow_worlds(session)
        self.streams.start(session)
        for endpoint in Endpoint:
            own = self.keys.worker(self.worker_id, endpoint)
            for key in (self.keys.shared(endpoint), own) if endpoint.shared_too else (own,):
                self._queryables.append(
                    session.declare_queryable(
                        key, partial(self._on_query, endpoint, key), complete=True
                    )
                )
        self.warm_transport()
        self._thread.start()
        self._token = session.liveliness().declare_token(self.keys.token(self.worker_id))
        LOG.info("worker %s (pid %d) serving %s/*", self.worker_id, os.getpid(), self.keys.prefix)

    def warm_transport(self) -> None:
        """Send this worker's echo key a few of the largest payloads, from a second session.

        The first large replies a new worker sends through zenoh are slow (10–30 ms each on
        the benchmark machine, against ~1 ms later); this pays for them before the worker
        announces itself. The queries go out the way a client's do: to the router the worker
        is a client of, or to the worker's own listener. Best effort: a session that cannot
        open or an echo without an answer (e.g. an ACL that lets this user serve but not
        query) ends it, within :data:`WARM_ECHO_TIMEOUT_S` per echo.
        """
        listen = self.settings.listen_endpoints()
        probe = self.settings if not listen else self.settings.as_client_of(listen[0])
        if probe.effective_mode() != "client":
            probe = replace(probe, mode="client", listen=())
        key = self.keys.worker(self.worker_id, Endpoint.ECHO)
        payload = bytes(MAX_REQUEST_BYTES)
        try:
            session = zenoh.open(probe.config())
        except zenoh.ZError as exc:
            LOG.info("no transport warm-up: %s", exc)
            return
        try:
            for _ in range(WARM_ECHOES):
                replies = session.get(key, payload=payload, timeout=WARM_ECHO_TIMEOUT_S)
                if not any(r.ok is not None for r in replies):
                    LOG.info("no transport warm-up: %s did not answer its own echo", key)
                    break
        finally:
            session.close()  # type: ignore[no-untyped-call]

    def stop(self) -> None:
        """Stop answering: withdraw the token, answer queued plans ``unavailable``, close.

        The plan in progress may finish for up to :data:`STOP_GRACE_S`; a query still open
        then is dropped with the session, and its client asks another worker. The executor's
        meshcat server and pages of plans, if they were started, are stopped last.
        """
        with self._lock:
            if self._stopping:
                return
            self._stopping = True
        if self._token is not None:
            self._token.undeclare()  # type: ignore[no-untyped-call]
        for q in self._queryables:
            q.undeclare()  # type: ignore[no-untyped-call]
        self._queryables.clear()
        if self._clients is not None:
            self._clients.undeclare()  # type: ignore[no-untyped-call]
            self._clients = None
        self.streams.stop()
        for entity in self._world_entities:
            entity.undeclare()  # type: ignore[no-untyped-call]
        self._world_entities.clear()
        self._queue.put(None)
        if self._thread.is_alive():
            self._thread.join(STOP_GRACE_S)
        if self._session is not None:
            self._session.close()  # type: ignore[no-untyped-call]
        self.executor.close()
        LOG.info("worker %s stopped", self.worker_id)

    def health(self) -> HealthReply:
        """This worker's state."""
        with self._lock:
            return HealthReply(
                status="stopping" if self._stopping else "ok",
                worker=self.worker_id,
                pid=os.getpid(),
                host=socket.gethostname(),
                uptime_s=time.monotonic() - self._started,
                pending=self._pending,
                answered=self._answered,
                rejected=self._rejected,
            )

    def _on_query(self, endpoint: Endpoint, key: str, query: zenoh.Query) -> None:
        """Queue a plan or sweep query, or answer any other query at once; never raises."""
        answer = self._answered_at_once.get(endpoint)
        if answer is not None:
            answer(query, key)
            return
        if endpoint in self._planned:
            attachment = query.attachment
            tag = parse_attachment(attachment.to_bytes() if attachment else None)
            request_id = tag.request_id if tag is not None else None
            client_id = tag.client_id if tag is not None else None
            with self._lock:
                stopping = self._stopping
                busy = not stopping and self._pending >= self.max_pending
                # A cancelled request ahead ends at its next step: it does not delay this one.
                ahead = self._pending - self._cancels.cancelled()
                notify = ahead > 0 and tag is not None and tag.queue_notices
                if busy:
                    self._rejected += 1
                elif not stopping:
                    self._pending += 1
                    flag = self._cancels.register(request_id, client_id)
                    if not notify:
                        self._queue.put(_Pending(endpoint, key, query, request_id, flag))
            if stopping:
                self._reply(query, key, None, WorkerStoppingError())
            elif busy:
                self._reply(query, key, None, WorkerBusyError(self.max_pending))
            elif notify:
                # Before the plan thread may touch the query: one thread at a time uses it.
                self._notify_queued(query, key, ahead)
                self._queue_reserved(_Pending(endpoint, key, query, request_id, flag))
            return
        try:
            body = self._static.get(endpoint) or self.health().model_dump_json().encode()
        except Exception as exc:  # every failure becomes an error reply
            self._reply(query, key, None, exc)
        else:
            self._reply(query, key, body, None)

    def _queue_reserved(self, item: _Pending) -> None:
        """Queue a request already counted in ``_pending``; answer it if the worker stops."""
        with self._lock:
            stopping = self._stopping
            if not stopping:
                self._queue.put(item)
        if stopping:
            self._finish(item, None, WorkerStoppingError())

    def _notify_queued(self, query: zenoh.Query, key: str, ahead: int) -> None:
        """Tell the client its request waits behind ``ahead`` others; never raises.

        Sent before the request is queued, so that it precedes the final reply.
        """
        notice = QueuedReply(ahead=ahead, wait_s=ahead * MAX_TIME_LIMIT_S, worker=self.worker_id)
        try:
            query.reply(
                key, notice.model_dump_json().encode(), encoding=_JSON, attachment=QUEUED_ATTACHMENT
            )
        except Exception:  # the querier may be gone, or the session closed
            LOG.warning("could not send a queue notice on %s", key, exc_info=True)

    def _cancel(self, query: zenoh.Query, key: str) -> None:
        """Set the cancel flag of the request a client gave up on; answer what was done."""
        try:
            body = _capped_payload(query, "cancel")
            request = CancelRequest.model_validate_json(body)
            cancelled = self._cancels.cancel(request.request, request.reason)
            if cancelled:
                LOG.info("request %s cancelled: %s", request.request, request.reason)
            reply = CancelReply(request=request.request, cancelled=cancelled, worker=self.worker_id)
        except Exception as exc:  # every failure becomes an error reply
            self._reply(query, key, None, exc)
        else:
            self._reply(query, key, reply.model_dump_json().encode(), None)

    def _on_client_token(self, sample: zenoh.Sample) -> None:
        """Liveliness callback: a client's token appeared, or disappeared; never raises.

        When it disappears, every request of that client held here (queued or planning) is
        cancelled: nobody waits for their replies any more.
        """
        try:
            client_id = self.keys.client_of_token(str(sample.key_expr))
            if client_id is None:
                return
            if sample.kind == zenoh.SampleKind.PUT:
                self._cancels.client_back(client_id)
                return
            self.streams.client_gone(client_id)
            cancelled = self._cancels.client_gone(client_id, f"the client {client_id} went away")
            if cancelled:
                LOG.info(
                    "the client %s went away: cancelled request(s) %s",
                    client_id,
                    ", ".join(cancelled),
                )
        except Exception:  # a callback that raises would only log inside zenoh
            LOG.warning("could not follow a client's token", exc_info=True)

    def _filter(self, query: zenoh.Query, key: str) -> None:
        """Answer a filter query at once, in zenoh's callback (a filter takes well under 1 ms)."""
        try:
            body = _capped_payload(query, "filter")
            answer = self.filters.answer_json(body)
        except Exception as exc:  # every failure becomes an error reply
            self._reply(query, key, None, exc)
        else:
            self._reply(query, key, answer, None)

    def _open_stream(self, query: zenoh.Query, key: str) -> None:
        """Hand a stream's opening to the stream hub, which answers the query."""
        try:
            body = _capped_payload(query, "stream")
            attachment = query.attachment
            tag = parse_attachment(attachment.to_bytes() if attachment else None)
            if self._stopping:
                raise WorkerStoppingError()
        except Exception as exc:  # every failure becomes an error reply
            self._reply(query, key, None, exc)
        else:
            self.streams.request_open(query, key, body, tag[1] if tag is not None else None)

    def _follow_worlds(self, session: zenoh.Session) -> None:
        """Follow the shared worlds' puts and deletes, learn the ones held, answer gets.

        The subscriber comes first, then a get of the other workers' copies (so that no put
        is missed in between), then this worker's own queryable.
        """
        self._world_entities.append(session.declare_subscriber(self.keys.worlds, self._on_world))
        replies = session.get(
            self.keys.worlds,
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=WORLD_SYNC_TIMEOUT_S,
        )
        for reply in replies:
            if reply.ok is not None:
                self._take_world_copy(reply.ok.payload.to_bytes())
        self._world_entities.append(
            session.declare_queryable(self.keys.worlds, self._on_world_query, complete=False)
        )

    def _take_world_copy(self, body: bytes) -> None:
        """Take another worker's copy of a shared world, if newer; never raises."""
        try:
            copy = SharedWorldReply.model_validate_json(body)
            document = SharedWorldDocument(version=copy.world_version.version, world=copy.world)
            self.worlds.take(copy.world_version.name, document)
        except Exception:  # a copy that cannot be read is left out
            LOG.warning("ignoring a shared world copy that cannot be read", exc_info=True)

    def _on_world(self, sample: zenoh.Sample) -> None:
        """A shared world was put or deleted; never raises."""
        name = self.keys.world_of_key(str(sample.key_expr))
        try:
            if name is None:
                return
            if sample.kind == zenoh.SampleKind.DELETE:
                if self.worlds.remove(name) is not None:
                    LOG.info("shared world %s deleted", name)
                return
            entry = self.worlds.offer(name, sample.payload.to_bytes())
            if entry is not None:
                LOG.info("shared world %s is now version %d", name, entry.version)
        except Exception as exc:  # a put that cannot be used is left out
            LOG.warning("shared world %s not taken: %s", name, exc)

    def _on_world_query(self, query: zenoh.Query) -> None:
        """Answer this worker's copy of every shared world the query's key matches."""
        try:
            asked = zenoh.KeyExpr(str(query.key_expr))
            for entry in self.worlds.entries():
                key = self.keys.world(entry.name)
                if asked.intersects(zenoh.KeyExpr(key)):
                    copy = SharedWorldReply(
                        world_version=entry.stamp, world=entry.spec, worker=self.worker_id
                    )
                    query.reply(key, copy.model_dump_json().encode(), encoding=_JSON)
        except Exception:  # the querier may be gone, or the session closed
            LOG.warning("could not answer a shared world query", exc_info=True)
        finally:
            query.drop()  # type: ignore[no-untyped-call]

    def _echo(self, query: zenoh.Query, key: str) -> None:
        """Reply with the query's payload and encoding, unchanged; ``too_large`` above the cap."""
        try:
            body = _capped_payload(query, "echo")
        except Exception as exc:  # every failure becomes an error reply
            self._reply(query, key, None, exc)
        else:
            self._reply(query, key, body, None, query.encoding)

    def _moveit_plan(self, payload: bytes, cancel: CancelFlag) -> MoveItPlanReply:
        """Answer a ``moveit/plan`` request; a scene diff naming a shared world puts it."""
        return moveit_plan(self.executor, payload, cancel, self._put_world)

    def _put_world(self, name: str, spec: WorldSpec) -> SharedWorld:
        """Take the next version of shared world ``name`` and put it for the other workers.

        Raises:
            RequestError: The world could not be taken (e.g. the cap of shared worlds).
        """
        entry, document = self.worlds.take_next(name, spec)
        if self._session is not None:
            self._session.put(
                self.keys.world(name), document.model_dump_json().encode(), encoding=_JSON
            )
        return entry

    def _plan_loop(self) -> None:
        while (item := self._queue.get()) is not None:
            self._plan_one(item)
        while True:
            try:
                rest = self._queue.get_nowait()
            except queue.Empty:
                return
            if rest is not None:
                self._finish(rest, None, WorkerStoppingError())

    def _plan_one(self, item: _Pending) -> None:
        try:
            if self._stopping:
                raise WorkerStoppingError()
            payload = item.query.payload
            body = payload.to_bytes() if payload is not None else b""
            if item.endpoint is Endpoint.PLAN:
                response: BaseModel = self.executor.plan(
                    body, item.cancel, partial(self._progress, item)
                )
            else:
                response = self._planned[item.endpoint](body, item.cancel)
            answer = response.model_dump_json().encode()
        except Exception as exc:  # every failure becomes an error reply
            self._finish(item, None, exc)
        else:
            self._finish(item, answer, None)

    def _progress(self, item: _Pending, reply: ProgressReply) -> None:
        """An intermediate reply to ``item``'s query (the query stays open for the final one).

        Raises:
            Exception: The reply could not be sent (the reporting then ends).
        """
        item.query.reply(
            item.key,
            reply.model_dump_json().encode(),
            encoding=_JSON,
            attachment=PROGRESS_ATTACHMENT,
        )

    def _finish(self, item: _Pending, body: bytes | None, exc: BaseException | None) -> None:
        self._cancels.withdraw(item.request_id)
        if item.cancel.is_set:
            # Nobody waits for this reply any more; it is sent all the same (zenoh drops it).
            LOG.info("%s: answered cancelled request %s", item.key, item.request_id)
        # Counted before the reply leaves, so that a client's next health query sees it.
        with self._lock:
            self._pending -= 1
            if body is not None:
                self._answered += 1
            else:
                self._rejected += 1
        if not self._reply(item.query, item.key, body, exc) and body is not None:
            with self._lock:
                self._answered -= 1
                self._rejected += 1

    def _reply(
        self,
        query: zenoh.Query,
        key: str,
        body: bytes | None,
        exc: BaseException | None,
        encoding: zenoh.Encoding | None = _JSON,
    ) -> bool:
        """Send ``body``, or the error reply of ``exc``, and release the query.

        Args:
            query: The query to answer.
            key: The key it was received on (the reply's key).
            body: The reply's payload, or ``None`` for the error reply of ``exc``.
            exc: Why the query failed, when ``body`` is ``None``.
            encoding: The encoding of ``body`` (JSON unless told; error replies are JSON).

        Returns:
            Whether a reply was sent.
        """
        try:
            if body is not None:
                query.reply(key, body, encoding=encoding)
            else:
                error = error_reply(exc or RuntimeError("no reply"), self.worker_id)
                LOG.info("%s: %s %s", key, error.error.code.value, error.error.message)
                query.reply_err(error.model_dump_json().encode(), encoding=_JSON)
            return True
        except Exception:  # the querier may be gone, or the session closed
            LOG.warning("could not reply on %s", key, exc_info=True)
            return False
        finally:
            query.drop()  # type: ignore[no-untyped-call]


def _watch_parent(parent: int, stop: StopRequest) -> None:
    """Ask for ``stop`` when the process that started this one has exited."""
    while not stop.wait(PARENT_POLL_S):
        if os.getppid() != parent:
            LOG.warning("supervisor %d is gone; stopping", parent)
            stop.request()


def run_worker(
    settings: SessionSettings,
    prefix: str,
    on_ready: Callable[[str], None],
    stop: StopRequest | threading.Event,
    allow_urdf: Sequence[str] = (),
    scenes: PageLimits | None = None,
) -> int:
    """Serve until ``stop`` is set.

    Args:
        settings: How to open the zenoh session.
        prefix: Key prefix of the service.
        on_ready: Called with the worker id once the worker answers queries.
        stop: Set to stop the worker (a :class:`StopRequest` handling the signals in a
            worker process: the main thread's wait then wakes whichever thread takes them).
        allow_urdf: Folders whose URDF files requests may use.
        scenes: How long and how many pages of plans drawn for ``visualize`` are kept
            (:class:`viewer.scene_pages.PageLimits`'s defaults if omitted).

    Returns:
        The exit code: 0 after a clean stop, 1 if the worker could not start.
    """
    try:
        executor = PlanExecutor(
            new_worker_id(), WorkerView(limits=scenes), urdf=UrdfAccess.create(allow_urdf)
        )
        worker = Worker(settings, Keys(prefix), executor)
        worker.start()
        # The robots, worlds and modules loaded so far live as long as the process: leave
        # them out of the garbage collector's full passes, which then only walk new objects.
        gc.freeze()
    except SessionOpenError as exc:
        LOG.error("worker could not start: %s", exc)
        return 1
    except Exception:
        LOG.exception("worker could not start")
        return 1
    try:
        on_ready(worker.worker_id)
        stop.wait()
    finally:
        worker.stop()
        # Frozen objects are never collected, not even at exit: give them back, so that the
        # interpreter's shutdown frees the extension modules' objects (nanobind reports the
        # ones that outlive it).
        gc.unfreeze()
    return 0


def _announce(worker_id: str) -> None:
    print(READY_LINE, worker_id, flush=True)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of a worker process (``python -m service.worker``) started by the service.

    It serves until SIGTERM, SIGINT (any number of them, e.g. Ctrl-C's and then the
    supervisor's SIGTERM) or the exit of the process that started it, and writes
    :data:`READY_LINE` and its id on its standard output once it answers queries.
    """
    parser = argparse.ArgumentParser(prog="python -m service.worker")
    parser.add_argument("--settings", required=True, help="SessionSettings as JSON")
    parser.add_argument("--prefix", required=True)
    parser.add_argument("--log-level", default="INFO")
    parser.add_argument(ALLOW_OPTION, action="append", default=[], metavar="DIR", dest="allow_urdf")
    parser.add_argument(SCENE_TTL_OPTION, type=float, default=DEFAULT_TTL_S, dest="scene_ttl")
    parser.add_argument(MAX_SCENES_OPTION, type=int, default=DEFAULT_MAX_PAGES, dest="max_scenes")
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=args.log_level,
        stream=sys.stderr,
        format=f"%(asctime)s worker[{os.getpid()}] %(levelname)s %(message)s",
    )
    stop = StopRequest()
    settings = SessionSettings.from_json(args.settings)
    with stop.handling_signals():
        threading.Thread(target=_watch_parent, args=(os.getppid(), stop), daemon=True).start()
        scenes = PageLimits(args.scene_ttl, args.max_scenes)
        return run_worker(settings, args.prefix, _announce, stop, args.allow_urdf, scenes)


if __name__ == "__main__":
    sys.exit(main())
