"""Cancelling requests a client gave up on: request ids, the cancel message, a worker's flags.

A client names each plan or sweep query with a request id, sent as the query's attachment
(:data:`REQUEST_ID_BYTES` hex digits). When it gives up on the query (its wait timed out, it
was interrupted, or it closed), it sends a :class:`CancelRequest` to the answering worker's own
key ``<prefix>/worker/<id>/cancel``; the worker sets the request's :class:`planners.CancelFlag`
and the plan ends ``cancelled`` at its next step (a queued one at its first), freeing the
worker. A zenoh queryable is not told when its querier goes away, hence the message.
"""

from __future__ import annotations

import re
import threading
import uuid
from typing import Final

from pydantic import BaseModel, ConfigDict, Field

from planners import CancelFlag

REQUEST_ID_BYTES: Final = 32
"""Length of a request id: 32 lowercase hex digits."""
_REQUEST_ID: Final = re.compile(r"[0-9a-f]{32}")


def new_request_id() -> str:
    """A new, unique request id."""
    return uuid.uuid4().hex


def parse_request_id(attachment: bytes | None) -> str | None:
    """The request id of a query's attachment, or ``None`` if it carries none (or another)."""
    if attachment is None or len(attachment) != REQUEST_ID_BYTES:
        return None
    text = attachment.decode("ascii", "replace")
    return text if _REQUEST_ID.fullmatch(text) else None


class CancelRequest(BaseModel):
    """A client's request to stop one of its plan or sweep requests."""

    model_config = ConfigDict(extra="forbid")

    request: str = Field(pattern=r"^[0-9a-f]{32}$", description="The request id to cancel.")
    reason: str = Field(
        default="the client cancelled the request",
        max_length=200,
        description="Why, in a few words (the cancelled plan's reason quotes it).",
    )


class CancelReply(BaseModel):
    """What a worker did with a :class:`CancelRequest`."""

    request: str = Field(description="The request id.")
    cancelled: bool = Field(
        description="Whether the request was queued or planning here and is now cancelled "
        "(false: unknown here, or already answered)."
    )
    worker: str = Field(description="Id of the worker.")


class CancelFlags:
    """The cancel flags of a worker's requests in progress (queued or planning), by id.

    Thread-safe: the zenoh callbacks register and cancel, the plan thread withdraws.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._flags: dict[str, CancelFlag] = {}

    def register(self, request_id: str | None) -> CancelFlag:
        """A new flag for a request; one that no client can cancel if it has no id."""
        flag = CancelFlag()
        if request_id is not None:
            with self._lock:
                self._flags[request_id] = flag
        return flag

    def withdraw(self, request_id: str | None) -> None:
        """Forget a request once it is answered."""
        if request_id is not None:
            with self._lock:
                self._flags.pop(request_id, None)

    def cancel(self, request_id: str, reason: str) -> bool:
        """Set the flag of ``request_id``; whether it was in progress here."""
        with self._lock:
            flag = self._flags.get(request_id)
        if flag is None:
            return False
        flag.set(reason)
        return True

    def __len__(self) -> int:
        with self._lock:
            return len(self._flags)
