"""Drop the frames a ``udp_multicast`` bus echoes back to its sender, in the kernel.

python-can's ``udp_multicast`` interface delivers every frame to every member of the
group on the host, the sender included (multicast loopback cannot spare the sender:
it is what reaches the other processes on the host). A gateway cycling at 1 kHz sends
a SYNC and six RPDOs per cycle, so its receive thread would wake seven times a cycle
for its own frames, and each wake-up takes the GIL from the cycle (the frame is then
thrown away as ``echoed``). :func:`drop_frames` attaches a classic BPF socket filter
(Linux ``SO_ATTACH_FILTER``) to the bus's socket that discards datagrams carrying one
of the given identifiers before any thread wakes up for them.

The filter reads python-can's encoding of a frame (``pack_message``: a msgpack map
whose first entries are ``timestamp``, a float64, and ``arbitration_id``): it checks
the map header and both keys at their fixed offsets and drops only an exact match, so
a datagram in any other layout passes and is handled (and ignored) in Python as before.
Use it only for identifiers that no other node sends (the master's own: NMT, SYNC,
RPDOs, SDO requests, its heartbeat).
"""

from __future__ import annotations

import ctypes
import os
import socket
import struct
import sys
from collections.abc import Iterable
from copy import copy
from typing import Any

import can

from .frames import FastCopyMessage, fast_copy_of

SO_ATTACH_FILTER = 26
_UDP_HEADER = 8  # a UDP socket's filter sees the datagram from its UDP header on
# classic BPF opcodes (linux/filter.h)
_LD_B_ABS, _LD_H_ABS = 0x30, 0x28
_JEQ_K, _JGE_K, _JA = 0x15, 0x35, 0x05
_RET_K = 0x06
_PASS, _DROP = 0xFFFFFFFF, 0
# python-can's msgpack layout: fixmap(11), "timestamp", float64, "arbitration_id", id
_MAP11, _KEY_TS, _FLOAT64, _KEY_ID = 0x8B, 0xA9, 0xCB, 0xAE
_AT_MAP, _AT_TS, _AT_FLOAT, _AT_KEY_ID, _AT_ID = 0, 1, 11, 20, 35
_UINT8, _UINT16 = 0xCC, 0xCD
_DATA_KEY = b"\xa4data\xc4"  # the "data" key (fixstr 4), then bin 8 and the length


def filter_program(ids: Iterable[int]) -> list[tuple[int, int, int, int]]:
    """The BPF program (code, jt, jf, k) that drops python-can frames with these 11-bit ids."""
    ids = sorted(set(ids))
    if not ids or not all(0 <= i <= 0x7FF for i in ids):
        raise ValueError(f"ids = {ids!r}: expected 11-bit CAN identifiers (0..0x7FF)")
    small = [i for i in ids if i < 0x80]  # msgpack positive fixint: the byte itself
    byte = [i for i in ids if 0x80 <= i <= 0xFF]  # 0xCC, then one byte
    half = [i for i in ids if i > 0xFF]  # 0xCD, then two bytes, big-endian
    p = _UDP_HEADER
    head: list[tuple[int, int, int, int]] = []
    # the layout checks: a mismatch jumps to PASS (resolved below)
    for at, value in ((_AT_MAP, _MAP11), (_AT_TS, _KEY_TS), (_AT_FLOAT, _FLOAT64),
                      (_AT_KEY_ID, _KEY_ID)):
        head += [(_LD_B_ABS, 0, 0, p + at), (_JEQ_K, 0, -1, value)]
    head.append((_LD_B_ABS, 0, 0, p + _AT_ID))
    # fixint block (follows the dispatch), uint8 block, uint16 block; each ends in PASS
    fix = [(_JEQ_K, -2, 0, i) for i in small] + [(_JA, 0, 0, -1)]
    u8 = [(_LD_B_ABS, 0, 0, p + _AT_ID + 1)] + [(_JEQ_K, -2, 0, i) for i in byte] + \
        [(_JA, 0, 0, -1)]
    u16 = [(_LD_H_ABS, 0, 0, p + _AT_ID + 1)] + [(_JEQ_K, -2, 0, i) for i in half] + \
        [(_JA, 0, 0, -1)]
    dispatch_len = 3
    start_fix = len(head) + dispatch_len
    start_u8 = start_fix + len(fix)
    start_u16 = start_u8 + len(u8)
    i_pass = start_u16 + len(u16)
    i_drop = i_pass + 1
    dispatch = [(_JEQ_K, -3, 0, _UINT8), (_JEQ_K, -4, 0, _UINT16), (_JGE_K, -1, 0, 0x80)]
    prog = head + dispatch + fix + u8 + u16
    out: list[tuple[int, int, int, int]] = []
    for n, (code, jt, jf, k) in enumerate(prog):
        def target(mark: int, n: int = n) -> int:
            to = {-1: i_pass, -2: i_drop, -3: start_u8, -4: start_u16}[mark]
            return to - n - 1

        if code == _JA:
            k = target(-1)
        else:
            jt = target(jt) if jt < 0 else jt
            jf = target(jf) if jf < 0 else jf
        out.append((code, jt, jf, k))
    out += [(_RET_K, 0, 0, _PASS), (_RET_K, 0, 0, _DROP)]
    if any(not 0 <= jt <= 255 or not 0 <= jf <= 255 for _, jt, jf, _ in out):
        raise ValueError(f"{len(ids)} ids: too many for one BPF jump")
    return out


