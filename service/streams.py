"""Filter streams: a control loop's states in, the safety filter's commands out, with a watchdog.

A client opens a stream with a query on ``<prefix>/worker/<id>/stream`` (a
:class:`service.filter_protocol.StreamOpenRequest`); the worker answers the keys. The client
then puts :class:`~service.filter_protocol.StreamState` messages on ``…/stream/<sid>/state``
and the worker puts one :class:`~service.filter_protocol.StreamCommand` per state on
``…/stream/<sid>/command``, stamped with the state's ``seq`` and ``valid_until`` (the state's
``time`` plus the stream's ``validity_s``, its watchdog unless told). A state that cannot be
used gets an ``error`` command (zero velocity, coded error) and the stream goes on.

The stream ends with a last command: ``stopped`` when no state came for longer than its
watchdog; ``closed`` (code ``stream_closed``) when the client deletes the state key, its
client's liveliness token disappears or the worker stops; ``closed`` with code
``world_deleted`` when its shared world is deleted. When a stream's shared world is updated,
the next states are filtered in the new version, which their commands name.

States are answered in zenoh's callback, under the filter engine's lock; one hub thread
declares and undeclares the streams' subscribers and publishers and runs the watchdogs.
"""

from __future__ import annotations

import logging
import queue
import threading
import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Final

import zenoh

from service.errors import RequestError, WorkerBusyError, error_detail
from service.filter_protocol import (
    MAX_STREAMS,
    StreamCommand,
    StreamOpened,
    StreamOpenRequest,
    StreamState,
)
from service.filtering import BuiltFilter, FilterEngine, answer_fields
from service.keys import Keys
from service.planning import parse_message
from service.protocol import JSON_ENCODING, ErrorCode
from service.worlds import SharedWorld, WorldDeletedError

LOG = logging.getLogger(__name__)

IDLE_WAKE_S: Final = 0.5
"""How often the hub thread wakes without any stream [s]."""
_JSON: Final = zenoh.Encoding(JSON_ENCODING)


class StreamClosedError(RequestError):
    """Why a stream ended, other than its watchdog or a deleted world."""

    code = ErrorCode.STREAM_CLOSED


@dataclass
class _Stream:
    """One open stream (mutable: its filter and last state change)."""

    id: str
    client: str | None
    request: StreamOpenRequest
    built: BuiltFilter
    state_key: str
    command_key: str
    publisher: zenoh.Publisher
    last_state: float
    subscriber: zenoh.Subscriber[None] | None = None
    last_seq: int | None = None
    stale: bool = False
    closed: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def world_name(self) -> str | None:
        """The shared world's name it filters in, if any."""
        return self.built.shared.name if self.built.shared is not None else None


@dataclass(frozen=True)
class _Open:
    """A stream to open: the query to answer, its payload and its client."""

    query: zenoh.Query
    key: str
    payload: bytes
    client: str | None


@dataclass(frozen=True)
class _Close:
    """A stream to close with a last command."""

    stream: _Stream
    status: str
    reason: str
    error: BaseException | None


@dataclass(frozen=True)
class _Wake:
    """A wake-up of the hub thread without a task: a watchdog may have passed."""


