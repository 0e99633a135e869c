"""Errors of the clients package: one base, and the service's error replies with their code."""

from __future__ import annotations

from service.protocol import ErrorCode, ErrorDetail


class ClientError(Exception):
    """Base class of every error raised by the clients package."""


class PlanError(ClientError):
    """The service answered a request with an error reply.

    Attributes:
        code: The service's error code (e.g. ``unknown_robot``).
        field: Dotted path of the offending field, or ``None``.
        allowed: The allowed values, when the service listed them.
        worker: Id of the worker that answered, if known.
    """

    def __init__(self, detail: ErrorDetail, worker: str | None = None) -> None:
        self.code: ErrorCode = detail.code
        self.field = detail.field
        self.allowed = list(detail.allowed) if detail.allowed is not None else None
        self.worker = worker
        self.detail = detail
        super().__init__(f"{detail.code.value}: {detail.message}")


class ServiceUnavailableError(ClientError):
    """No worker of the service answered: none found, unreachable, or every attempt failed.

    Retryable, as an ``unavailable`` error reply is: the same request may be sent again later.

    Attributes:
        code: ``unavailable``, the code of a retryable failure.
    """

    code: ErrorCode = ErrorCode.UNAVAILABLE


class ConfigFileError(ClientError):
    """The client's zenoh config file is missing, unreadable or invalid (the message names it)."""


class NoWorkerError(ServiceUnavailableError):
    """The router or service was reached, but no worker of the service is registered on it."""


class RequestFormatError(ClientError):
    """A request that cannot be written as JSON (e.g. it holds an arbitrary object)."""


class ReplyFormatError(ClientError):
    """A reply that does not follow protocol v1."""
