"""The drive twin's SYNC in C when every axis is in CST: ``acs_drive_sync`` (drive.h).

:class:`~armcosim.gateway.drives.sim_drive.SimulatedDrive` keeps CiA 402 in Python. In
the steady state of a real-time run (every axis OPERATION ENABLED in cyclic
synchronous torque) its SYNC is the torque clip, the plant's period, the samples and
the synchronous TPDOs; :class:`FastSync` hands all of that to one C call over buffers
the drive owns. On a python-can IPv4 ``udp_multicast`` bus the C also sends the frames
(python-can's own datagrams, one ``sendmmsg``); on any other bus it packs them and the
drive sends them with ``bus.send``. Every other state, plant or mapping takes the
Python path, which is the reference: a test compares the two frame for frame.
"""

from __future__ import annotations

import ctypes
import logging
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from armcosim.models.errors import ModelEvalError

from ..backends.sim import SimBackend, _PlantArgs
from ..can.udp_echo import c_datagram, send_target
from . import cia402 as c

log = logging.getLogger("armcosim.drive_sim")

AXES = 6
MAX_PDO = 16
MAX_FIELDS = 8
ABI = 1
# drive.h's field kinds, by the object they carry
KIND = {c.POSITION_ACTUAL: 1, c.VELOCITY_ACTUAL: 2, c.TORQUE_ACTUAL: 3, c.STATUSWORD: 4,
        c.MODES_DISPLAY: 5}
OK, PLANT_FAILED, RANGE, SEND_FAILED, BAD_ARGS, NOT_FINITE = range(6)
_WIDTH = {"b": 1, "B": 1, "h": 2, "H": 2, "i": 4, "I": 4}

_Int8 = ctypes.c_int * MAX_FIELDS


class _PdoC(ctypes.Structure):
    """``acs_drive_pdo`` of ``models/csrc/drive.h``."""

    _fields_ = [("data", ctypes.c_void_p), ("datagram", ctypes.c_void_p),
                ("datagram_len", ctypes.c_int), ("data_offset", ctypes.c_int),
                ("len", ctypes.c_int), ("trans_type", ctypes.c_int), ("n_fields", ctypes.c_int),
                ("kind", _Int8), ("axis", _Int8), ("bytes", _Int8), ("sign", _Int8)]


class _DriveC(ctypes.Structure):
    """``acs_drive`` of ``models/csrc/drive.h``."""

    _fields_ = [("plant", _PlantArgs), ("inner_steps", ctypes.c_int),
                *((name, ctypes.c_void_p) for name in (
                    "target_torque", "torque_offset", "max_torque", "tau_limit", "tau",
                    "tau_copy", "pos_scale", "torque_scale", "statusword", "mode", "pos",
                    "vel", "torque")),
                ("fd", ctypes.c_int), ("dest", ctypes.c_void_p), ("dest_len", ctypes.c_int),
                ("send_errno", ctypes.c_int),
                ("n_pdo", ctypes.c_int), ("pdo", _PdoC * MAX_PDO)]


def _ptr(a: NDArray[Any]) -> int:
    return int(a.ctypes.data)


