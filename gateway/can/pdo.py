"""SDO access and PDO layouts as a drive has them (CiA 301), for the ``canopen`` backend.

Nothing here assumes the drive is armcosim's own: every COB-ID, frame length and entry
comes from the drive's communication and mapping objects (0x1400/0x1600 receive,
0x1800/0x1A00 transmit), read back by SDO after they are written, or only read when the
mapping is static. Data types come from the CiA 402 profile for the objects the gateway
uses, cross-checked against the EDS where it describes them.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import can
from canopen.objectdictionary import ODArray, ODRecord, ODVariable
from canopen.sdo.exceptions import SdoAbortedError, SdoCommunicationError

from ..drives import cia402 as c
from ..errors import BackendInitError, BackendIOError, BackendTimeoutError

#: SDO abort codes (CiA 301, table "SDO abort codes")
ABORT_NO_OBJECT = 0x06020000
ABORT_NO_SUBINDEX = 0x06090011
ABORT_READ_ONLY = 0x06010002
ABORT_NOT_MAPPABLE = 0x06040041
ABORT_MAPPING_LENGTH = 0x06040042
MISSING_ABORTS = frozenset({ABORT_NO_OBJECT, ABORT_NO_SUBINDEX})

PDO_DISABLED = 1 << 31  # COB-ID bit 31: the PDO does not exist / is not valid
COB_MASK = 0x7FF
MAX_PDOS = 4  # the gateway looks at the first four PDOs of each direction

#: (bits, signed) of the objects the gateway reads or writes, as CiA 402 defines them
PROFILE_TYPES: dict[int, tuple[int, bool]] = {
    c.CONTROLWORD: (16, False), c.STATUSWORD: (16, False), c.MODES_DISPLAY: (8, True),
    c.MODES_OF_OPERATION: (8, True), c.POSITION_ACTUAL: (32, True),
    c.VELOCITY_ACTUAL: (32, True), c.TORQUE_ACTUAL: (16, True), c.TARGET_TORQUE: (16, True),
    c.TARGET_POSITION: (32, True), c.TARGET_VELOCITY: (32, True),
    c.VELOCITY_OFFSET: (32, True), c.TORQUE_OFFSET: (16, True),
}
OBJECT_NAMES = {
    c.CONTROLWORD: "controlword", c.STATUSWORD: "statusword",
    c.MODES_DISPLAY: "modes of operation display", c.POSITION_ACTUAL: "position actual value",
    c.VELOCITY_ACTUAL: "velocity actual value", c.TORQUE_ACTUAL: "torque actual value",
    c.TARGET_TORQUE: "target torque", c.TARGET_POSITION: "target position",
    c.TARGET_VELOCITY: "target velocity", c.VELOCITY_OFFSET: "velocity offset",
    c.TORQUE_OFFSET: "torque offset", c.RATED_TORQUE: "motor rated torque",
    c.SYNC_OVERFLOW: "synchronous counter overflow value", 0x60C2: "interpolation time period",
    c.SUPPORTED_MODES: "supported drive modes", 0x1016: "consumer heartbeat time",
    c.HEARTBEAT_TIME: "producer heartbeat time", c.CYCLE_PERIOD: "communication cycle period",
    c.COB_ID_SYNC: "COB-ID SYNC", 0x1014: "COB-ID EMCY",
}
# CANopen data type codes (CiA 301) -> (bits, signed)
_DATA_TYPES = {0x1: (1, False), 0x2: (8, True), 0x3: (16, True), 0x4: (32, True),
               0x5: (8, False), 0x6: (16, False), 0x7: (32, False)}


def obj(index: int, sub: int = 0) -> str:
    """``0x6041:00 (statusword)``: how messages name an object."""
    name = OBJECT_NAMES.get(index)
    return f"0x{index:04X}:{sub:02X}" + (f" ({name})" if name else "")


class ObjectMissingError(BackendInitError):
    """The drive (or its EDS) has no such object or sub-index."""


class SdoPort:
    """SDO access to one node: raw transfers, errors that name the node, object and cause.

    Values are integers; their size and signedness come from the EDS when it describes
    the object, otherwise from ``size`` / ``signed`` (the profile's types).
    """

    def __init__(self, node: Any, timeout: float) -> None:
        self.node = node
        self.nid = int(node.id)
        self.timeout = timeout
        node.sdo.RESPONSE_TIMEOUT = timeout

    def eds_var(self, index: int, sub: int = 0) -> ODVariable | None:
        """The EDS's description of the object, or None where the EDS is silent."""
        od = self.node.object_dictionary
        try:
            entry = od[index]
        except KeyError:
            return None
        if isinstance(entry, ODVariable):
            return entry if sub == 0 else None
        if isinstance(entry, ODRecord | ODArray):
            try:
                var = entry[sub]
            except KeyError:
                return None
            return var if isinstance(var, ODVariable) else None
        return None

    def in_eds(self, index: int, sub: int = 0) -> bool:
        return self.eds_var(index, sub) is not None

    def _type(self, index: int, sub: int, size: int | None,
              signed: bool | None) -> tuple[int, bool]:
        var = self.eds_var(index, sub)
        if var is not None and var.data_type in _DATA_TYPES:
            bits, sgn = _DATA_TYPES[var.data_type]
            return max(bits, 8) // 8, sgn
        if index in PROFILE_TYPES and sub == 0:
            bits, sgn = PROFILE_TYPES[index]
            return bits // 8, sgn
        return (size or 4), bool(signed)

    def _fail(self, what: str, index: int, sub: int, err: Exception) -> Exception:
        where = f"node {self.nid}: {what} {obj(index, sub)}"
        if isinstance(err, SdoAbortedError):
            cls = ObjectMissingError if err.code in MISSING_ABORTS else BackendInitError
            return cls(f"{where} was aborted by the drive: {err}")
        if isinstance(err, SdoCommunicationError):
            return BackendTimeoutError(f"{where}: no SDO answer within {self.timeout} s ({err})")
        return BackendIOError(f"{where}: {err}")

    def read(self, index: int, sub: int = 0, *, size: int | None = None,
             signed: bool | None = None) -> int:
        """Upload one value. ``ObjectMissingError`` if the drive has no such object."""
        n, sgn = self._type(index, sub, size, signed)
        try:
            data = self.node.sdo.upload(index, sub)
        except (SdoAbortedError, SdoCommunicationError, can.CanError) as err:
            raise self._fail("reading", index, sub, err) from err
        if not data:
            raise BackendInitError(f"node {self.nid}: reading {obj(index, sub)} gave no data")
        return int.from_bytes(bytes(data[:n]), "little", signed=sgn)

    def try_read(self, index: int, sub: int = 0, **kw: Any) -> int | None:
        """Like :meth:`read`, but None where the drive has no such object."""
        try:
            return self.read(index, sub, **kw)
        except ObjectMissingError:
            return None

    def write(self, index: int, sub: int, value: int, *, size: int | None = None,
              signed: bool | None = None) -> None:
        """Download one value (expedited where it fits)."""
        n, sgn = self._type(index, sub, size, signed)
        try:
            data = int(value).to_bytes(n, "little", signed=sgn)
        except OverflowError as err:
            raise BackendInitError(f"node {self.nid}: {value!r} does not fit {obj(index, sub)} "
                                   f"({n} bytes, {'signed' if sgn else 'unsigned'})") from err
        try:
            self.node.sdo.download(index, sub, data)
        except (SdoAbortedError, SdoCommunicationError, can.CanError) as err:
            raise self._fail(f"writing {value!r} to", index, sub, err) from err

    def writable(self, index: int, sub: int) -> bool | None:
        """What the EDS says of write access (None: the EDS is silent)."""
        var = self.eds_var(index, sub)
        if var is None:
            return None
        return str(var.access_type).lower() in ("rw", "wo", "rww", "rwr")


@dataclass(frozen=True)
class Entry:
    """One mapped object: index, sub-index, length in bits, signedness."""

    index: int
    sub: int
    bits: int
    signed: bool

    @property
    def word(self) -> int:
        """The mapping entry as CiA 301 stores it (index << 16 | sub << 8 | bits)."""
        return (self.index << 16) | (self.sub << 8) | self.bits

    @property
    def fmt(self) -> str:
        if self.bits in (8, 16, 32, 64):
            ch = {8: "b", 16: "h", 32: "i", 64: "q"}[self.bits]
            return ch if self.signed else ch.upper()
        if self.bits % 8 == 0:
            return f"{self.bits // 8}x"  # an object the gateway does not decode
        raise ValueError(f"{self.bits}-bit entry")


@dataclass(frozen=True)
class Pdo:
    """One PDO as the drive has it: ``tx`` (drive → gateway) or ``rx``, number 1..512."""

    tx: bool
    number: int
    cob_id: int
    trans_type: int
    entries: tuple[Entry, ...]

    @property
    def comm_index(self) -> int:
        return (0x1800 if self.tx else 0x1400) + self.number - 1

    @property
    def map_index(self) -> int:
        return (0x1A00 if self.tx else 0x1600) + self.number - 1

    @property
    def name(self) -> str:
        return f"{'TPDO' if self.tx else 'RPDO'} {self.number} (0x{self.cob_id:03X})"

    @property
    def size(self) -> int:
        return sum(e.bits for e in self.entries) // 8

    @property
    def synchronous(self) -> bool:
        """Sent (tx) or applied (rx) on every SYNC."""
        return self.trans_type == 1 if self.tx else self.trans_type <= 240

    def indices(self) -> tuple[int, ...]:
        return tuple(e.index for e in self.entries)

    def codec(self) -> struct.Struct:
        return struct.Struct("<" + "".join(e.fmt for e in self.entries))

    def decoded(self) -> tuple[int, ...]:
        """Indices of the entries the codec yields a value for (padding yields none)."""
        return tuple(e.index for e in self.entries if not e.fmt.endswith("x"))


def entry_for(port: SdoPort, index: int, sub: int = 0) -> Entry:
    """The mapping entry of an object the gateway uses, its type checked against the EDS."""
    bits, signed = PROFILE_TYPES[index]
    var = port.eds_var(index, sub)
    if var is not None and var.data_type in _DATA_TYPES:
        eds_bits, eds_signed = _DATA_TYPES[var.data_type]
        if (eds_bits, eds_signed) != (bits, signed):
            raise BackendInitError(
                f"node {port.nid}: the EDS gives {obj(index, sub)} {eds_bits} bits "
                f"{'signed' if eds_signed else 'unsigned'}; CiA 402 defines {bits} bits "
                f"{'signed' if signed else 'unsigned'}")
    return Entry(index, sub, bits, signed)


def mappable(port: SdoPort, index: int, sub: int = 0) -> bool | None:
    """What the EDS says of PDO mapping of the object (None: the EDS is silent)."""
    var = port.eds_var(index, sub)
    return None if var is None else bool(var.pdo_mappable)


def read_pdo(port: SdoPort, tx: bool, number: int) -> Pdo | None:
    """The PDO as the drive has it now; None if the drive has no such PDO or it is off."""
    comm = (0x1800 if tx else 0x1400) + number - 1
    mapi = (0x1A00 if tx else 0x1600) + number - 1
    cob = port.try_read(comm, 1, size=4, signed=False)
    if cob is None or cob & PDO_DISABLED:
        return None
    trans = port.try_read(comm, 2, size=1, signed=False)
    count = port.try_read(mapi, 0, size=1, signed=False)
    if count is None:
        return None
    entries = []
    for sub in range(1, count + 1):
        word = port.read(mapi, sub, size=4, signed=False)
        index, osub, bits = word >> 16, (word >> 8) & 0xFF, word & 0xFF
        if index in PROFILE_TYPES and osub == 0:
            entry = entry_for(port, index, osub)
            if entry.bits != bits:
                raise BackendInitError(
                    f"node {port.nid}: {obj(mapi, sub)} maps {obj(index, osub)} with {bits} "
                    f"bits; CiA 402 defines {entry.bits}")
        else:
            var = port.eds_var(index, osub)
            signed = var is not None and _DATA_TYPES.get(int(var.data_type or 0), (0, False))[1]
            entry = Entry(index, osub, bits, signed)
        if bits == 0 or bits % 8:
            raise BackendInitError(f"node {port.nid}: {obj(mapi, sub)} maps {obj(index, osub)}"
                                   f" with {bits} bits: expected whole bytes")
        entries.append(entry)
    pdo = Pdo(tx, number, cob & COB_MASK, 255 if trans is None else trans, tuple(entries))
    if pdo.size > 8:
        raise BackendInitError(f"node {port.nid}: {pdo.name} maps {pdo.size} bytes: a CAN "
                               "frame holds 8")
    return pdo


def read_pdos(port: SdoPort, tx: bool) -> list[Pdo]:
    """Every enabled PDO of one direction among the first :data:`MAX_PDOS`."""
    return [p for n in range(1, MAX_PDOS + 1) if (p := read_pdo(port, tx, n)) is not None]


def write_pdo(port: SdoPort, pdo: Pdo, *, event_timer_ms: int | None = None) -> None:
    """Write one PDO by the CiA 301 procedure, then read it back and compare.

    Disable (COB-ID bit 31), clear the mapping (sub 0 = 0), write the entries, set the
    count, the transmission type (and event timer), enable with the COB-ID.
    """
    for e in pdo.entries:
        if mappable(port, e.index, e.sub) is False:
            raise BackendInitError(f"node {port.nid}: the EDS says {obj(e.index, e.sub)} "
                                   f"cannot be mapped to a PDO ({pdo.name})")
    port.write(pdo.comm_index, 1, pdo.cob_id | PDO_DISABLED, size=4, signed=False)
    port.write(pdo.map_index, 0, 0, size=1, signed=False)
    for sub, e in enumerate(pdo.entries, start=1):
        try:
            port.write(pdo.map_index, sub, e.word, size=4, signed=False)
        except BackendInitError as err:
            raise BackendInitError(f"{err} (mapping {obj(e.index, e.sub)} into {pdo.name})"
                                   ) from err
    port.write(pdo.map_index, 0, len(pdo.entries), size=1, signed=False)
    port.write(pdo.comm_index, 2, pdo.trans_type, size=1, signed=False)
    if event_timer_ms is not None and port.try_read(pdo.comm_index, 5, size=2) is not None:
        port.write(pdo.comm_index, 5, event_timer_ms, size=2, signed=False)
    port.write(pdo.comm_index, 1, pdo.cob_id, size=4, signed=False)
    back = read_pdo(port, pdo.tx, pdo.number)
    if back != pdo:
        raise BackendInitError(f"node {port.nid}: {pdo.name} reads back as "
                               f"{describe(back)}, written {describe(pdo)}")


def disable_pdo(port: SdoPort, tx: bool, number: int) -> None:
    """Switch a PDO off (COB-ID bit 31) if the drive has it and it is on."""
    comm = (0x1800 if tx else 0x1400) + number - 1
    cob = port.try_read(comm, 1, size=4, signed=False)
    if cob is not None and not cob & PDO_DISABLED:
        port.write(comm, 1, cob | PDO_DISABLED, size=4, signed=False)


def describe(pdo: Pdo | None) -> str:
    if pdo is None:
        return "off"
    body = ", ".join(f"0x{e.index:04X}:{e.sub:02X}/{e.bits}" for e in pdo.entries)
    return f"COB-ID 0x{pdo.cob_id:03X}, type {pdo.trans_type}, [{body}]"


def find(pdos: Iterable[Pdo], index: int) -> list[Pdo]:
    return [p for p in pdos if index in p.indices()]


def static_mapping(port: SdoPort, numbers: Sequence[tuple[bool, int]]) -> bool:
    """True where the EDS marks the mapping read-only (the drive's mapping is fixed)."""
    for tx, n in numbers:
        mapi = (0x1A00 if tx else 0x1600) + n - 1
        if port.writable(mapi, 1) is False or port.writable(mapi, 0) is False:
            return True
    return False
