"""``FilterStream``: a control loop's side of a safety-filter stream, with its own watchdog.

Example::

    with PlanClient("tcp/127.0.0.1:7447") as client:
        with client.open_stream({"robot": "panda", "world": "cell"}) as stream:
            while running:
                command = stream.step(q, qdot_ref=wanted)  # waits for this state's command
                send_to_robot(command.qdot)  # zero when late, lost or stopped

The stream stamps every state with its clock (``time.monotonic`` unless told); the worker's
command is valid until that time plus the stream's watchdog. :meth:`FilterStream.command`
gives the newest command while it is valid, else zero velocity: the same watchdog on the
client's side. The worker's liveliness token is followed: when it disappears (the worker
stopped, was killed or lost its host), the stream reports the worker lost and gives zero
velocity from then on.
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Final

import zenoh
from pydantic import ValidationError

from service.filter_protocol import StreamCommand, StreamOpened
from service.keys import Keys
from service.protocol import JSON_ENCODING

if TYPE_CHECKING:  # numpy loads with the first command, not with the client
    import numpy as np
    from numpy.typing import ArrayLike, NDArray

    FloatArray = NDArray[np.float64]

LOG = logging.getLogger(__name__)

_JSON: Final = zenoh.Encoding(JSON_ENCODING)
ENDED: Final = frozenset({"stopped", "closed"})
"""Command statuses after which the worker sends no more commands."""
KEPT_COMMANDS: Final = 256
"""Most commands kept for :meth:`FilterStream.wait` (the oldest go first): a loop that only
sends and reads :meth:`FilterStream.command` does not pile them up."""


@dataclass(frozen=True)
class SafeCommand:
    """What a control loop may send to the robot now.

    Attributes:
        qdot: Joint velocity [rad/s] or [m/s]: the worker's command, or zero.
        status: The command's status (``ok``, ``modified``, ``infeasible``, ``error``,
            ``stopped``, ``closed``), or ``late`` (no valid command: zero velocity) or
            ``lost`` (the worker is gone: zero velocity).
        seq: The state the command answers (``None`` when there is none).
        reason: One sentence on it.
        command: The worker's command it comes from, if any.
    """

    qdot: FloatArray
    status: str
    seq: int | None
    reason: str
    command: StreamCommand | None = None

    @property
    def moving(self) -> bool:
        """Whether the velocity is the worker's answer (not a zero stand-in)."""
        return self.status in ("ok", "modified")