def attach(sock: socket.socket, program: list[tuple[int, int, int, int]]) -> None:
    """Attach a classic BPF program to ``sock`` (Linux; raises OSError elsewhere)."""
    if not sys.platform.startswith("linux"):
        raise OSError("socket filters need Linux")
    code = b"".join(struct.pack("=HBBI", *ins) for ins in program)
    buf = ctypes.create_string_buffer(code, len(code))
    fprog = struct.pack("@HL", len(program), ctypes.addressof(buf))
    sock.setsockopt(socket.SOL_SOCKET, SO_ATTACH_FILTER, fprog)  # the kernel copies it


def _multicast_of(bus: Any) -> tuple[Any, socket.socket] | None:
    """A python-can ``udp_multicast`` bus's (private) multicast object and its socket,
    or None for any other bus (a wrapper, another interface) or another version's
    internals."""
    from can.interfaces.udp_multicast import UdpMulticastBus

    if not isinstance(bus, UdpMulticastBus):
        return None
    mc = getattr(bus, "_multicast", None)
    sock = getattr(mc, "_socket", None)
    return (mc, sock) if isinstance(sock, socket.socket) else None


def drop_frames(bus: Any, ids: Iterable[int]) -> bool:
    """Make a python-can ``udp_multicast`` bus drop received frames with these ids.

    Returns False (and changes nothing) for any other bus, or where the filter cannot
    be attached; the frames are then ignored in Python, as without it.
    """
    found = _multicast_of(bus)
    if found is None:
        return False
    sock = found[1]
    try:
        attach(sock, filter_program(ids))
    except (OSError, ValueError):
        return False
    return True


def send_target(bus: Any) -> tuple[int, bytes] | None:
    """The socket and destination a python-can IPv4 ``udp_multicast`` bus sends to.

    ``(fd, sockaddr_in)`` for a C caller that sends the bus's datagrams itself (the
    drive twin's SYNC, ``models/csrc/drive.h``), or None for any other bus (an IPv6
    group, a wrapper, another interface): its frames then go through ``bus.send``.
    """
    found = _multicast_of(bus)
    if found is None:
        return None
    mc, sock = found
    dest = getattr(mc, "_send_destination", None)
    if sock.family != socket.AF_INET or not (isinstance(dest, tuple) and len(dest) == 2):
        return None
    try:
        addr = socket.inet_aton(socket.gethostbyname(str(dest[0])))
        port = int(dest[1])
    except (OSError, ValueError):
        return None
    # struct sockaddr_in: family (host order), port and address (network order), zeros
    sockaddr = struct.pack("=H", socket.AF_INET) + struct.pack("!H", port) + addr + bytes(8)
    return sock.fileno(), sockaddr


def datagram_of(msg: Any) -> tuple[bytearray, int] | None:
    """python-can's ``udp_multicast`` datagram of ``msg`` and where its payload sits.

    The datagram is python-can's own encoding (``pack_message``), so bytes written at
    the offset make exactly the datagram ``bus.send`` would send for that payload.
    None if the payload cannot be found once and only once (an encoding not known).
    """
    from can.interfaces.udp_multicast.utils import pack_message

    n = len(msg.data)
    if not 1 <= n <= 8:
        return None
    gram = bytearray(pack_message(msg))
    key = _DATA_KEY + bytes([n])  # "data" as fixstr, then bin 8 of n bytes
    at = gram.find(key)
    if at < 0 or gram.find(key, at + 1) >= 0:
        return None
    return gram, at + len(key)


