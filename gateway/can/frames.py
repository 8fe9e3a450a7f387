"""Frames that are cheap to copy, for the cyclic path.

python-can's ``virtual`` bus delivers every frame as ``copy.deepcopy(msg)``, one copy
per receiving bus. ``can.Message.__deepcopy__`` goes through ``Message.__init__``
(argument checks, ``bytearray`` conversion, ``deepcopy`` of data and channel): about
7 µs a frame here, and a CiA 402 cycle of six axes moves thirteen frames. A
:class:`FastCopyMessage` copies its slots directly (about 1 µs) and is otherwise a
``can.Message``; its copies are ``FastCopyMessage`` too, so frames passed on stay
cheap.
"""

from __future__ import annotations

from copy import deepcopy
from typing import Any

import can

_IMMUTABLE_CHANNEL = (str, int, type(None))


class FastCopyMessage(can.Message):
    """A ``can.Message`` whose copies skip ``Message.__init__`` (see the module docstring)."""

    __slots__ = ()

    def __copy__(self) -> FastCopyMessage:
        new = _new(FastCopyMessage)
        _fill(new, self, self.data, self.channel)
        return new

    def __deepcopy__(self, memo: dict[int, Any] | None) -> FastCopyMessage:
        new = _new(FastCopyMessage)
        ch = self.channel
        if not isinstance(ch, _IMMUTABLE_CHANNEL):
            ch = deepcopy(ch, memo)
        _fill(new, self, bytearray(self.data), ch)
        return new


_new = object.__new__


def _fill(new: can.Message, old: can.Message, data: bytearray, channel: Any) -> None:
    new.timestamp = old.timestamp
    new.arbitration_id = old.arbitration_id
    new.is_extended_id = old.is_extended_id
    new.is_remote_frame = old.is_remote_frame
    new.is_error_frame = old.is_error_frame
    new.channel = channel
    new.dlc = old.dlc
    new.data = data
    new.is_fd = old.is_fd
    new.is_rx = old.is_rx
    new.bitrate_switch = old.bitrate_switch
    new.error_state_indicator = old.error_state_indicator


def fast_copy_of(msg: can.Message) -> FastCopyMessage:
    """``msg`` (any ``can.Message``) as a :class:`FastCopyMessage` sharing its data."""
    new = _new(FastCopyMessage)
    _fill(new, msg, msg.data, msg.channel)
    return new


def fast_message(arbitration_id: int, data: bytes | bytearray = b"") -> FastCopyMessage:
    """A standard-id data frame (11-bit ``arbitration_id``, 0..8 bytes of ``data``)."""
    return FastCopyMessage(arbitration_id=arbitration_id, data=data, is_extended_id=False)