class FilterStream:
    """The client side of one open filter stream.

    Args:
        session: The client's zenoh session.
        keys: The service's keys.
        opened: The worker's answer to the opening.
        clock: The clock that stamps the states [s].
        on_lost: Called once (from zenoh's thread) when the worker's token disappears.
        on_command: Called (from zenoh's thread) with every command and its arrival time on
            ``clock``, for loops that are driven by the commands' arrival.
    """

    def __init__(
        self,
        session: zenoh.Session,
        keys: Keys,
        opened: StreamOpened,
        *,
        clock: Callable[[], float] = time.monotonic,
        on_lost: Callable[[], None] | None = None,
        on_command: Callable[[StreamCommand, float], None] | None = None,
    ) -> None:
        self.opened = opened
        self.clock = clock
        self.on_lost = on_lost
        self.on_command = on_command
        self.nv = len(opened.joint_names)
        self._changed = threading.Condition()
        self._latest: StreamCommand | None = None
        self._answered: dict[int, StreamCommand] = {}
        self._seq = -1
        self._lost_at: float | None = None
        self._ended: StreamCommand | None = None
        self._publisher = session.declare_publisher(opened.state_key, encoding=_JSON)
        self._commands = session.declare_subscriber(opened.command_key, self._on_command)
        self._token = session.liveliness().declare_subscriber(
            keys.token(opened.worker), self._on_token
        )
        self._closed = False

    def __enter__(self) -> FilterStream:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    @property
    def worker(self) -> str:
        """The worker that filters this stream."""
        return self.opened.worker

    @property
    def lost_at(self) -> float | None:
        """When the worker was seen gone (on :attr:`clock`), or ``None``."""
        with self._changed:
            return self._lost_at

    @property
    def ended(self) -> StreamCommand | None:
        """The worker's last command (``stopped`` or ``closed``), once it came."""
        with self._changed:
            return self._ended

    def send(
        self,
        q: ArrayLike,
        *,
        qdot_ref: ArrayLike | None = None,
        tool_velocity: ArrayLike | None = None,
        seq: int | None = None,
    ) -> int:
        """Put one state: the configuration and the wanted velocity; its sequence number.

        Args:
            q: Configuration, one value per joint.
            qdot_ref: Wanted joint velocity (or ``tool_velocity``).
            tool_velocity: Wanted tool velocity, 3 or 6 values.
            seq: Sequence number; one more than the last if omitted.
        """
        with self._changed:
            self._seq = self._seq + 1 if seq is None else seq
            number = self._seq
        state: dict[str, object] = {"seq": number, "time": self.clock(), "q": _values(q)}
        if qdot_ref is not None:
            state["qdot_ref"] = _values(qdot_ref)
        if tool_velocity is not None:
            state["tool_velocity"] = _values(tool_velocity)
        self._publisher.put(json.dumps(state).encode())
        return number

    def put_raw(self, payload: bytes) -> None:
        """Put a state's payload as it is (e.g. to see how the worker answers a bad one)."""
        self._publisher.put(payload)

    def command(self, now: float | None = None) -> SafeCommand:
        """The velocity to send now: the newest command while valid, else zero."""
        now = self.clock() if now is None else now
        with self._changed:
            return self._safe(self._latest, now)

    def wait(self, seq: int, timeout: float) -> SafeCommand:
        """The command of state ``seq``, once it came, within ``timeout`` [s]; else zero.

        Returns at once, with zero velocity, if the worker is lost or the stream ended.
        """
        deadline = time.monotonic() + timeout
        with self._changed:
            while (
                seq not in self._answered
                and self._lost_at is None
                and self._ended is None
                and (left := deadline - time.monotonic()) > 0
            ):
                self._changed.wait(left)
            found = self._answered.pop(seq, None)
            for old in [s for s in self._answered if s < seq]:
                del self._answered[old]
            return self._safe(found if found is not None else self._ended, self.clock())

    def step(
        self,
        q: ArrayLike,
        *,
        qdot_ref: ArrayLike | None = None,
        tool_velocity: ArrayLike | None = None,
        timeout: float | None = None,
    ) -> SafeCommand:
        """Send a state and wait for its command (at most the watchdog unless told)."""
        seq = self.send(q, qdot_ref=qdot_ref, tool_velocity=tool_velocity)
        return self.wait(seq, self.opened.watchdog_s if timeout is None else timeout)

    def close(self) -> None:
        """End the stream (a delete on its state key) and stop following it."""
        if self._closed:
            return
        self._closed = True
        try:
            self._publisher.delete()
        except zenoh.ZError:
            LOG.info("could not close stream %s on its worker", self.opened.stream)
        for entity in (self._publisher, self._commands, self._token):
            with contextlib.suppress(zenoh.ZError):
                entity.undeclare()  # type: ignore[no-untyped-call]

    def _safe(self, command: StreamCommand | None, now: float) -> SafeCommand:
        """``command`` if the loop may use it at ``now``, else zero (the caller holds the lock)."""
        import numpy as np

        zero = np.zeros(self.nv)
        if self._lost_at is not None:
            why = f"the worker {self.opened.worker} is gone: zero velocity"
            return SafeCommand(zero, "lost", None, why)
        if command is None:
            return SafeCommand(zero, "late", None, "no command yet: zero velocity")
        if command.status in ENDED or command.status == "error":
            return SafeCommand(zero, command.status, command.seq, command.reason, command)
        if command.valid_until is None or now > command.valid_until:
            why = f"the newest command (state {command.seq}) is out of date: zero velocity"
            return SafeCommand(zero, "late", command.seq, why, command)
        qdot = np.array(command.qdot, dtype=float)
        return SafeCommand(qdot, command.status, command.seq, command.reason, command)

    def _on_command(self, sample: zenoh.Sample) -> None:
        arrived = self.clock()
        try:
            command = StreamCommand.model_validate_json(sample.payload.to_bytes())
        except ValidationError:
            LOG.warning(
                "ignoring a command of stream %s that is not protocol v1", self.opened.stream
            )
            return
        with self._changed:
            latest = self._latest
            if command.status in ENDED:
                self._ended = self._latest = command
            else:
                if command.seq is not None:
                    self._answered[command.seq] = command
                    while len(self._answered) > KEPT_COMMANDS:
                        del self._answered[next(iter(self._answered))]
                newer = (
                    latest is None
                    or latest.seq is None
                    or command.seq is None
                    or command.seq >= latest.seq
                )
                if newer and (latest is None or latest.status not in ENDED):
                    self._latest = command
            self._changed.notify_all()
        if self.on_command is not None:
            self.on_command(command, arrived)

    def _on_token(self, sample: zenoh.Sample) -> None:
        if sample.kind != zenoh.SampleKind.DELETE:
            return
        with self._changed:
            if self._lost_at is not None:
                return
            self._lost_at = self.clock()
            self._changed.notify_all()
        LOG.warning("the worker %s of stream %s is gone", self.opened.worker, self.opened.stream)
        if self.on_lost is not None:
            self.on_lost()


def _values(values: ArrayLike) -> list[float]:
    """Numbers as a JSON list."""
    import numpy as np

    out: list[float] = np.asarray(values, dtype=float).ravel().tolist()
    return out
