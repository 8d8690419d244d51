"""Type names for JSON data at the edge (what the result files hold), so that signatures say
"JSON" instead of ``Any``. Values are checked when written (:func:`p2ag.io.atomic.dumps_strict`)."""

from __future__ import annotations

from typing import TypeAlias, Union

JsonScalar: TypeAlias = Union[str, int, float, bool, None]
JsonValue: TypeAlias = Union[JsonScalar, list["JsonValue"], dict[str, "JsonValue"]]
JsonObject: TypeAlias = dict[str, JsonValue]
