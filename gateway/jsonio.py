"""The project's one JSON writer: strict JSON (RFC 8259), NaN and ±inf written as ``null``.

Every JSON armcosim writes goes through :func:`dumps` (or :func:`write_file`):
``run.json`` and ``events.json`` of a recording, a campaign's ``journal.jsonl``, the
monitor's messages and every ``--json`` output. Python's ``json.dumps`` writes bare
``NaN``/``Infinity`` by default, which ``JSON.parse`` and other strict parsers refuse;
here a non-finite float becomes ``null`` (one policy everywhere, the one the monitor
always had), NumPy scalars and arrays become numbers and lists, tuples become lists
and paths become strings. Anything else that JSON cannot hold is a :class:`JsonError`,
never a silent ``str()``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path, PurePath
from typing import Any

from .errors import GatewayError

__all__ = ["JsonError", "dumps", "jsonable", "loads", "write_file"]


class JsonError(GatewayError, ValueError):
    """A value cannot be written as JSON, or a text is not strict JSON."""


def jsonable(x: Any, *, other: Callable[[Any], Any] | None = None) -> Any:
    """A copy of ``x`` made only of JSON types; non-finite floats become ``None``.

    ``other``: what a value of a type JSON cannot hold becomes (e.g. ``str``, for a
    display that shows whatever a backend reports); by default such a value is an error.

    Raises
    ------
    JsonError
        For a value of a type JSON cannot hold (a set, an object, bytes, ...), unless
        ``other`` is given.
    """
    if x is None or isinstance(x, bool | str):
        return x
    if isinstance(x, int):
        return int(x)
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, Mapping):
        return {_key(k, other): _value(v, other) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_value(v, other) for v in x]
    if type(x).__module__ == "numpy" and hasattr(x, "tolist"):
        # an ndarray or a NumPy scalar (numpy is not imported here: the CLI stays light)
        return jsonable(x.tolist(), other=other)
    if isinstance(x, PurePath):
        return str(x)
    if other is not None:
        return other(x)
    raise JsonError(f"{type(x).__name__} value {x!r:.80}: JSON cannot hold it")


def _value(v: Any, other: Callable[[Any], Any] | None) -> Any:
    """:func:`jsonable` of a member, with the common scalars inline (no call per number:
    a campaign journal's record is a flat table of floats)."""
    t = type(v)
    if t is float:
        return v if math.isfinite(v) else None
    if t is str or t is int or t is bool or v is None:
        return v
    return jsonable(v, other=other)


def _key(k: Any, other: Callable[[Any], Any] | None = None) -> str:
    if isinstance(k, str):
        return k
    if isinstance(k, int | float | bool) or k is None:
        return json.dumps(k)
    if other is not None:
        return str(other(k))
    raise JsonError(f"key {k!r:.80}: a JSON object's keys are strings")


def dumps(x: Any, *, indent: int | None = None, compact: bool = False,
          sort_keys: bool = False) -> str:
    """Strict JSON text of ``x`` (see the module docstring); ``compact``: no spaces."""
    separators = (",", ":") if compact else None
    try:  # plain JSON data (the monitor's frames, 100 a second) at the C encoder's speed
        return json.dumps(x, indent=indent, separators=separators, sort_keys=sort_keys,
                          allow_nan=False)
    except (ValueError, TypeError):  # a NaN, a NumPy value, a path: convert, then write
        pass
    return json.dumps(jsonable(x), indent=indent, separators=separators, sort_keys=sort_keys,
                      allow_nan=False)


def write_file(path: Path, x: Any, *, indent: int | None = 1) -> Path:
    """Write ``x`` as one JSON document (plus a newline) to ``path``, atomically.

    The text goes to a temporary file beside ``path`` that then replaces it, so a
    reader never sees half a file, and an interruption leaves the old one.
    """
    text = dumps(x, indent=indent) + "\n"
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def _reject_constant(name: str) -> Any:
    raise JsonError(f"{name} is not JSON (strict JSON has no NaN or Infinity)")


def loads(text: str) -> Any:
    """Parse strict JSON: ``NaN``, ``Infinity`` and ``-Infinity`` are refused.

    Raises
    ------
    JsonError
        For a text that is not strict JSON (the message gives line and column).
    """
    try:
        return json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as err:
        raise JsonError(f"not valid JSON (line {err.lineno}, column {err.colno}: "
                        f"{err.msg})") from err
