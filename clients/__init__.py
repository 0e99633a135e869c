"""Clients of the armplan service: :class:`PlanClient`, worker discovery and client errors."""

from clients.errors import (
    ClientError,
    PlanError,
    ReplyFormatError,
    RequestFormatError,
    ServiceUnavailableError,
)
from clients.plan_client import PlanClient, Request, encode_request

__all__ = [
    "ClientError",
    "PlanClient",
    "PlanError",
    "ReplyFormatError",
    "Request",
    "RequestFormatError",
    "ServiceUnavailableError",
    "encode_request",
]
