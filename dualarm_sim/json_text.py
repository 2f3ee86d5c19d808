"""The JSON we write (``summary.json`` and the like): strict JSON, which every reader parses.

Python's :mod:`json` writes a float that is not finite as ``NaN`` or ``Infinity``, which
JSON does not have: a browser's ``JSON.parse``, ``jq`` and most other languages' parsers
refuse the whole file. A figure a run cannot have is written ``null`` (the printed summary
says why it is absent); numpy scalars and arrays are written as numbers and lists.
"""

from __future__ import annotations

import json
import math

import numpy as np


def plain(value):
    """``value`` with every non-finite float as ``None`` and numpy values as Python ones."""
    if isinstance(value, dict):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def dumps(value, **kwargs) -> str:
    """:func:`json.dumps` of :func:`plain` ``(value)``, refusing anything left that JSON has not.

    >>> dumps({"mse": [float("nan"), np.float64(2.5e-10)], "ticks": np.int64(3), "inf": float("inf")})
    '{"mse": [null, 2.5e-10], "ticks": 3, "inf": null}'
    """
    return json.dumps(plain(value), allow_nan=False, **kwargs)
