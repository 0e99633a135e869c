"""Benchmark results as JSON-ready data: the runs and their summaries, non-finite numbers null.

Imports nothing but the standard library, so that every benchmark's environment (the peers'
included) can use it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any


def json_ready(value: Any) -> Any:
    """``value`` with every non-finite float (in dicts, lists and tuples too) as ``None``."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(v) for v in value]
    return value


def results(runs: Sequence[Any], summaries: Sequence[Any], **extra: Any) -> dict[str, Any]:
    """``extra``, then the ``summary`` and ``runs`` (dataclasses) as JSON-ready data."""
    data: dict[str, Any] = json_ready(
        {
            **extra,
            "summary": [dataclasses.asdict(s) for s in summaries],
            "runs": [dataclasses.asdict(r) for r in runs],
        }
    )
    return data