class StreamHub:
    """The filter streams of one worker.

    Args:
        keys: The service's keys.
        worker_id: The worker's id.
        engine: Answers the states (its lock is held while one is).
        reply: Answers a query with a body or an error (the worker's one reply path).
    """

    def __init__(
        self,
        keys: Keys,
        worker_id: str,
        engine: FilterEngine,
        reply: Callable[[zenoh.Query, str, bytes | None, BaseException | None], bool],
    ) -> None:
        self.keys = keys
        self.worker_id = worker_id
        self.engine = engine
        self._reply = reply
        self._session: zenoh.Session | None = None
        self._lock = threading.Lock()
        self._streams: dict[str, _Stream] = {}
        self._tasks: queue.SimpleQueue[_Open | _Close | _Wake | None] = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=f"streams-{worker_id}", daemon=True)

    def start(self, session: zenoh.Session) -> None:
        """Start the hub thread on ``session``."""
        self._session = session
        self._thread.start()

    def stop(self) -> None:
        """Close every stream (``closed``: the worker is stopping) and end the thread."""
        with self._lock:
            streams = list(self._streams.values())
        for stream in streams:
            self._close(stream, "closed", "the worker is stopping", StreamClosedError(
                "the worker is stopping; open a new stream on another worker"
            ))  # fmt: skip
        self._tasks.put(None)
        if self._thread.is_alive():
            self._thread.join(5.0)

    @property
    def count(self) -> int:
        """Open streams."""
        with self._lock:
            return len(self._streams)

    def request_open(
        self, query: zenoh.Query, key: str, payload: bytes, client: str | None
    ) -> None:
        """Queue the opening of a stream; the hub thread answers ``query``."""
        self._tasks.put(_Open(query, key, payload, client))

    def client_gone(self, client: str) -> None:
        """Close the streams of a client whose liveliness token disappeared."""
        why = f"the client {client} went away"
        for stream in self._matching(lambda s: s.client == client):
            self._close(stream, "closed", why, StreamClosedError(why))

    def world_changed(self, name: str, entry: SharedWorld | None) -> None:
        """A shared world was updated (the next states use it) or deleted (its streams end)."""
        for stream in self._matching(lambda s: s.world_name == name):
            if entry is None:
                error = WorldDeletedError(name)
                self._close(stream, "closed", str(error), error)
            else:
                stream.stale = True

    def _matching(self, keep: Callable[[_Stream], bool]) -> list[_Stream]:
        with self._lock:
            return [s for s in self._streams.values() if keep(s)]

    # The hub thread ----------------------------------------------------------------------------

    def _run(self) -> None:
        while True:
            try:
                task = self._tasks.get(timeout=self._next_wake())
            except queue.Empty:
                task = _Wake()
            if task is None:
                break
            try:
                if isinstance(task, _Open):
                    self._open(task)
                elif isinstance(task, _Close):
                    self._finish(task)
                self._watchdogs()
            except Exception:  # the hub thread must survive whatever a stream does
                LOG.warning("filter stream task failed", exc_info=True)
        with self._lock:
            left = list(self._streams.values())
            self._streams.clear()
        for stream in left:
            self._undeclare(stream)

    def _next_wake(self) -> float:
        """Seconds until the nearest watchdog deadline."""
        now = time.monotonic()
        with self._lock:
            deadlines = [
                s.last_state + s.request.watchdog_s for s in self._streams.values() if not s.closed
            ]
        if not deadlines:
            return IDLE_WAKE_S
        return max(min(deadlines) - now, 0.0) + 1e-4

    def _watchdogs(self) -> None:
        now = time.monotonic()
        for stream in self._matching(lambda s: not s.closed):
            quiet = now - stream.last_state
            if quiet > stream.request.watchdog_s:
                why = (
                    f"no state for {quiet * 1e3:.0f} ms, longer than the watchdog of "
                    f"{stream.request.watchdog_s * 1e3:.0f} ms: zero velocity, stream closed"
                )
                self._close(stream, "stopped", why, None)

    def _open(self, task: _Open) -> None:
        try:
            opened = self._declare(task)
        except Exception as exc:  # every failure becomes the query's error reply
            self._reply(task.query, task.key, None, exc)
        else:
            self._reply(task.query, task.key, opened.model_dump_json().encode(), None)

    def _declare(self, task: _Open) -> StreamOpened:
        request = parse_message(task.payload, StreamOpenRequest)
        with self.engine.lock:
            built = self.engine.filter_for(request)
        if self.count >= MAX_STREAMS:
            raise WorkerBusyError(MAX_STREAMS)
        session = self._session
        if session is None:
            raise StreamClosedError("the worker is not serving yet")
        sid = uuid.uuid4().hex[:12]
        state_key = self.keys.stream_state(self.worker_id, sid)
        command_key = self.keys.stream_command(self.worker_id, sid)
        stream = _Stream(
            sid, task.client, request, built, state_key, command_key,
            session.declare_publisher(command_key, encoding=_JSON), time.monotonic(),
        )  # fmt: skip
        stream.subscriber = session.declare_subscriber(
            state_key, lambda sample: self._on_state(stream, sample)
        )
        with self._lock:
            self._streams[sid] = stream
        robot = built.filter.robot
        LOG.info(
            "filter stream %s opened (%s, watchdog %g s)", sid, built.robot, request.watchdog_s
        )
        return StreamOpened(
            id=request.id,
            stream=sid,
            state_key=state_key,
            command_key=command_key,
            watchdog_s=request.watchdog_s,
            validity_s=request.command_validity,
            robot=built.robot,
            joint_names=robot.joint_names,
            margin=built.filter.margin,
            world_version=None if built.shared is None else built.shared.stamp,
            worker=self.worker_id,
        )

    def _close(
        self, stream: _Stream, status: str, reason: str, error: BaseException | None
    ) -> None:
        """Mark ``stream`` closed at once (its states are ignored) and queue its last command."""
        with stream.lock:
            if stream.closed:
                return
            stream.closed = True
        self._tasks.put(_Close(stream, status, reason, error))

    def _finish(self, task: _Close) -> None:
        stream = task.stream
        command = StreamCommand(
            status=task.status,  # type: ignore[arg-type]
            qdot=[0.0] * stream.built.filter.robot.nv,
            reason=task.reason,
            stream=stream.id,
            seq=stream.last_seq,
            valid_until=None,
            error=None if task.error is None else error_detail(task.error),
            world_version=None if stream.built.shared is None else stream.built.shared.stamp,
            worker=self.worker_id,
        )
        try:
            stream.publisher.put(command.model_dump_json().encode())
        except zenoh.ZError:
            LOG.info("could not send the last command of stream %s", stream.id)
        with self._lock:
            self._streams.pop(stream.id, None)
        self._undeclare(stream)
        LOG.info("filter stream %s %s: %s", stream.id, task.status, task.reason)

    @staticmethod
    def _undeclare(stream: _Stream) -> None:
        for entity in (stream.subscriber, stream.publisher):
            try:
                if entity is not None:
                    entity.undeclare()  # type: ignore[no-untyped-call]
            except zenoh.ZError:
                pass
        stream.subscriber = None

    # zenoh's callback ----------------------------------------------------------------------------

    def _on_state(self, stream: _Stream, sample: zenoh.Sample) -> None:
        """Answer one state of ``stream``; never raises."""
        try:
            if stream.closed:
                return
            stream.last_state = time.monotonic()
            if sample.kind == zenoh.SampleKind.DELETE:
                why = "the client closed the stream"
                self._close(stream, "closed", why, StreamClosedError(why))
                return
            command = self._command(stream, sample.payload.to_bytes())
            with stream.lock:
                if not stream.closed:
                    stream.publisher.put(command)
        except Exception:  # a callback that raises would only log inside zenoh
            LOG.warning("filter stream %s: state not answered", stream.id, exc_info=True)

    def _command(self, stream: _Stream, body: bytes) -> bytes:
        """The command of one state's payload: the filter's answer, or an ``error`` command."""
        began = time.perf_counter()
        seq: int | None = None
        try:
            state = parse_message(body, StreamState)
            seq = state.seq
            with self.engine.lock:
                if stream.stale:
                    stream.built = self.engine.filter_for(stream.request)
                    stream.stale = False
                built = stream.built
                result = self.engine.compute(built, state)
            stream.last_seq = seq
            clock = state.time if state.time is not None else time.time()
            return (
                StreamCommand.model_construct(
                    **answer_fields(result, built),
                    stream=stream.id,
                    seq=seq,
                    valid_until=clock + stream.request.command_validity,
                    filter_time_s=time.perf_counter() - began,
                    worker=self.worker_id,
                )
                .model_dump_json()
                .encode()
            )
        except Exception as exc:  # a bad state gets a coded error; the stream goes on
            detail = error_detail(exc)
            return (
                StreamCommand(
                    status="error",
                    qdot=[0.0] * stream.built.filter.robot.nv,
                    reason=detail.message,
                    stream=stream.id,
                    seq=seq,
                    valid_until=None,
                    filter_time_s=time.perf_counter() - began,
                    error=detail,
                    worker=self.worker_id,
                )
                .model_dump_json()
                .encode()
            )
