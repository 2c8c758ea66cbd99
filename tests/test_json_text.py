"""Indented JSON as json.dumps writes it: the same bytes, for every kind of value we write."""

from __future__ import annotations

import enum
import json
import math
from typing import Any

import pytest

from ftpgcs.formats.json_text import dumps_indented


class _Command(enum.IntEnum):
    WAYPOINT = 16


class _Kind(enum.StrEnum):
    HOVER = "hover"


DOCS: list[Any] = [
    {},
    [],
    "plain",
    {"nested": {"list": [[], {}, [1, [2, [3.25]]]], "empty": {}}, "unicode": 'é \u2603 "q"'},
    [True, False, None, 0, -7, 2**70, 1e-300, -0.0, 1.5e300, 0.1 + 0.2],
    {"command": _Command.WAYPOINT, "kind": _Kind.HOVER, "tuple": (1, 2.0, "three")},
    {"control\n\t": "\x00\x1f", "": ""},
]


@pytest.mark.parametrize("indent", [1, 2])
@pytest.mark.parametrize("doc", DOCS)
def test_the_text_is_json_dumps_own(doc: Any, indent: int) -> None:
    assert dumps_indented(doc, indent) == json.dumps(doc, indent=indent, allow_nan=False)


def test_what_it_does_not_know_is_left_to_json_dumps() -> None:
    doc = {1: "int key", 2.5: [None], None: {}}
    assert dumps_indented(doc, 1) == json.dumps(doc, indent=1, allow_nan=False)
    with pytest.raises(ValueError, match="Out of range float values"):
        dumps_indented({"a": [1.0, math.nan]}, 2)
    with pytest.raises(TypeError, match="not JSON serializable"):
        dumps_indented({"a": object()}, 2)
