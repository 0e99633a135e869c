"""Clients of the armplan service: :class:`PlanClient`, worker discovery and client errors."""

from clients.errors import (
    ClientError,
    ConfigFileError,
    NoWorkerError,
    PlanError,
    ReplyFormatError,
    RequestFormatError,
    ServiceUnavailableError,
)
from clients.plan_client import PlanClient, Request, encode_request

__all__ = [
    "ClientError",
    "ConfigFileError",
    "NoWorkerError",
    "PlanClient",
    "PlanError",
    "ReplyFormatError",
    "Request",
    "RequestFormatError",
    "ServiceUnavailableError",
    "encode_request",
]
