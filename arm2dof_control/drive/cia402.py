"""The CiA 402 drive state machine, its control/status words and the objects we use. Pure.

Sources: CiA 402 (IEC 61800-7-201/-301), "Device profile for drives and motion control",
the power drive system (PDS) finite state automaton; CiA 301 for the communication
objects (SYNC, heartbeat, identity, EMCY). Where the maxon EPOS4 firmware specification
is the source of a fact (manufacturer-specific objects, behaviour or units), :data:`OBJECTS`
says so; every index, type and access there is maxon's own (the fact table
test/data/epos4_objects.csv, from maxon's EDS and an EPOS Studio DCF); no meaning or unit is
checked on a real drive yet (docs/hardware.md).

Both sides use this module: the master (:mod:`arm2dof_control.drive.canopen.master`) decodes
statuswords and chooses the next controlword on the way to *Operation enabled*; the
emulated drive (:mod:`arm2dof_sim.emulated_drive`) applies controlwords with
:func:`transition` and reports :func:`statusword`. The tests check both tables against the
standard's bit patterns written out by hand.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class State(str, Enum):
    """The eight PDS states of CiA 402 (and ``UNKNOWN`` for a statusword matching none)."""

    NOT_READY = "not_ready_to_switch_on"
    SWITCH_ON_DISABLED = "switch_on_disabled"
    READY = "ready_to_switch_on"
    SWITCHED_ON = "switched_on"
    OPERATION_ENABLED = "operation_enabled"
    QUICK_STOP_ACTIVE = "quick_stop_active"
    FAULT_REACTION_ACTIVE = "fault_reaction_active"
    FAULT = "fault"
    UNKNOWN = "unknown"


# Statusword 0x6041 bits (CiA 402): 0 ready to switch on, 1 switched on, 2 operation enabled,
# 3 fault, 4 voltage enabled, 5 quick stop (active low), 6 switch on disabled, 7 warning,
# 9 remote, 10 target reached, 11 internal limit active, 12-13 operation-mode specific.
SW_READY = 1 << 0
SW_SWITCHED_ON = 1 << 1
SW_OPERATION_ENABLED = 1 << 2
SW_FAULT = 1 << 3
SW_VOLTAGE_ENABLED = 1 << 4
SW_QUICK_STOP = 1 << 5
SW_SWITCH_ON_DISABLED = 1 << 6
SW_WARNING = 1 << 7
SW_REMOTE = 1 << 9
SW_TARGET_REACHED = 1 << 10
SW_INTERNAL_LIMIT = 1 << 11

#: ``(mask, value, state)``: the state is the one whose masked bits equal ``value``
#: (CiA 402, statusword state coding; bits 0-3, 5, 6).
STATE_CODING: tuple[tuple[int, int, State], ...] = (
    (0x4F, 0x00, State.NOT_READY),
    (0x4F, 0x40, State.SWITCH_ON_DISABLED),
    (0x6F, 0x21, State.READY),
    (0x6F, 0x23, State.SWITCHED_ON),
    (0x6F, 0x27, State.OPERATION_ENABLED),
    (0x6F, 0x07, State.QUICK_STOP_ACTIVE),
    (0x4F, 0x0F, State.FAULT_REACTION_ACTIVE),
    (0x4F, 0x08, State.FAULT),
)

# Controlword 0x6040 bits (CiA 402): 0 switch on, 1 enable voltage, 2 quick stop (active
# low), 3 enable operation, 7 fault reset (rising edge), 8 halt.
CW_SWITCH_ON = 1 << 0
CW_ENABLE_VOLTAGE = 1 << 1
CW_QUICK_STOP = 1 << 2
CW_ENABLE_OPERATION = 1 << 3
CW_FAULT_RESET = 1 << 7
CW_HALT = 1 << 8

#: Device control commands (CiA 402): the controlword written for each.
SHUTDOWN = CW_QUICK_STOP | CW_ENABLE_VOLTAGE  # 0x06
SWITCH_ON = SHUTDOWN | CW_SWITCH_ON  # 0x07
ENABLE_OPERATION = SWITCH_ON | CW_ENABLE_OPERATION  # 0x0F
DISABLE_VOLTAGE = 0x00
QUICK_STOP = CW_ENABLE_VOLTAGE  # 0x02
DISABLE_OPERATION = SWITCH_ON  # 0x07
FAULT_RESET = CW_FAULT_RESET  # 0x80 (the 0 -> 1 edge of bit 7 resets)


class Command(str, Enum):
    """A device control command, as decoded from a controlword by the drive."""

    SHUTDOWN = "shutdown"
    SWITCH_ON = "switch_on"
    ENABLE_OPERATION = "enable_operation"
    DISABLE_VOLTAGE = "disable_voltage"
    QUICK_STOP = "quick_stop"
    FAULT_RESET = "fault_reset"
    NONE = "none"


def decode_state(statusword: int) -> State:
    """The PDS state a statusword reports (CiA 402 state coding)."""
    for mask, val, state in STATE_CODING:
        if statusword & mask == val:
            return state
    return State.UNKNOWN


def decode_command(controlword: int, previous: int) -> Command:
    """The command a controlword gives a drive (CiA 402 command coding; the fault reset is
    the rising edge of bit 7 against ``previous``)."""
    if controlword & CW_FAULT_RESET and not previous & CW_FAULT_RESET:
        return Command.FAULT_RESET
    low = controlword & 0x0F
    if not low & CW_ENABLE_VOLTAGE:  # xxxx xx0x
        return Command.DISABLE_VOLTAGE
    if not low & CW_QUICK_STOP:  # xxxx x01x
        return Command.QUICK_STOP
    if low & 0x07 == 0x06:  # xxxx x110
        return Command.SHUTDOWN
    if low == 0x07:  # xxxx 0111
        return Command.SWITCH_ON
    if low == 0x0F:  # xxxx 1111
        return Command.ENABLE_OPERATION
    return Command.NONE


#: The transitions of the PDS state machine a controlword triggers (CiA 402 numbering):
#: ``(from state, command) -> to state``. Transitions 0, 1 (power-up) and 13, 14 (fault)
#: are not caused by a command; see :func:`transition`.
TRANSITIONS: dict[tuple[State, Command], State] = {
    (State.SWITCH_ON_DISABLED, Command.SHUTDOWN): State.READY,  # 2
    (State.READY, Command.SWITCH_ON): State.SWITCHED_ON,  # 3
    (State.READY, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,  # 3 + 4
    (State.SWITCHED_ON, Command.ENABLE_OPERATION): State.OPERATION_ENABLED,  # 4
    (State.OPERATION_ENABLED, Command.SWITCH_ON): State.SWITCHED_ON,  # 5 (disable operation)
    (State.SWITCHED_ON, Command.SHUTDOWN): State.READY,  # 6
    (State.READY, Command.QUICK_STOP): State.SWITCH_ON_DISABLED,  # 7
    (State.READY, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,  # 7
    (State.OPERATION_ENABLED, Command.SHUTDOWN): State.READY,  # 8
    (State.OPERATION_ENABLED, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,  # 9
    (State.SWITCHED_ON, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,  # 10
    (State.SWITCHED_ON, Command.QUICK_STOP): State.SWITCH_ON_DISABLED,  # 10
    (State.OPERATION_ENABLED, Command.QUICK_STOP): State.QUICK_STOP_ACTIVE,  # 11
    (State.QUICK_STOP_ACTIVE, Command.DISABLE_VOLTAGE): State.SWITCH_ON_DISABLED,  # 12
    (State.FAULT, Command.FAULT_RESET): State.SWITCH_ON_DISABLED,  # 15
}


def transition(state: State, command: Command) -> State:
    """The state after ``command`` in ``state`` (unchanged where the standard defines no
    transition for it). Quick stop active leaves only by disable voltage (12) here: with a
    quick stop option code (0x605A) below 5 the drive also goes to switch on disabled by
    itself once stopped (:data:`QUICK_STOP_OPTIONS`; the emulator models that)."""
    return TRANSITIONS.get((state, command), state)


def statusword(state: State, *, warning: bool = False, remote: bool = True) -> int:
    """The statusword a drive reports in ``state`` (bit 4 voltage enabled set where the
    power stage is on: ready to switch on and up, and in quick stop)."""
    codes = {s: v for _, v, s in STATE_CODING}
    if state not in codes:
        raise ValueError(f"no statusword for state {state!r}")
    sw = codes[state]
    if state in (
        State.READY,
        State.SWITCHED_ON,
        State.OPERATION_ENABLED,
        State.QUICK_STOP_ACTIVE,
    ):
        sw |= SW_VOLTAGE_ENABLED
    if state in (State.SWITCH_ON_DISABLED, State.NOT_READY, State.FAULT):
        sw &= ~SW_QUICK_STOP  # (don't care in these states; reported as 0)
    if warning:
        sw |= SW_WARNING
    if remote:
        sw |= SW_REMOTE
    return sw


def next_controlword(state: State, *, fault_reset_high: bool = False) -> int | None:
    """The controlword that moves a drive one step towards *Operation enabled* from
    ``state``; None once there. From *Fault* it is the fault reset, which the drive takes on
    the rising edge of bit 7: if the last controlword sent had bit 7 set
    (``fault_reset_high``), this returns ``DISABLE_VOLTAGE`` first so the next reset is an
    edge."""
    if state is State.OPERATION_ENABLED:
        return None
    if state is State.FAULT:
        return DISABLE_VOLTAGE if fault_reset_high else FAULT_RESET
    if state in (State.SWITCH_ON_DISABLED, State.NOT_READY):
        return SHUTDOWN
    if state is State.READY:
        return SWITCH_ON
    if state is State.SWITCHED_ON:
        return ENABLE_OPERATION
    if state is State.QUICK_STOP_ACTIVE:
        return DISABLE_VOLTAGE
    return SHUTDOWN  # fault reaction active / unknown: wait in a harmless command


def is_disabled(state: State) -> bool:
    """True if the power stage cannot produce torque in ``state`` (switch on disabled, ready
    to switch on, not ready, fault)."""
    return state in (State.SWITCH_ON_DISABLED, State.READY, State.NOT_READY, State.FAULT)


#: Quick stop option codes (0x605A), CiA 402's meanings: what the drive does on the quick stop
#: command (controlword 0x02) or on an abort connection (0x6007 = 3). Codes 1-4 end in
#: *Switch on disabled* (power stage off), 5-8 stay in *Quick stop active* (powered); 0
#: disables at once. maxon's files give the EPOS4 default, 6 (EDS fw 0x0110, DCF fw 0x0170,
#: test/data/epos4_objects.csv), and no value range; which codes an EPOS4 accepts in CST,
#: and whether its "slow down" in CST is velocity-controlled on 0x6085, is not in either file
#: and was not found in maxon's documents (docs/hardware.md, "Quick stop and gravity").
QUICK_STOP_OPTIONS: dict[int, str] = {
    0: "disable drive function",
    1: "slow down on slow-down ramp, then switch on disabled",
    2: "slow down on quick-stop ramp, then switch on disabled",
    3: "slow down on current limit, then switch on disabled",
    4: "slow down on voltage limit, then switch on disabled",
    5: "slow down on slow-down ramp, stay in quick stop active",
    6: "slow down on quick-stop ramp, stay in quick stop active",
    7: "slow down on current limit, stay in quick stop active",
    8: "slow down on voltage limit, stay in quick stop active",
}


def quick_stop_stays(code: int) -> bool:
    """True if quick stop option ``code`` keeps the drive in *Quick stop active* (powered,
    holding standstill) once stopped, instead of switching the power stage off (CiA 402:
    codes 5-8)."""
    return 5 <= code <= 8


#: Modes of operation (0x6060 / 0x6061, CiA 402): the one we use.
MODE_CST = 10  # cyclic synchronous torque


@dataclass(frozen=True)
class ObjectInfo:
    """One object-dictionary entry the master or the emulator uses.

    ``source``: where its index and meaning come from; ``checked``: verified on a real
    drive (no entry is, see docs/hardware.md); ``unit``: how the value is scaled.
    """

    name: str
    index: int
    subindex: int
    data_type: str
    access: str
    unit: str
    source: str
    checked: bool = False


def _o(name: str, index: int, sub: int, dt: str, access: str, unit: str, src: str) -> ObjectInfo:
    return ObjectInfo(name, index, sub, dt, access, unit, src)


_CIA301 = "CiA 301 standard"
_CIA402 = "CiA 402 standard"
#: Where each object's index, type and access are taken from: maxon's EDS (firmware 0x0110)
#: and an EPOS Studio DCF (firmware 0x0170), in test/data/epos4_objects.csv (provenance in
#: its header; a test checks every entry here against both).
_FILES = "EPOS4 EDS fw 0x0110 + DCF fw 0x0170 (test/data/epos4_objects.csv)"
_FILE_0170 = "EPOS4 DCF fw 0x0170 only (test/data/epos4_objects.csv)"
#: maxon EPOS4 Firmware Specification, the object's entry in its chapter "Object
#: dictionary" (the chapter lists objects by index); units there are unchecked on a drive.
_SPEC = "EPOS4 Firmware Specification, object dictionary"
_I2T = "maxon support article 4412763373970 (I2t: 0x3001:01/02/04, 0x30D1:01)"

#: Every object used, by key. Index, subindex, type and access are the vendor files'
#: (see :data:`_FILES`); what replaced CiA 402 objects the EPOS4 lacks (0x1006, 0x6072,
#: 0x6075, 0x6078) is in docs/hardware.md, "Objects".
OBJECTS: dict[str, ObjectInfo] = {
    o.name: o
    for o in (
        _o("device_type", 0x1000, 0, "UNSIGNED32", "ro", "", f"{_CIA301}; {_FILES}"),
        _o("error_register", 0x1001, 0, "UNSIGNED8", "ro", "", f"{_CIA301}; {_FILES}"),
        _o(
            "error_history_1",
            0x1003,
            1,
            "UNSIGNED32",
            "ro",
            "latest EMCY code in bits 0-15",
            f"{_CIA301}; {_FILES}",
        ),
        _o("cob_id_sync", 0x1005, 0, "UNSIGNED32", "const", "COB-ID (0x80)", _FILES),
        _o("device_name", 0x1008, 0, "VISIBLE_STRING", "ro", "'EPOS4'", f"{_CIA301}; {_FILES}"),
        _o(
            "consumer_heartbeat",
            0x1016,
            1,
            "UNSIGNED32",
            "rw",
            "producer node id << 16 | ms (0: off)",
            f"{_CIA301}; {_FILES}",
        ),
        _o(
            "abort_connection",
            0x6007,
            0,
            "INTEGER16",
            "rw",
            "code (vendor default 3: quick stop)",
            f"{_CIA402}; {_FILES}",
        ),
        _o("heartbeat_time", 0x1017, 0, "UNSIGNED16", "rw", "ms", f"{_CIA301}; {_FILES}"),
        _o("vendor_id", 0x1018, 1, "UNSIGNED32", "ro", "", f"{_FILES}: 0x000000FB"),
        _o(
            "product_code",
            0x1018,
            2,
            "UNSIGNED32",
            "ro",
            "hardware version << 16",
            f"{_FILES}: 0x65510000 (50/8), 0x60500000 (24/1.5); 0x65520000 (50/15) in a "
            "second DCF of the same repository",
        ),
        _o("revision", 0x1018, 3, "UNSIGNED32", "ro", "firmware << 16", _FILES),
        _o("serial", 0x1018, 4, "UNSIGNED32", "ro", "", _FILES),
        _o(
            "sensors_configuration",
            0x3000,
            1,
            "UNSIGNED32",
            "rw",
            "bit field (Hall sensors: 0x00100000, unchecked)",
            f"{_FILES}; {_SPEC}, 0x3000 Axis configuration",
        ),
        _o(
            "main_sensor_resolution",
            0x3000,
            5,
            "UNSIGNED32",
            "ro",
            "increments per motor revolution",
            f"{_FILES}; {_SPEC}, 0x3000 Axis configuration",
        ),
        _o(
            "nominal_current",
            0x3001,
            1,
            "UNSIGNED32",
            "rww",
            "mA",
            f"{_FILES}; {_SPEC}, 0x3001 Motor data; {_I2T}",
        ),
        _o(
            "output_current_limit",
            0x3001,
            2,
            "UNSIGNED32",
            "rww",
            "mA",
            f"{_FILES}; {_SPEC}, 0x3001 Motor data; {_I2T}",
        ),
        _o(
            "pole_pairs",
            0x3001,
            3,
            "UNSIGNED8",
            "rw",
            "",
            f"{_FILES}; {_SPEC}, 0x3001 Motor data",
        ),
        _o(
            "torque_constant",
            0x3001,
            5,
            "UNSIGNED32",
            "rw",
            "uN m/A (the DCF: 86 mA x 55736 = 4793 uN m in 0x6076)",
            f"{_FILES}; {_SPEC}, 0x3001 Motor data",
        ),
        _o(
            "current_actual",
            0x30D1,
            2,
            "INTEGER32",
            "ro",
            "mA",
            f"{_FILES}; {_SPEC}, 0x30D1 Current actual values",
        ),
        _o("controlword", 0x6040, 0, "UNSIGNED16", "rw", "bits", f"{_CIA402}; {_FILES}"),
        _o("statusword", 0x6041, 0, "UNSIGNED16", "ro", "bits", f"{_CIA402}; {_FILES}"),
        _o(
            "quick_stop_option",
            0x605A,
            0,
            "INTEGER16",
            "rw",
            "code (vendor default 6; QUICK_STOP_OPTIONS)",
            f"{_CIA402}; {_FILES} (no value range); {_SPEC}, 0x605A (not read: the CST "
            "behaviour is unchecked, docs/hardware.md)",
        ),
        _o("mode", 0x6060, 0, "INTEGER8", "rww", "10 = CST", f"{_CIA402}; {_FILES}"),
        _o("mode_display", 0x6061, 0, "INTEGER8", "ro", "10 = CST", f"{_CIA402}; {_FILES}"),
        _o("position_actual", 0x6064, 0, "INTEGER32", "ro", "increments", f"{_CIA402}; {_FILES}"),
        _o(
            "velocity_actual",
            0x606C,
            0,
            "INTEGER32",
            "ro",
            "motor rpm (0x60A9 vendor default 0x00B44700)",
            f"{_CIA402}; {_FILES}; {_SPEC}, 0x60A9 SI unit velocity",
        ),
        _o(
            "target_torque",
            0x6071,
            0,
            "INTEGER16",
            "rww",
            "per mille of 0x6076",
            f"{_CIA402}; {_FILES}",
        ),
        _o(
            "rated_torque",
            0x6076,
            0,
            "UNSIGNED32",
            "rw",
            "uN m (profile rated_torque_unit)",
            f"{_CIA402}; {_FILES}; {_SPEC}, 0x6076",
        ),
        _o(
            "torque_actual",
            0x6077,
            0,
            "INTEGER16",
            "ro",
            "per mille of 0x6076",
            f"{_CIA402}; {_FILES}",
        ),
        _o(
            "interpolation_period",
            0x60C2,
            1,
            "UNSIGNED8",
            "rww",
            "period in units of 10^(0x60C2:02) s",
            f"{_CIA402}; {_FILE_0170}; {_SPEC}, 0x60C2 Interpolation time period",
        ),
        _o(
            "interpolation_index",
            0x60C2,
            2,
            "INTEGER8",
            "rww",
            "exponent (vendor default -3: ms)",
            f"{_CIA402}; {_FILE_0170}; {_SPEC}, 0x60C2 Interpolation time period",
        ),
        _o(
            "supported_modes",
            0x6502,
            0,
            "UNSIGNED32",
            "ro",
            "bits (bit 9: CST)",
            f"{_CIA402}; {_FILES}",
        ),
    )
}

#: Objects only some EPOS4 firmware has: configure skips them where the drive lacks them
#: (0x60C2 is in the 0x0170 DCF and not in the 0x0110 EDS).
OPTIONAL: frozenset[str] = frozenset({"interpolation_period", "interpolation_index"})

#: EMCY error codes and their texts from the EPOS4's error list (maxon EPOS4 Firmware
#: Specification, "Error code overview"; the texts as three independent public EPOS4
#: drivers transcribe it, the PDF itself not read here): what the master names in a fault.
EMCY_TEXT: dict[int, str] = {
    0x0000: "No error",
    0x1000: "Generic error",
    **{c: "Generic initialization error" for c in range(0x1080, 0x1089)},
    0x1090: "Firmware incompatibility error",
    0x2310: "Overcurrent error",
    0x2320: "Power stage protection error",
    0x3210: "Overvoltage error",
    0x3220: "Undervoltage error",
    0x4210: "Thermal overload error",
    0x4380: "Thermal motor overload error",
    0x5113: "Logic supply voltage too low error",
    0x5280: "Hardware defect error",
    0x5281: "Hardware incompatibility error",
    **{c: "Hardware error" for c in range(0x5480, 0x5484)},
    0x6080: "Sign of life error",
    0x6081: "Extension 1 watchdog error",
    **{c: "Internal software error" for c in range(0x6180, 0x61F1)},
    0x6320: "Software parameter error",
    0x6380: "Persistent parameter corrupt error",
    0x7320: "Position sensor error",
    0x7380: "Position sensor breach error",
    0x7381: "Position sensor resolution error",
    0x7382: "Position sensor index error",
    0x7388: "Hall sensor error",
    0x7389: "Hall sensor not found error",
    0x738A: "Hall angle detection error",
    0x738C: "SSI sensor error",
    0x738D: "SSI sensor frame error",
    0x7390: "Missing main sensor error",
    0x7391: "Missing commutation sensor error",
    0x7392: "Main sensor direction error",
    0x8110: "CAN overrun error (object lost)",
    0x8111: "CAN overrun error",
    0x8120: "CAN passive mode error",
    0x8130: "CAN heartbeat error",
    0x8150: "CAN PDO COB-ID collision",
    0x81FD: "CAN bus turned off",
    0x81FE: "CAN Rx queue overflow",
    0x81FF: "CAN Tx queue overflow",
    0x8210: "CAN PDO length error",
    0x8250: "RPDO timeout",
    0x8611: "Following error",
    0x8A80: "Negative limit switch error",
    0x8A81: "Positive limit switch error",
    0x8A82: "Software position limit error",
    0x8A88: "STO error",
    0xFF01: "System overloaded error",
    0xFF02: "Watchdog error",
    0xFF0B: "System peak overloaded error",
    0xFF10: "Controller gain error",
}


def emcy_text(code: int) -> str:
    """The EPOS4's text for EMCY ``code``, else its CiA 301 class (high byte)."""
    if code in EMCY_TEXT:
        return EMCY_TEXT[code]
    classes = {
        0x10: "generic",
        0x20: "current",
        0x21: "current, device input side",
        0x22: "current inside the device",
        0x23: "current, device output side",
        0x30: "voltage",
        0x40: "temperature",
        0x50: "device hardware",
        0x60: "device software",
        0x70: "additional modules",
        0x73: "sensor",
        0x80: "monitoring",
        0x81: "communication",
        0x86: "control",
        0x90: "external error",
        0xFF: "device specific",
    }
    for key in (code >> 8, (code >> 12) << 4):
        if key in classes:
            return classes[key]
    return "unknown error"
