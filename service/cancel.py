"""Cancelling requests a client gave up on: request ids, the cancel message, a worker's flags.

A client names each plan or sweep query with a request id, sent in the query's attachment.
When it gives up on the query (its wait timed out, it was interrupted, or it closed), it sends a
:class:`CancelRequest` to the answering worker's own key ``<prefix>/worker/<id>/cancel``; the
worker sets the request's :class:`planners.CancelFlag` and the plan ends ``cancelled`` at its
next step (a queued one at its first), freeing the worker. A zenoh queryable is not told when
its querier goes away, hence the message.

A client killed outright sends no message. Each client session therefore holds a liveliness
token ``<prefix>/client/<client id>`` and names itself in the attachment too; a worker follows
those tokens and, when one disappears, cancels every request of that client it holds
(:meth:`CancelFlags.client_gone`).

The attachment is ASCII text, in one of three forms:

- ``<request id>:<client id>:queue`` (71 bytes): both ids are :data:`REQUEST_ID_BYTES`
  lowercase hex digits, and the client reads the worker's queue notices
  (:class:`service.protocol.QueuedReply`); what :class:`clients.PlanClient` sends
  (:func:`request_attachment`).
- ``<request id>:<client id>`` (65 bytes): the same without queue notices (what earlier
  clients send; still accepted).
- ``<request id>`` (32 bytes): a request that a cancel message can stop but that no client
  token follows (what the first clients send; still accepted).

Anything else (or no attachment) is a request that no client can cancel.
"""

from __future__ import annotations

import re
import threading
import uuid
from collections import OrderedDict
from typing import TYPE_CHECKING, Final, NamedTuple

from pydantic import ConfigDict, Field

from service.wire import WireModel

if TYPE_CHECKING:
    from planners import CancelFlag

REQUEST_ID_BYTES: Final = 32
"""Length of a request id (and of a client id): 32 lowercase hex digits."""
ATTACHMENT_SEPARATOR: Final = ":"
"""Between the request id and the client id in a query's attachment."""
GONE_CLIENTS_KEPT: Final = 1024
"""How many vanished clients a worker remembers (see :meth:`CancelFlags.client_gone`)."""
QUEUE_NOTICES: Final = "queue"
"""The last part of an attachment whose client reads queue notices."""
_ATTACHMENT: Final = re.compile(r"([0-9a-f]{32})(?::([0-9a-f]{32})(:queue)?)?")
_LONGEST: Final = 2 * REQUEST_ID_BYTES + 2 + len(QUEUE_NOTICES)
"""Length of the longest attachment [bytes]."""


def new_request_id() -> str:
    """A new, unique request id."""
    return uuid.uuid4().hex


def new_client_id() -> str:
    """A new, unique client id (the key of a client's liveliness token)."""
    return uuid.uuid4().hex


class RequestTag(NamedTuple):
    """Who sent a plan or sweep query, from its attachment.

    Attributes:
        request_id: The request's id (what a :class:`CancelRequest` names).
        client_id: The id of the client whose liveliness token follows the request, or
            ``None`` if the attachment names no client.
        queue_notices: Whether the client reads a :class:`service.protocol.QueuedReply`
            before the final reply.
    """

    request_id: str
    client_id: str | None
    queue_notices: bool = False


def request_attachment(
    request_id: str, client_id: str | None = None, *, queue_notices: bool = False
) -> bytes:
    """The attachment of a query: ``<request id>:<client id>[:queue]``, or the request id alone.

    Args:
        request_id: The request's id.
        client_id: The client's id (its liveliness token), if a token follows the request.
        queue_notices: Whether the client reads queue notices (only with a client id).
    """
    if client_id is None:
        return request_id.encode()
    tail = f"{ATTACHMENT_SEPARATOR}{QUEUE_NOTICES}" if queue_notices else ""
    return f"{request_id}{ATTACHMENT_SEPARATOR}{client_id}{tail}".encode()


def parse_attachment(attachment: bytes | None) -> RequestTag | None:
    """The request and client ids of a query's attachment; ``None`` if it has no request id."""
    if attachment is None or len(attachment) > _LONGEST:
        return None
    found = _ATTACHMENT.fullmatch(attachment.decode("ascii", "replace"))
    return RequestTag(found[1], found[2], found[3] is not None) if found else None


