"""CiA 402 (IEC 61800-7-201) drive profile: states, statusword, controlword, modes.

Shared by the gateway (which commands and decodes) and the simulated drive (which
decodes and answers), so both sides read the same table.
"""

from __future__ import annotations

from enum import Enum

from canopen.emcy import EmcyError

# ---- object indices (CiA 301 communication, CiA 402 drive profile)
DEVICE_TYPE = 0x1000
ERROR_REGISTER = 0x1001
ERROR_FIELD = 0x1003
COB_ID_SYNC = 0x1005
CYCLE_PERIOD = 0x1006  # µs
HEARTBEAT_TIME = 0x1017  # ms
SYNC_OVERFLOW = 0x1019
RPDO_COMM, RPDO_MAP = 0x1400, 0x1600
TPDO_COMM, TPDO_MAP = 0x1800, 0x1A00
INNER_STEPS = 0x2000  # manufacturer: inner loop steps per SYNC
COUNTS_PER_METRE = 0x2001  # manufacturer: linear scale (0: the motor encoder)
ERROR_CODE = 0x603F
CONTROLWORD = 0x6040
STATUSWORD = 0x6041
QUICK_STOP_OPTION = 0x605A
FAULT_REACTION_OPTION = 0x605E
MODES_OF_OPERATION = 0x6060
MODES_DISPLAY = 0x6061
POSITION_ACTUAL = 0x6064
FOLLOWING_ERROR_WINDOW = 0x6065
VELOCITY_ACTUAL = 0x606C
TARGET_TORQUE = 0x6071
MAX_TORQUE = 0x6072
RATED_TORQUE = 0x6076  # mN·m
TORQUE_ACTUAL = 0x6077
TARGET_POSITION = 0x607A
POLARITY = 0x607E
QUICK_STOP_DECELERATION = 0x6085
ENCODER_RESOLUTION = 0x608F
GEAR_RATIO = 0x6091
VELOCITY_OFFSET = 0x60B1
TORQUE_OFFSET = 0x60B2
TARGET_VELOCITY = 0x60FF
SUPPORTED_MODES = 0x6502

#: device type of a CiA 402 servo drive (profile 402, additional information 2)
DEVICE_TYPE_SERVO = 0x00020192

#: modes of operation (0x6060)
MODES = {"csp": 8, "csv": 9, "cst": 10}
MODE_NAMES = {v: k for k, v in MODES.items()}
SUPPORTED_MODES_BITS = (1 << 7) | (1 << 8) | (1 << 9)  # csp, csv, cst

#: EMCY error codes (CiA 301 table "emergency error codes", CiA 402 annex) whose class
#: name alone would not tell a user what happened ("Monitoring" for a heartbeat loss)
EMCY_NAMES = {
    0x8110: "CAN overrun (objects lost)",
    0x8120: "CAN in error passive mode",
    0x8130: "life guard or heartbeat error",
    0x8140: "recovered from bus off",
    0x8150: "CAN-ID collision",
    0x8210: "PDO not processed due to length error",
    0x8220: "PDO length exceeded",
    0x8240: "unexpected SYNC data length",
    0x8250: "RPDO timeout",
    0x8611: "following error",
    0x8700: "sync controller",
}


def emcy_text(code: int) -> str:
    """A name for an EMCY error code: the table above, else canopen's code class."""
    if code in EMCY_NAMES:
        return EMCY_NAMES[code]
    return EmcyError(code, 0, b"", 0.0).get_desc() or "unknown"


class State(Enum):
    """The CiA 402 power state machine."""

    NOT_READY_TO_SWITCH_ON = "NOT READY TO SWITCH ON"
    SWITCH_ON_DISABLED = "SWITCH ON DISABLED"
    READY_TO_SWITCH_ON = "READY TO SWITCH ON"
    SWITCHED_ON = "SWITCHED ON"
    OPERATION_ENABLED = "OPERATION ENABLED"
    QUICK_STOP_ACTIVE = "QUICK STOP ACTIVE"
    FAULT_REACTION_ACTIVE = "FAULT REACTION ACTIVE"
    FAULT = "FAULT"


