"""What a browser tab may send to the monitor, checked before anything acts on it.

Every client message is one JSON object (a text frame of at most
:data:`MAX_MESSAGE` bytes) with a ``type`` and, for all of them, the run's control
``token``; ``id`` (an integer or a short string) is echoed in the reply. Types:

``start``
    Start a run with the current settings (only between runs).
``stop``
    Controlled stop of the running run.
``reset_faults``
    Pass a fault reset to the backend (during a run), or before the next run starts.
``set_gains``
    ``gains`` = ``{"kp": [6 numbers] | number, "ki": …, "kd": …, "kff": …}`` (keys
    may be left out: they keep their value), optionally for ``law``. During a run
    they apply bumplessly; between runs they are the next run's gains.
``configure``
    Between runs: any of ``law``, ``servo_hz``, ``path_hz``, ``gains``.

Anything else (not JSON, not an object, unknown type or key, wrong types,
non-finite or negative numbers, a missing or wrong token) raises
:class:`ProtocolError` and changes nothing.
"""

from __future__ import annotations

import hmac
import json
import math
from dataclasses import dataclass
from typing import Any

from armcosim.models.robot import N_JOINTS
from armcosim.models.values import as_number

from ..control.servo import LAWS
from ..errors import GatewayError

MAX_MESSAGE = 16 * 1024  # bytes of one client message
MAX_GAIN = 1e9
MAX_RATE = 100_000.0  # Hz
GAIN_KEYS = ("kp", "ki", "kd", "kff")
TYPES = {
    "start": frozenset(),
    "stop": frozenset(),
    "reset_faults": frozenset(),
    "set_gains": frozenset({"gains", "law"}),
    "configure": frozenset({"law", "servo_hz", "path_hz", "gains"}),
}
COMMON = frozenset({"type", "token", "id"})


class ProtocolError(GatewayError, ValueError):
    """A client message was rejected; the message says why (never echoes the token).

    ``request_id`` is the message's ``id`` when it had a well-formed one (for the reply).
    """

    def __init__(self, message: str, request_id: int | str | None = None) -> None:
        super().__init__(message)
        self.request_id = request_id


@dataclass(frozen=True)
class Request:
    """A checked client request (see the module docstring)."""

    type: str
    id: int | str | None = None
    law: str | None = None
    servo_hz: float | None = None
    path_hz: float | None = None
    gains: dict[str, tuple[float, ...]] | None = None


def _reject_constant(name: str) -> Any:
    raise ProtocolError(f"{name} is not a JSON number this monitor accepts")


def _number(key: str, value: Any, *, lo: float, hi: float, strict_lo: bool) -> float:
    x = as_number(value)
    if x is None:
        raise ProtocolError(f"{key} = {_short(value)}: expected a number")
    if not math.isfinite(x) or x > hi or (x <= lo if strict_lo else x < lo):
        want = f"{'>' if strict_lo else '>='} {lo:g} and <= {hi:g}"
        raise ProtocolError(f"{key} = {_short(value)}: expected a number {want}")
    return x


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _gains(value: Any) -> dict[str, tuple[float, ...]]:
    if not isinstance(value, dict) or not value:
        raise ProtocolError(f"gains = {_short(value)}: expected an object with some of "
                            f"{', '.join(GAIN_KEYS)}")
    out: dict[str, tuple[float, ...]] = {}
    for key, raw in value.items():
        if key not in GAIN_KEYS:
            raise ProtocolError(f"gains.{_short(key)}: unknown gain (expected "
                                f"{', '.join(GAIN_KEYS)})")
        vals = raw if isinstance(raw, list) else [raw] * N_JOINTS
        if len(vals) != N_JOINTS:
            raise ProtocolError(f"gains.{key}: expected {N_JOINTS} numbers, got {len(vals)}")
        out[key] = tuple(_number(f"gains.{key}[{i}]", v, lo=0.0, hi=MAX_GAIN, strict_lo=False)
                         for i, v in enumerate(vals))
    return out


def parse_request(text: str | bytes, token: str) -> Request:
    """Check one client message against the protocol and the run's ``token``.

    Raises
    ------
    ProtocolError
        For anything but a well-formed request carrying the right token.
    """
    if isinstance(text, bytes | bytearray | memoryview):
        raise ProtocolError("binary frames are not accepted; send JSON text")
    if len(text) > MAX_MESSAGE:
        raise ProtocolError(f"message of {len(text)} characters: the limit is {MAX_MESSAGE}")
    try:
        data = json.loads(text, parse_constant=_reject_constant)
    except ProtocolError:
        raise
    except (ValueError, RecursionError) as err:
        raise ProtocolError(f"not valid JSON ({type(err).__name__})") from err
    if not isinstance(data, dict):
        raise ProtocolError(f"expected a JSON object, got {type(data).__name__}")
    rid = data.get("id")
    if rid is not None and not (
            (isinstance(rid, int) and not isinstance(rid, bool) and abs(rid) < 2**53)
            or (isinstance(rid, str) and len(rid) <= 64)):
        raise ProtocolError(f"id = {_short(rid)}: expected an integer or a short string")
    try:
        return _parse_object(data, token, rid)
    except ProtocolError as err:
        err.request_id = rid
        raise


def _parse_object(data: dict[str, Any], token: str, rid: int | str | None) -> Request:
    kind = data.get("type")
    if not isinstance(kind, str) or kind not in TYPES:
        raise ProtocolError(f"type = {_short(kind)}: expected one of {', '.join(sorted(TYPES))}")
    allowed = COMMON | TYPES[kind]
    unknown = sorted(str(k) for k in data if k not in allowed)
    if unknown:
        raise ProtocolError(f"{kind}: unknown key {_short(unknown[0])}")
    given = data.get("token")
    if not (isinstance(given, str) and token
            and hmac.compare_digest(given.encode("utf-8", "replace"), token.encode())):
        raise ProtocolError(f"{kind}: missing or wrong control token (read-only connection)")
    law = data.get("law")
    if law is not None and (not isinstance(law, str) or law not in LAWS):
        raise ProtocolError(f"law = {_short(law)}: expected one of {', '.join(sorted(LAWS))}")
    rates: dict[str, float] = {}
    for key in ("servo_hz", "path_hz"):
        if key in data:
            rates[key] = _number(key, data[key], lo=0.0, hi=MAX_RATE, strict_lo=True)
    gains = _gains(data["gains"]) if "gains" in data else None
    if kind == "set_gains" and gains is None:
        raise ProtocolError("set_gains: gains missing")
    if kind == "configure" and law is None and gains is None and not rates:
        raise ProtocolError("configure: nothing to change (law, servo_hz, path_hz, gains)")
    return Request(type=kind, id=rid, law=law, servo_hz=rates.get("servo_hz"),
                   path_hz=rates.get("path_hz"), gains=gains)
