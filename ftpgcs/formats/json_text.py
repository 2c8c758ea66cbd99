"""Indented JSON text, byte for byte as ``json.dumps(doc, indent=N, allow_nan=False)`` writes it.

The standard library encodes indented JSON in pure Python, generator by generator: plan.json
and the vehicles' .plan files of a field of 10,000 sensors took seconds. This writer makes
the same text with one plain recursion; what it does not know (keys that are not strings,
objects that are not JSON's own) it hands to ``json.dumps``, so its answer never differs.

>>> doc = {"a": [1, 2.5, True, None], "b": {}, "c": [], "d": "é"}
>>> dumps_indented(doc, 1) == json.dumps(doc, indent=1, allow_nan=False)
True
"""

from __future__ import annotations

import json
import math
from json.encoder import encode_basestring_ascii
from typing import Any


class _Unknown(Exception):
    """Something this writer leaves to json.dumps."""


def dumps_indented(doc: Any, indent: int) -> str:
    """``json.dumps(doc, indent=indent, allow_nan=False)``, faster on large documents."""
    parts: list[str] = []
    try:
        _write(doc, parts, "\n", " " * indent)
    except _Unknown:
        return json.dumps(doc, indent=indent, allow_nan=False)
    return "".join(parts)


def _write(value: Any, out: list[str], newline: str, step: str) -> None:
    # Exact types first, as json's encoder tests them: bool before int (a bool is an int).
    if isinstance(value, str):
        out.append(encode_basestring_ascii(value))
    elif value is None:
        out.append("null")
    elif value is True:
        out.append("true")
    elif value is False:
        out.append("false")
    elif isinstance(value, int):
        out.append(int.__repr__(value))
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise _Unknown  # json.dumps raises its own ValueError for it
        out.append(float.__repr__(value))
    elif isinstance(value, list | tuple):
        if not value:
            out.append("[]")
            return
        inner = newline + step
        out.append("[" + inner)
        for k, item in enumerate(value):
            if k:
                out.append("," + inner)
            _write(item, out, inner, step)
        out.append(newline + "]")
    elif isinstance(value, dict):
        if not value:
            out.append("{}")
            return
        inner = newline + step
        out.append("{" + inner)
        for k, (key, item) in enumerate(value.items()):
            if not isinstance(key, str):
                raise _Unknown  # json's rules for other keys are its own
            out.append(("," + inner if k else "") + encode_basestring_ascii(key) + ": ")
            _write(item, out, inner, step)
        out.append(newline + "}")
    else:
        raise _Unknown
