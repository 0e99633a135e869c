"""Typed reads of a parsed MoveIt message, each failure naming the field's path."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

from armplan.moveit.exceptions import MessageFormatError


def child(path: str, key: str | int) -> str:
    """The path of ``key`` (a field name or a list index) under ``path``."""
    if isinstance(key, int):
        return f"{path}[{key}]"
    return f"{path}.{key}" if path else key


def mapping(value: object, path: str) -> Mapping[str, object]:
    """``value`` as a message (a mapping of field names).

    Raises:
        MessageFormatError: ``value`` is not a mapping.
    """
    if not isinstance(value, Mapping):
        raise MessageFormatError(f"{path or 'the message'} must be a mapping of fields", path)
    return value


def items(value: object, path: str) -> Sequence[object]:
    """``value`` as a list (an absent, ``None`` field is the empty list).

    Raises:
        MessageFormatError: ``value`` is not a list.
    """
    if value is None:
        return ()
    if not isinstance(value, list | tuple):
        raise MessageFormatError(f"{path} must be a list", path)
    return value


def field(message: Mapping[str, object], key: str, path: str) -> object:
    """The field ``key`` of ``message`` (whose path is ``path``).

    Raises:
        MessageFormatError: ``message`` has no such field.
    """
    if key not in message:
        raise MessageFormatError(f"{child(path, key)} is missing", child(path, key))
    return message[key]


def number(value: object, path: str) -> float:
    """``value`` as a finite number.

    Raises:
        MessageFormatError: ``value`` is not a finite number.
    """
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise MessageFormatError(f"{path} = {value!r} is not allowed; it must be a number", path)
    return float(value)


def numbers(value: object, path: str, count: int | None = None) -> tuple[float, ...]:
    """``value`` as a list of finite numbers, of ``count`` numbers if given.

    Raises:
        MessageFormatError: ``value`` is not such a list.
    """
    values = items(value, path)
    if count is not None and len(values) != count:
        raise MessageFormatError(f"{path} must have {count} numbers, got {len(values)}", path)
    return tuple(number(v, child(path, i)) for i, v in enumerate(values))


def text(value: object, path: str) -> str:
    """``value`` as a string.

    Raises:
        MessageFormatError: ``value`` is not a string.
    """
    if not isinstance(value, str):
        raise MessageFormatError(f"{path} = {value!r} is not allowed; it must be a string", path)
    return value
