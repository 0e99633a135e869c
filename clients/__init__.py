"""Clients of the armplan service: plans, filters and filter streams, discovery, errors."""

from clients.backoff import Backoff
from clients.errors import (
    ClientError,
    ConfigFileError,
    NoWorkerError,
    PlanError,
    ReplyFormatError,
    RequestFormatError,
    ServiceUnavailableError,
)
from clients.filter_stream import FilterStream, SafeCommand
from clients.plan_client import PlanClient, Request, encode_request

__all__ = [
    "Backoff",
    "ClientError",
    "ConfigFileError",
    "FilterStream",
    "NoWorkerError",
    "PlanClient",
    "PlanError",
    "ReplyFormatError",
    "Request",
    "RequestFormatError",
    "SafeCommand",
    "ServiceUnavailableError",
    "encode_request",
]
