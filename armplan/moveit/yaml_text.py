"""MoveIt's messages as YAML (or JSON) text: read safely, without the planning stack."""

from __future__ import annotations

from typing import Any, Final

import yaml

from armplan.moveit.exceptions import MessageFormatError

SAFE_LOADER: Final = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
"""PyYAML's safe loader, libyaml's when PyYAML was built with it (the same documents, several
times faster than the pure-Python one)."""


def parse_yaml(text: str, what: str) -> dict[str, Any]:
    """YAML (or JSON) text as a message (read by :data:`SAFE_LOADER`).

    Raises:
        MessageFormatError: The text is not YAML of a mapping.
    """
    try:
        data = yaml.load(text, Loader=SAFE_LOADER)
    except yaml.YAMLError as exc:
        raise MessageFormatError(f"the {what} is not valid YAML: {exc}", "") from exc
    if not isinstance(data, dict):
        raise MessageFormatError(f"the {what} must be a YAML mapping of fields", "")
    return data