def c_datagram(msg: Any) -> tuple[bytearray, int, Any]:
    """:func:`datagram_of` for a C caller: ``(datagram, payload offset, ctypes view)``;
    the view's ``ctypes.addressof`` is the datagram's, and it pins the bytearray's size
    (keep the view as long as the C holds the address). ValueError if it has none."""
    found = datagram_of(msg)
    if found is None:
        raise ValueError(f"frame 0x{msg.arbitration_id:03X}: no datagram layout")
    gram, at = found
    return gram, at, (ctypes.c_char * len(gram)).from_buffer(gram)


class DatagramReader:
    """A python-can ``udp_multicast`` bus's frames read straight off its socket.

    ``bus.recv(0)`` costs about 12 µs a frame (a ``select``, ``recvmsg``, msgpack into
    a dict, ``Message(check=True, **dict)``); a cycle that takes six TPDOs per period
    pays that six times between the SYNC and its control step. :meth:`read` returns the
    same ``can.Message`` for about a third of it: a datagram whose bytes, the payload
    left out, are those of one seen before is that one's message (decoded by python-can
    itself, once) with this payload and this kernel timestamp; any other datagram is
    decoded by python-can's ``unpack_message``, as ``bus.recv`` does, and remembered.

    The socket is a duplicate of the bus's, with no timeout (python-can gives its own a
    send timeout, under which a read of an empty socket would wait it out); the reads
    never wait. :meth:`close` closes the duplicate (the bus keeps its own).
    """

    #: the distinct datagram layouts remembered (a sender that varies its timestamp
    #: field makes every datagram new: then the memory is started over when full)
    CACHE = 256

    def __init__(self, mc: Any, sock: socket.socket, bus: Any) -> None:
        self._sock = socket.socket(fileno=os.dup(sock.fileno()))
        self._max = int(mc.max_buffer)
        self._anc = int(mc.received_ancillary_buffer_size)
        self._ts = str(mc.received_timestamp_struct)
        self._fd_ok = getattr(bus, "_can_protocol", None) is can.CanProtocol.CAN_FD
        self._known: dict[bytes, FastCopyMessage] = {}
        self.decoded = 0  # datagrams python-can decoded in full (the rest: from memory)

    @classmethod
    def of(cls, bus: Any) -> DatagramReader | None:
        """A reader for ``bus``, or None: not a ``udp_multicast`` bus, no kernel
        timestamps (python-can then asks for them another way), or receive filters set
        (``bus.recv`` applies them; this reader does not)."""
        found = _multicast_of(bus)
        if found is None or bus.filters or not getattr(found[0], "timestamp_nanosecond", False):
            return None
        return cls(*found, bus)

    def read(self) -> can.Message | None:
        """The next frame waiting on the socket, or None at once if there is none."""
        while True:
            try:
                raw, anc, _, _ = self._sock.recvmsg(self._max, self._anc, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                return None
            except OSError as err:
                raise can.CanOperationError(f"udp_multicast receive failed: {err}") from err
            if len(anc) != 1:
                raise can.CanOperationError("udp_multicast: no kernel timestamp on a datagram")
            sec, nsec = struct.unpack(self._ts, anc[0][2])
            msg = self._message(raw, sec + nsec * 1e-9)
            if msg is not None:
                return msg

    def _message(self, raw: bytes, timestamp: float) -> can.Message | None:
        at = raw.find(_DATA_KEY)
        start = at + len(_DATA_KEY) + 1  # the payload, after its length byte
        skeleton, n = b"", 0
        if at >= 0 and start <= len(raw):
            n = raw[start - 1]
            skeleton = raw[:start] + raw[start + n:]
            known = self._known.get(skeleton)
            if known is not None:
                fast = copy(known)  # a FastCopyMessage: no __init__, no checks again
                fast.data = bytearray(raw[start:start + n])
                fast.timestamp = timestamp
                return fast
        msg = self._decode(raw, timestamp)
        # remembered only where the payload is certain: one "data" key, and python-can's
        # decoded data is exactly the bytes after it
        if msg is not None and skeleton and raw.count(_DATA_KEY) == 1 and \
                bytes(msg.data) == raw[start:start + n]:
            if len(self._known) >= self.CACHE:
                self._known.clear()
            self._known[skeleton] = fast_copy_of(msg)
        return msg

    def _decode(self, raw: bytes, timestamp: float) -> can.Message | None:
        from can.interfaces.udp_multicast.utils import unpack_message

        self.decoded += 1
        try:
            msg = unpack_message(raw, replace={"timestamp": timestamp}, check=True)
        except Exception as err:  # what python-can's own recv raises for it
            raise can.CanOperationError("could not unpack received message") from err
        if msg.is_fd and not self._fd_ok:
            return None  # python-can drops it on a bus without CAN FD
        return msg

    def close(self) -> None:
        """Close the duplicate socket (idempotent)."""
        self._sock.close()


class _Iovec(ctypes.Structure):
    _fields_ = [("iov_base", ctypes.c_void_p), ("iov_len", ctypes.c_size_t)]


class _Msghdr(ctypes.Structure):
    _fields_ = [("msg_name", ctypes.c_void_p), ("msg_namelen", ctypes.c_uint32),
                ("msg_iov", ctypes.POINTER(_Iovec)), ("msg_iovlen", ctypes.c_size_t),
                ("msg_control", ctypes.c_void_p), ("msg_controllen", ctypes.c_size_t),
                ("msg_flags", ctypes.c_int)]


class _Mmsghdr(ctypes.Structure):
    _fields_ = [("msg_hdr", _Msghdr), ("msg_len", ctypes.c_uint)]


class DatagramBatch:
    """A fixed set of frames of a python-can IPv4 ``udp_multicast`` bus, sent together.

    The gateway's six RPDOs of a cycle were six ``bus.send`` calls (msgpack, ``sendto``:
    about 8 µs each here); a batch holds python-can's own datagram of each frame
    (:func:`datagram_of`), the caller packs each payload in place (:meth:`payload`), and
    :meth:`send` hands them all to the kernel in one ``sendmmsg`` (libc, through ctypes,
    the GIL released), on the bus's own socket and group.
    """

    def __init__(self, bus: Any, msgs: list[Any], libc: Any) -> None:
        target = send_target(bus)
        if target is None:
            raise ValueError("not an IPv4 udp_multicast bus")
        fd, sockaddr = target
        self._dest = ctypes.create_string_buffer(sockaddr, len(sockaddr))
        n = len(msgs)
        self._grams: list[bytearray] = []
        self._at: list[int] = []
        self._iov = (_Iovec * n)()
        self._hdr = (_Mmsghdr * n)()
        self._keep: list[Any] = []
        for i, msg in enumerate(msgs):
            gram, at, buf = c_datagram(msg)
            self._keep.append(buf)
            self._grams.append(gram)
            self._at.append(at)
            self._iov[i].iov_base, self._iov[i].iov_len = ctypes.addressof(buf), len(gram)
            h = self._hdr[i].msg_hdr
            h.msg_name, h.msg_namelen = ctypes.addressof(self._dest), len(sockaddr)
            h.msg_iov, h.msg_iovlen = ctypes.pointer(self._iov[i]), 1
        # int sendmmsg(int fd, struct mmsghdr *v, unsigned int n, int flags): libc's own
        # prototype, no declaration here (the arguments go as ctypes objects, built once;
        # ctypes' default return type is int)
        self._sendmmsg = libc.sendmmsg
        self._args = (ctypes.c_int(fd), ctypes.c_void_p(ctypes.addressof(self._hdr)),
                      ctypes.c_uint(n), ctypes.c_int(0))

    @classmethod
    def of(cls, bus: Any, msgs: list[Any]) -> DatagramBatch | None:
        """A batch of ``msgs`` on ``bus``, or None where it cannot be one (another bus,
        a wrapper, no libc ``sendmmsg``, a frame of 0 or more than 8 bytes)."""
        from .realtime import libc

        c = libc()
        if c is None or not msgs or not hasattr(c, "sendmmsg"):
            return None
        try:
            return cls(bus, msgs, c)
        except ValueError:
            return None

    def payload(self, i: int) -> tuple[bytearray, int]:
        """Frame ``i``'s datagram and the offset its payload is packed at."""
        return self._grams[i], self._at[i]

    def send(self) -> int:
        """Send every frame; how many the kernel took (OSError if none, with errno)."""
        rc = int(self._sendmmsg(*self._args))
        if rc < 0:
            err = ctypes.get_errno()
            raise OSError(err, os.strerror(err))
        return rc