class FastSync:
    """One drive twin's CST SYNC in C, over the drive's own buffers.

    Built by :meth:`build` (None where the C cannot serve: another plant, a mapped
    object it does not know, more PDOs than the struct holds). :meth:`sync` runs one
    SYNC; afterwards :attr:`pos`, :attr:`vel` and :attr:`torque` (int64, (6,)) hold the
    samples and :attr:`due` the PDOs (of :attr:`pdos`) that were due at it.
    """

    def __init__(self, plant: SimBackend, pdos: Sequence[Any], *, inner_steps: int,
                 target_torque: NDArray[np.float64], torque_offset: NDArray[np.float64],
                 max_torque: NDArray[np.float64], tau_limit: NDArray[np.float64],
                 tau: NDArray[np.float64], pos_scale: NDArray[np.float64],
                 torque_scale: NDArray[np.float64], bus: Any) -> None:
        lib = plant.arm.lib
        if int(lib.function("acs_drive_abi")()) != ABI:
            raise ModelEvalError(f"{lib.path}: acs_drive_abi is not {ABI}: rebuild the library")
        sizes = (ctypes.c_long * 2)()
        lib.function("acs_drive_layout")(sizes)
        if (sizes[0], sizes[1]) != (ctypes.sizeof(_DriveC), ctypes.sizeof(_PdoC)):
            raise ModelEvalError(f"{lib.path}: acs_drive is {sizes[0]}/{sizes[1]} bytes, the "
                                 f"binding's {ctypes.sizeof(_DriveC)}/{ctypes.sizeof(_PdoC)}")
        self._fn = lib.function("acs_drive_sync", checked=False)
        self.pdos = list(pdos)
        self.plant = plant
        self.pos = np.zeros(AXES, dtype=np.int64)
        self.vel = np.zeros(AXES, dtype=np.int64)
        self.torque = np.zeros(AXES, dtype=np.int64)
        self._sw = np.full(AXES, c.STATUSWORD_OF[c.State.OPERATION_ENABLED], dtype=np.intc)
        self._mode = np.full(AXES, c.MODES["cst"], dtype=np.intc)
        self._plant_tau = plant.torque_buffer()
        # every buffer the struct points at is held here, for as long as the struct
        self._keep: list[Any] = [target_torque, torque_offset, max_torque, tau_limit, tau,
                                 pos_scale, torque_scale]
        d = _DriveC()
        d.plant = plant.plant_args()
        d.inner_steps = inner_steps
        for name, arr in (("target_torque", target_torque), ("torque_offset", torque_offset),
                          ("max_torque", max_torque), ("tau_limit", tau_limit), ("tau", tau),
                          ("tau_copy", self._plant_tau), ("pos_scale", pos_scale),
                          ("torque_scale", torque_scale), ("statusword", self._sw),
                          ("mode", self._mode), ("pos", self.pos), ("vel", self.vel),
                          ("torque", self.torque)):
            if arr.shape != (AXES,) or not arr.flags.c_contiguous:
                raise ValueError(f"{name}: expected a contiguous ({AXES},) array")
            setattr(d, name, _ptr(arr))
        target = send_target(bus)
        d.fd, d.dest, d.dest_len = -1, None, 0
        if target is not None:
            fd, sockaddr = target
            self._dest = ctypes.create_string_buffer(sockaddr, len(sockaddr))
            d.fd, d.dest, d.dest_len = fd, ctypes.addressof(self._dest), len(sockaddr)
        d.n_pdo = len(self.pdos)
        for i, p in enumerate(self.pdos):
            self._fill(d.pdo[i], p, target is not None)
        self._d = d
        self._d_p = ctypes.byref(d)
        self._sent = ctypes.c_int(0)
        self._due = ctypes.c_uint(0)
        self._sent_p, self._due_p = ctypes.byref(self._sent), ctypes.byref(self._due)
        #: the C sends the frames itself (udp_multicast); else the caller sends them
        self.sends = target is not None

    def _fill(self, s: _PdoC, p: Any, with_datagram: bool) -> None:
        data = p.msg.data
        buf = (ctypes.c_char * len(data)).from_buffer(data)  # the frame's own payload
        self._keep.append(buf)
        s.data = ctypes.addressof(buf)
        s.len = len(data)
        s.trans_type = p.trans_type
        fmt = p.codec.format.lstrip("<")
        s.n_fields = len(fmt)
        for f, (index, ch) in enumerate(zip(p.objects, fmt, strict=True)):
            s.kind[f], s.axis[f] = KIND[index], p.axis
            s.bytes[f], s.sign[f] = _WIDTH[ch], int(ch.islower())
        s.datagram, s.datagram_len, s.data_offset = None, 0, 0
        if with_datagram:
            gram, at, cbuf = c_datagram(p.msg)
            self._keep.append(cbuf)  # the view holds the datagram's bytearray too
            s.datagram, s.datagram_len, s.data_offset = ctypes.addressof(cbuf), len(gram), at

    @classmethod
    def build(cls, plant: Any, tpdos: Sequence[Sequence[Any]], bus: Any,
              **arrays: Any) -> FastSync | None:
        """A :class:`FastSync` for these TPDOs (per axis), or None where the C cannot serve
        them (the reason is logged at debug level)."""
        cyclic = [p for axis in tpdos for p in axis if p.cyclic]
        why = None
        if not isinstance(plant, SimBackend):
            why = f"plant {type(plant).__name__}"
        elif len(cyclic) > MAX_PDO:
            why = f"{len(cyclic)} synchronous TPDOs (at most {MAX_PDO})"
        elif not cyclic:
            why = "no synchronous TPDO"
        else:
            for p in cyclic:
                fmt = p.codec.format.lstrip("<")
                if len(fmt) > MAX_FIELDS or not 1 <= len(p.msg.data) <= 8 or \
                        any(i not in KIND for i in p.objects) or \
                        any(ch not in _WIDTH for ch in fmt):
                    why = f"TPDO 0x{p.cob_id:03X} maps objects the C does not serve"
                    break
        if why is not None:
            log.debug("drive-sim: SYNC in Python (%s)", why)
            return None
        try:
            return cls(plant, cyclic, bus=bus, **arrays)
        except (ValueError, ModelEvalError) as err:
            log.warning("drive-sim: SYNC in Python: %s", err)
            return None

    def sync(self, sync_count: int, periods: int) -> tuple[int, int]:
        """One SYNC: ``(return code, frames sent or due)``; see ``acs_drive_sync``."""
        rc = int(self._fn(self._d_p, ctypes.c_longlong(sync_count), ctypes.c_int(periods),
                          self._sent_p, self._due_p))
        return rc, int(self._sent.value)

    @property
    def send_errno(self) -> int:
        """``errno`` of the last failed ``sendmmsg`` (0: it sent fewer frames, no error)."""
        return int(self._d.send_errno)

    @property
    def due(self) -> list[Any]:
        """The PDOs due at the last :meth:`sync`, in order."""
        mask = int(self._due.value)
        return [p for i, p in enumerate(self.pdos) if mask >> i & 1]