# (mask, value, state): the statusword patterns of CiA 402, table "state coding"
_PATTERNS = (
    (0x4F, 0x00, State.NOT_READY_TO_SWITCH_ON),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY_TO_SWITCH_ON),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
)

SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_QUICK_STOP = 1 << 5  # 0: quick stop active
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_FOLLOWING_ERROR = 1 << 13

#: the statusword a drive reports in each state (bit 9 remote set)
STATUSWORD_OF = {
    State.NOT_READY_TO_SWITCH_ON: 0x0000,
    State.SWITCH_ON_DISABLED: 0x0240,
    State.READY_TO_SWITCH_ON: 0x0231,
    State.SWITCHED_ON: 0x0233,
    State.OPERATION_ENABLED: 0x0237,
    State.QUICK_STOP_ACTIVE: 0x0217,
    State.FAULT_REACTION_ACTIVE: 0x021F,
    State.FAULT: 0x0208,
}

# ---- controlword commands (bits 7, 3, 2, 1, 0)
CW_SHUTDOWN = 0x0006
CW_SWITCH_ON = 0x0007
CW_ENABLE_OPERATION = 0x000F
CW_DISABLE_VOLTAGE = 0x0000
CW_QUICK_STOP = 0x0002
CW_DISABLE_OPERATION = 0x0007
CW_FAULT_RESET = 0x0080

#: quick stop option codes (0x605A) after which the drive stays in QUICK STOP ACTIVE
QUICK_STOP_STAYS = frozenset({5, 6, 7, 8})

#: power-stage states: the motor is driven (otherwise the holding brake is on)
POWERED = frozenset({State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE,
                     State.FAULT_REACTION_ACTIVE})


def decode_statusword(sw: int) -> State:
    """The state a statusword encodes (unknown patterns read as NOT READY TO SWITCH ON)."""
    for mask, value, state in _PATTERNS:
        if sw & mask == value:
            return state
    return State.NOT_READY_TO_SWITCH_ON


def command_name(cw: int) -> str:
    """The controlword command, for messages."""
    if cw & 0x80:
        return "fault reset"
    if cw & 0x02 == 0:
        return "disable voltage"
    if cw & 0x04 == 0:
        return "quick stop"
    if cw & 0x01 == 0:
        return "shutdown"
    return "enable operation" if cw & 0x08 else "switch on"


def next_state(state: State, cw: int, previous_cw: int, quick_stop_option: int) -> State:
    """The drive's state after it receives controlword ``cw`` (CiA 402 transitions).

    Fault reset acts on the rising edge of bit 7; faults themselves are raised by
    the drive (transitions 13, 14), not by a controlword.
    """
    if state is State.FAULT:
        rising = bool(cw & 0x80) and not previous_cw & 0x80
        return State.SWITCH_ON_DISABLED if rising else state  # 15
    if state in (State.FAULT_REACTION_ACTIVE, State.NOT_READY_TO_SWITCH_ON) or cw & 0x80:
        return state
    cmd = command_name(cw)
    if cmd == "disable voltage":
        return State.SWITCH_ON_DISABLED  # 7, 9, 10, 12
    if state is State.QUICK_STOP_ACTIVE:
        if cmd == "enable operation" and quick_stop_option in QUICK_STOP_STAYS:
            return State.OPERATION_ENABLED  # 16
        return state
    if cmd == "quick stop":
        if state is State.OPERATION_ENABLED:
            return State.QUICK_STOP_ACTIVE  # 11
        return State.SWITCH_ON_DISABLED  # 7, 10
    if cmd == "shutdown":
        return State.READY_TO_SWITCH_ON  # 2, 6, 8
    if cmd == "switch on":
        if state in (State.READY_TO_SWITCH_ON, State.OPERATION_ENABLED):
            return State.SWITCHED_ON  # 3, 5
        return state
    # enable operation
    if state in (State.READY_TO_SWITCH_ON, State.SWITCHED_ON):
        return State.OPERATION_ENABLED  # 3 + 4, 4
    return state
