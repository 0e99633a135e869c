"""Helpers of the reliability and security tests: raw zenoh queries and reply comparisons."""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import zenoh

from service.errors import error_detail
from service.planning import PlanExecutor
from service.protocol import JSON_ENCODING, ErrorDetail, ErrorReply, PlanResponse
from service.session import SessionSettings

VOLATILE_FIELDS: dict[str, Any] = {
    "worker": True,
    "planning_time_s": True,
    "trajectory": {"timing_s"},
}
"""Fields of a plan reply that differ between two computations of the same plan (wall times)."""


@dataclass(frozen=True)
class RawReply:
    """One zenoh reply: its payload, and whether it was an error reply."""

    payload: bytes
    is_error: bool


@contextmanager
def client_session(endpoint: str) -> Iterator[zenoh.Session]:
    """A zenoh client session connected to ``endpoint`` (multicast scouting off)."""
    session = zenoh.open(SessionSettings.for_client(connect=(endpoint,)).config())
    try:
        yield session
    finally:
        session.close()  # type: ignore[no-untyped-call]


def ask(
    session: zenoh.Session,
    key: str,
    payload: bytes,
    timeout: float,
    target: zenoh.QueryTarget = zenoh.QueryTarget.BEST_MATCHING,
) -> list[RawReply]:
    """Every reply to one query of ``key`` with ``payload``, received within ``timeout`` [s]."""
    replies = session.get(
        key,
        payload=payload or None,
        encoding=zenoh.Encoding(JSON_ENCODING),
        timeout=timeout,
        target=target,
        consolidation=zenoh.ConsolidationMode.NONE,
    )
    found = []
    for reply in replies:
        if reply.ok is not None:
            found.append(RawReply(reply.ok.payload.to_bytes(), False))
        elif reply.err is not None:
            found.append(RawReply(reply.err.payload.to_bytes(), True))
    return found


def comparable(reply: PlanResponse) -> dict[str, Any]:
    """A plan reply without the fields that differ between computations of the same plan."""
    return reply.model_dump(exclude=VOLATILE_FIELDS)


def plan_locally(executor: PlanExecutor, payload: bytes) -> PlanResponse | ErrorDetail:
    """What a worker answers to ``payload``, computed in this process: a plan or an error."""
    try:
        return executor.plan(payload)
    except Exception as exc:  # the service answers every exception with its error detail
        return error_detail(exc)


def decode(raw: RawReply) -> PlanResponse | ErrorReply:
    """A raw reply read as protocol v1 (raises if it does not follow it)."""
    if raw.is_error:
        return ErrorReply.model_validate_json(raw.payload)
    return PlanResponse.model_validate_json(raw.payload)


def encode(data: Any) -> bytes:
    """``data`` as JSON, NaN and infinities written as ``NaN`` and ``Infinity``."""
    return json.dumps(data, allow_nan=True).encode()
