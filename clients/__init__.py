"""Clients of the armplan service: the Python library and the ``armplan plan`` command."""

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