def parse_request_id(attachment: bytes | None) -> str | None:
    """The request id of a query's attachment, or ``None`` if it carries none (or another)."""
    tag = parse_attachment(attachment)
    return tag.request_id if tag else None


class CancelRequest(WireModel):
    """A client's request to stop one of its plan or sweep requests."""

    model_config = ConfigDict(extra="forbid")

    request: str = Field(pattern=r"^[0-9a-f]{32}$", description="The request id to cancel.")
    reason: str = Field(
        default="the client cancelled the request",
        max_length=200,
        description="Why, in a few words (the cancelled plan's reason quotes it).",
    )


class CancelReply(WireModel):
    """What a worker did with a :class:`CancelRequest`."""

    request: str = Field(description="The request id.")
    cancelled: bool = Field(
        description="Whether the request was queued or planning here and is now cancelled "
        "(false: unknown here, or already answered)."
    )
    worker: str = Field(description="Id of the worker.")


class CancelFlags:
    """The cancel flags of a worker's requests in progress (queued or planning), by id.

    Each request may belong to a client (its attachment's client id): when that client's
    liveliness token disappears, :meth:`client_gone` cancels all of its requests. A request of
    a client already gone (its query overtaken by the token's disappearance) is cancelled as it
    registers; the client's token appearing again (:meth:`client_back`) ends that.

    Thread-safe: the zenoh callbacks register and cancel, the plan thread withdraws.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._flags: dict[str, CancelFlag] = {}
        self._by_client: dict[str, set[str]] = {}
        self._owner: dict[str, str] = {}
        self._gone: OrderedDict[str, str] = OrderedDict()

    def register(self, request_id: str | None, client_id: str | None = None) -> CancelFlag:
        """A new flag for a request; one that no client can cancel if it has no id.

        Args:
            request_id: The request's id, if its attachment had one.
            client_id: The client it belongs to, if its attachment named one.
        """
        from planners import CancelFlag

        flag = CancelFlag()
        if request_id is None:
            return flag
        with self._lock:
            self._flags[request_id] = flag
            if client_id is not None:
                self._owner[request_id] = client_id
                self._by_client.setdefault(client_id, set()).add(request_id)
                gone = self._gone.get(client_id)
                if gone is not None:
                    flag.set(gone)
        return flag

    def withdraw(self, request_id: str | None) -> None:
        """Forget a request once it is answered."""
        if request_id is None:
            return
        with self._lock:
            self._flags.pop(request_id, None)
            client_id = self._owner.pop(request_id, None)
            if client_id is not None:
                requests = self._by_client.get(client_id, set())
                requests.discard(request_id)
                if not requests:
                    self._by_client.pop(client_id, None)

    def cancel(self, request_id: str, reason: str) -> bool:
        """Set the flag of ``request_id``; whether it was in progress here."""
        with self._lock:
            flag = self._flags.get(request_id)
        if flag is None:
            return False
        flag.set(reason)
        return True

    def client_gone(self, client_id: str, reason: str) -> list[str]:
        """Cancel every request of ``client_id`` held here, and those it may still send.

        Args:
            client_id: The client whose liveliness token disappeared.
            reason: Why (the cancelled plans' reason quotes it).

        Returns:
            The ids of the requests cancelled, sorted.
        """
        with self._lock:
            self._gone[client_id] = reason
            self._gone.move_to_end(client_id)
            while len(self._gone) > GONE_CLIENTS_KEPT:
                self._gone.popitem(last=False)
            found = sorted(self._by_client.get(client_id, ()))
            flags = [self._flags[r] for r in found if r in self._flags]
        for flag in flags:
            if not flag.is_set:  # a cancel message's reason stays
                flag.set(reason)
        return found

    def client_back(self, client_id: str) -> None:
        """The token of ``client_id`` is live (again): its new requests are not cancelled."""
        with self._lock:
            self._gone.pop(client_id, None)

    def cancelled(self) -> int:
        """How many of the requests held are cancelled (they end at their next step)."""
        with self._lock:
            return sum(flag.is_set for flag in self._flags.values())

    def __len__(self) -> int:
        with self._lock:
            return len(self._flags)
