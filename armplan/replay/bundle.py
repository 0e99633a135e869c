"""A replay bundle on disk: the request as sent, the reply as received, its provenance."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Final, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from service.protocol import PlanResponse
from service.provenance import Provenance

BUNDLE_FORMAT: Final = "armplan-replay/1"
"""The format tag of a bundle file."""


class BundleError(ValueError):
    """A file that is not a readable replay bundle; the message says why."""


class Bundle(BaseModel):
    """What ``armplan plan --save`` writes.

    Attributes:
        format: :data:`BUNDLE_FORMAT`.
        request: The plan request as sent (with ``"provenance": true``).
        reply: The reply as received (its ``provenance`` holds versions, hashes and world).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")

    format: Literal["armplan-replay/1"] = Field(description="The bundle format.")
    request: dict[str, Any] = Field(description="The plan request as sent.")
    reply: dict[str, Any] = Field(description="The reply as received.")

    @property
    def response(self) -> PlanResponse:
        """The reply as a plan response."""
        return PlanResponse.model_validate(self.reply)

    @property
    def provenance(self) -> Provenance:
        """The reply's provenance.

        Raises:
            BundleError: The reply has none (the request did not ask for it).
        """
        found = self.reply.get("provenance")
        if found is None:
            raise BundleError("the bundle's reply has no provenance; save it with --save")
        return Provenance.model_validate(found)


def save_bundle(path: Path, request: dict[str, Any], reply: PlanResponse) -> Path:
    """Write the bundle of ``request`` answered by ``reply`` to ``path``.

    Raises:
        BundleError: ``reply`` has no provenance.
    """
    if reply.provenance is None:
        raise BundleError("the reply has no provenance: the request must ask for it")
    bundle = Bundle(format=BUNDLE_FORMAT, request=request, reply=reply.model_dump(mode="json"))
    path.write_text(bundle.model_dump_json(indent=1) + "\n")
    return path


def load_bundle(path: Path) -> Bundle:
    """Read a bundle.

    Raises:
        BundleError: The file cannot be read or is not a bundle (the message says why).
    """
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise BundleError(f"{path}: cannot read the bundle: {exc}") from exc
    try:
        bundle = Bundle.model_validate(data)
        bundle.provenance  # noqa: B018 - checked once, here
        bundle.response  # noqa: B018
    except ValidationError as exc:
        raise BundleError(f"{path}: not an {BUNDLE_FORMAT} bundle: {exc}") from exc
    return bundle
