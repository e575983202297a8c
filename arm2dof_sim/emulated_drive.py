"""One emulated CiA 402 drive (an EPOS4 in CST) of :mod:`arm2dof_sim.drive_emulator`.

The drive is a :class:`canopen.LocalNode` (SDO server, NMT slave, heartbeat and EMCY
producer) whose object dictionary the emulator loaded from a vendor description, so it
refuses an object, type or access a real EPOS4 lacks (SDO abort), and a PDO mapping entry
for an object that is missing, not mappable or of another size. It honours the PDO mapping
the master wrote (it reads 0x1600/0x1A00 back when the node goes operational), so a wrong
mapping breaks the chain as it would on a drive. What it does, on the simulated arm of its
host (:class:`DriveHost`):

- a target torque or controlword on a synchronous RPDO (transmission type 1..240, as the
  master maps them) is latched and takes effect at the next SYNC, after the arm has
  advanced to it (an asynchronous one, 255, at once), as motor current
  ``pm / 1000 * rated current`` limited to the output current limit 0x3001:02; a drive that
  is not *Operation enabled* (CiA 402, :func:`cia402.transition`) or not in CST gives 0 A;
  on each SYNC it sends its synchronous TPDOs (statusword, the Hall position of the true
  motor angle, torque actual; velocity, current actual);
- quick stop (controlword 0x02, or the abort connection reaction) by the quick stop option
  code the master wrote (0x605A; :data:`QUICK_STOP_MODELLED`): 0 switches the power stage off
  at once; 2 and 6 slow the motor down on the quick-stop ramp (:data:`QUICK_STOP_DECELERATION`)
  with a velocity controller (:data:`VELOCITY_KP`, :data:`VELOCITY_KI`, limited to the output
  current limit), then 2 switches off (*switch on disabled*) and 6 stays in *Quick stop
  active*, holding zero velocity; the EPOS4's own CST behaviour is unchecked
  (docs/hardware.md, "Quick stop and gravity");
- heartbeat consumer (0x1016:1): the watched producer's silence for the timeout is EMCY
  0x8130 and the abort connection option code's reaction (0x6007);
- an injected fault (:data:`EMCY_FAULTS`) is its EMCY, logged in 0x1003, and *Fault*.
"""

from __future__ import annotations

import math
import struct
from contextlib import AbstractContextManager
from typing import Protocol

import canopen

from arm2dof_control.drive import cia402, pdo
from arm2dof_control.drive.cia402 import OBJECTS, Command, ObjectInfo, State
from arm2dof_control.drive.profile import JointUnits
from arm2dof_control.drive.watchdog import ABORT_OPTIONS, EMCY_HEARTBEAT, parse_consumer
from arm2dof_sim.simulator import Simulator


class DriveHost(Protocol):
    """What a drive needs of the emulator it is part of
    (:class:`arm2dof_sim.drive_emulator.DriveEmulator`)."""

    #: The communication cycle period (ns; 0x60C2, as the master writes it).
    period_ns: int

    @property
    def lock(self) -> AbstractContextManager[object]:
        """The one lock of the drives and the simulator (the bus and clock threads)."""

    @property
    def sim(self) -> Simulator:
        """The simulated arm behind the drives."""

    @property
    def network(self) -> canopen.Network:
        """The bus the drives are on."""

    def apply_currents(self) -> None:
        """Give the simulator the drives' currents now."""

    def operational(self, d: EmulatedDrive) -> bool:
        """True if drive ``d`` is NMT operational."""

    def publish_od(self, d: EmulatedDrive) -> None:
        """Statusword and torque actual of drive ``d`` into its dictionary."""

    def watch_heartbeat(self, producer: int) -> None:
        """Receive node ``producer``'s heartbeat for the drives' consumers."""

    def target_received(self, j: int) -> None:
        """A target torque for joint ``j`` arrived (for the timing record)."""


#: Injections that make a drive send an EMCY and go to Fault, with their EMCY code.
EMCY_FAULTS: dict[str, int] = {
    "overcurrent": 0x2310,
    "hall": 0x7388,
    "following_error": 0x8611,
    "thermal": 0x4380,
}
#: Error register (0x1001) bits per injected fault (CiA 301: bit 0 generic, 1 current).
_ERROR_REGISTER = {"overcurrent": 0x03, "hall": 0x01, "following_error": 0x01, "thermal": 0x09}
#: The quick stop option codes (0x605A) the emulated drive models; it refuses others (SDO
#: abort 0x06090030, value range exceeded: a limit of the emulator, not known of the EPOS4).
QUICK_STOP_MODELLED: frozenset[int] = frozenset({0, 2, 6})
#: The quick-stop ramp (motor rpm/s): the EPOS4's 0x6085 quick stop deceleration default
#: (maxon's EDS fw 0x0110 and DCF fw 0x0170: 10000, LowLimit 1; the unit rpm/s is EPOS
#: Studio's acceleration unit, unchecked). 0x6085 is not in the fact table; nobody writes it.
QUICK_STOP_DECELERATION = 10_000.0
#: The emulated drive's velocity controller during a quick stop (PI on the motor velocity,
#: motor current = -KP e - KI integral(e), e = velocity - ramp): an assumption of the
#: emulator (a real EPOS4's gains come from EPOS Studio's tuning). In joint terms
#: (100:1, 0.75, 36.9 mN m/A) about 25 N m s/rad and 250 N m/rad; the integral starts at 0,
#: so the hold takes over gravity only as the arm sags (pessimistic).
VELOCITY_KP = 0.09  # A per motor rad/s
VELOCITY_KI = 0.9  # A per motor rad
#: SDO abort code: value range of parameter exceeded (CiA 301).
_SDO_VALUE_RANGE = 0x06090030
#: COB-ID bit 31: the PDO is not valid (CiA 301).
_PDO_NOT_VALID = 1 << 31

_Tx = tuple[struct.Struct, tuple[str, ...], int, int]  # layout, names, COB-ID, every n-th SYNC
_Rx = tuple[struct.Struct, tuple[str, ...], int]  # layout, names, transmission type


class EmulatedDrive:
    """One CiA 402 slave (node ``node_id``) of joint ``j``."""

    def __init__(self, emu: DriveHost, j: int, node: canopen.LocalNode, units: JointUnits):
        self.emu = emu
        self.j = j
        self.node = node
        self.units = units
        self.state = State.SWITCH_ON_DISABLED
        self.previous_cw = 0
        self.target = 0
        self.mode = 0
        self.refuse = False
        self.silent = False
        self.mapped = False
        #: Heartbeat consumer (0x1016:1): producer node id, timeout (s; 0: off), the time
        #: of the producer's last heartbeat since it was set (None: not watching yet), and
        #: whether this loss was already reacted to.
        self.consumer: tuple[int, float] = (0, 0.0)
        self.heard: float | None = None
        self.tripped = False
        #: Quick stop in progress: option code, sim time it began (ns), motor velocity then
        #: (rad/s), the velocity controller's integral (motor rad) and its last update (ns).
        self._qs_code = 0
        self._qs_t0 = 0
        self._qs_w0 = 0.0
        self._qs_integral = 0.0
        self._qs_last = 0
        self._qs_current = 0.0
        self._tx: list[_Tx] = []
        self._rpdo: dict[int, _Rx] = {}
        self._latched: dict[str, int] = {}  # synchronous RPDO values for the next SYNC
        self.set("statusword", cia402.statusword(self.state))
        node.add_write_callback(self._on_write)

    def set(self, name: str | ObjectInfo, value: int) -> None:
        """Store ``value`` in the object dictionary entry ``name`` (no access check), as the
        drive's firmware does; nothing if the dictionary lacks it (a firmware without it)."""
        o = OBJECTS[name] if isinstance(name, str) else name
        if not self.has(o.name):
            return
        obj = self.node.object_dictionary[o.index]
        var = obj if isinstance(obj, canopen.objectdictionary.ODVariable) else obj[o.subindex]
        self.node.set_data(o.index, o.subindex, var.encode_raw(value))

    def has(self, name: str) -> bool:
        """True if this drive's dictionary holds object ``name``."""
        o = OBJECTS.get(name)
        if o is None:
            return False
        obj = self.node.object_dictionary.get(o.index)
        if obj is None or isinstance(obj, canopen.objectdictionary.ODVariable):
            return obj is not None and o.subindex == 0
        return o.subindex in obj.subindices

    def get(self, index: int, sub: int) -> int:
        """The stored value of ``index:sub``."""
        var = self.node.object_dictionary[index]
        if not isinstance(var, canopen.objectdictionary.ODVariable):
            var = var[sub]
        return int(var.decode_raw(self.node.get_data(index, sub)))

    # -------------------------------------------------------------- SDO / RPDO input
    def _check_mapping(self, index: int, subindex: int, data: bytes) -> None:
        """Refuse a PDO mapping entry for an object the dictionary lacks, that is not PDO
        mappable, or of another size (SDO abort 0x06040041, CiA 301), as a drive does."""
        if not (0x1600 <= index <= 0x17FF or 0x1A00 <= index <= 0x1BFF) or subindex == 0:
            return
        entry = struct.unpack("<I", data)[0]
        if entry == 0:
            return
        obj = self.node.object_dictionary.get(entry >> 16)
        var: object = obj
        if obj is not None and not isinstance(obj, canopen.objectdictionary.ODVariable):
            var = obj.subindices.get((entry >> 8) & 0xFF)
        ok = isinstance(var, canopen.objectdictionary.ODVariable) and var.pdo_mappable
        if not ok or len(var) != entry & 0xFF:  # type: ignore[arg-type]
            raise canopen.SdoAbortedError(0x06040041)

    def _on_write(self, index: int, subindex: int, od: object, data: bytes) -> None:
        with self.emu.lock:
            self._on_write_locked(index, subindex, data)

    def _on_write_locked(self, index: int, subindex: int, data: bytes) -> None:
        self._check_mapping(index, subindex, data)
        if index == OBJECTS["quick_stop_option"].index:
            code = struct.unpack("<h", data)[0]
            if code not in QUICK_STOP_MODELLED:
                raise canopen.SdoAbortedError(_SDO_VALUE_RANGE)
        if index == OBJECTS["consumer_heartbeat"].index and subindex == 1:
            self.set_consumer(struct.unpack("<I", data)[0])
        elif index == OBJECTS["controlword"].index:
            self.apply_controlword(struct.unpack("<H", data)[0])
        elif index == OBJECTS["mode"].index:
            self.mode = struct.unpack("<b", data)[0]
            self.node.data_store.setdefault(OBJECTS["mode_display"].index, {})[0] = bytes(data)
        elif index == OBJECTS["interpolation_period"].index:
            value, exp = self.get(index, 1), self.get(index, 2)
            if subindex == 1:
                value = data[0]
            elif subindex == 2:
                exp = struct.unpack("<b", data)[0]
            if value:
                self.emu.period_ns = round(value * 10.0 ** (9 + exp))

    def apply_controlword(self, cw: int) -> None:
        """The drive's reaction to a controlword (CiA 402 transition, or a refusal)."""
        cmd = cia402.decode_command(cw, self.previous_cw)
        self.previous_cw = cw
        new = cia402.transition(self.state, cmd)
        if new is State.OPERATION_ENABLED and self.refuse:
            new = self.state
        if cmd is Command.FAULT_RESET and self.state is State.FAULT:
            self.set("error_register", 0)
            self.node.emcy.reset()
        self.set_state(new)

    def set_state(self, state: State) -> None:
        """Enter ``state``: statusword updated, current re-applied. Entering *Quick stop
        active* starts the quick stop of the option code in 0x605A (code 0: switch on
        disabled at once)."""
        if state is State.QUICK_STOP_ACTIVE and self.state is not state:
            self._qs_code = self.get(OBJECTS["quick_stop_option"].index, 0)
            if self._qs_code == 0:
                state = State.SWITCH_ON_DISABLED
            else:
                self._qs_t0 = self._qs_last = self.emu.sim.t_ns
                self._qs_w0 = self.motor_velocity()
                self._qs_integral = 0.0
                self._qs_current = 0.0
        self.state = state
        self.set("statusword", cia402.statusword(state))
        self.emu.apply_currents()

    def fault(self, kind: str) -> None:
        """Inject an EMCY fault: EMCY sent, error register set, state Fault."""
        code = EMCY_FAULTS[kind]
        reg = _ERROR_REGISTER[kind]
        self.set("error_register", reg)
        self.set("error_history_1", code)
        self.node.set_data(0x1003, 0, b"\x01")
        self.node.emcy.send(code, reg)
        self.set_state(State.FAULT)

    def torque_actual(self) -> int:
        """Torque actual (per mille of rated torque): the simulated motor current while the
        power stage is on (operation enabled, quick stop active), else 0 (no current flows
        through a bridge that is off)."""
        if self.state not in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE):
            return 0
        return int(self.units.per_mille_for_current(self.emu.sim.currents()[self.j]))

    def motor_velocity(self) -> float:
        """The true motor velocity (rad/s, joint direction)."""
        return self.emu.sim.true_state().qd[self.j] * self.units.drive.gear_ratio

    def current(self) -> float:
        """The motor current this drive gives now (A, joint direction)."""
        if self.state is State.QUICK_STOP_ACTIVE:
            return self._qs_current
        if self.state is State.OPERATION_ENABLED and self.mode == cia402.MODE_CST:
            lim = self.get(0x3001, 2) / 1000.0  # output current limit, mA
            return max(-lim, min(lim, self.units.current(self.target)))
        return 0.0

    def read_mapping(self) -> None:
        """Read the PDO configuration the master wrote (CiA 301 records 0x1400/0x1600,
        0x1800/0x1A00) and subscribe to the valid RPDOs."""
        net = self.emu.network
        for cob in list(self._rpdo):
            net.unsubscribe(cob, self._on_rpdo)
        self._rpdo = {}
        self._tx = []
        self._latched = {}
        for k in range(4):
            rx = self._pdo(0x1400 + k, 0x1600 + k)
            if rx is not None:
                layout, names, cob, ttype = rx
                self._rpdo[cob] = (layout, names, ttype)
                net.subscribe(cob, self._on_rpdo)
            tx = self._pdo(0x1800 + k, 0x1A00 + k)
            if tx is not None:
                self._tx.append(tx)
        self.mapped = True

    def _pdo(self, comm: int, mapping: int) -> _Tx | None:
        """One PDO's layout, mapped names, COB-ID and transmission type (None: not valid)."""
        count = self.get(mapping, 0)
        cob = self.get(comm, 1)
        if not count or cob & _PDO_NOT_VALID:
            return None
        layout, names = pdo.layout_of_entries([self.get(mapping, i) for i in range(1, count + 1)])
        return layout, names, cob & 0x7FF, self.get(comm, 2)

    # -------------------------------------------------------------- heartbeat consumer
    def set_consumer(self, value: int) -> None:
        """Watch the heartbeat of the node in 0x1016:1 ``value`` (0 ms: stop watching); it
        starts with the first heartbeat received (CiA 301)."""
        producer, ms = parse_consumer(value)
        self.consumer = (producer, ms / 1000.0)
        self.heard, self.tripped = None, False
        if ms:
            self.emu.watch_heartbeat(producer)

    def heartbeat_from(self, producer: int, t: float) -> None:
        """A heartbeat of ``producer`` arrived at ``t`` (s, the bus's receive time,
        CLOCK_REALTIME as python-can's timestamps)."""
        if self.consumer[1] and self.consumer[0] == producer:
            self.heard, self.tripped = t, False

    def deadline(self) -> float:
        """When the watched producer's silence becomes a heartbeat event (s, the receive
        times' clock); inf if not watching."""
        timeout = self.consumer[1]
        if not timeout or self.heard is None or self.tripped or self.silent:
            return math.inf
        return self.heard + timeout

    def check_consumer(self, now: float) -> None:
        """A heartbeat event if the watched producer was silent for the timeout: EMCY
        0x8130, then the abort connection option code (0x6007)."""
        producer, timeout = self.consumer
        if not timeout or self.heard is None or self.tripped or self.silent:
            return
        silent = now - self.heard
        if silent < timeout:
            return
        self.tripped = True
        code = self.get(OBJECTS["abort_connection"].index, 0)
        reg = self.get(OBJECTS["error_register"].index, 0) | 0x10  # bit 4: communication
        self.set("error_register", reg)
        before = self.state
        if code == ABORT_OPTIONS["fault"]:
            self.set_state(State.FAULT)
        elif code == ABORT_OPTIONS["disable_voltage"] and not cia402.is_disabled(self.state):
            self.set_state(State.SWITCH_ON_DISABLED)
        elif code == ABORT_OPTIONS["quick_stop"] and self.state is State.OPERATION_ENABLED:
            self.set_state(State.QUICK_STOP_ACTIVE)
        self.node.emcy.send(EMCY_HEARTBEAT, reg)
        self.emu.publish_od(self)
        print(
            f"drive_emulator: node {self.node.id}: no heartbeat of node {producer} for "
            f"{silent * 1e3:.1f} ms (consumer {timeout * 1e3:g} ms): EMCY 0x{EMCY_HEARTBEAT:04X},"
            f" abort option {code}: {before.value} -> {self.state.value}, "
            f"{self.current():g} A",
            flush=True,
        )

    def _on_rpdo(self, can_id: int, data: bytearray, timestamp: float) -> None:
        with self.emu.lock:
            self._on_rpdo_locked(can_id, data)

    def _on_rpdo_locked(self, can_id: int, data: bytearray) -> None:
        if self.silent or not self.emu.operational(self):
            return
        layout, names, ttype = self._rpdo[can_id]
        values = dict(zip(names, layout.unpack_from(data), strict=True))
        if "target_torque" in values:
            self.emu.target_received(self.j)
        if 1 <= ttype <= 240:  # synchronous: takes effect at the next SYNC (CiA 301)
            self._latched.update(values)
        else:
            self._apply(values)

    def _apply(self, values: dict[str, int]) -> None:
        for name, value in values.items():
            if name == "controlword":
                self.apply_controlword(value)
            elif name == "target_torque":
                self.target = value
                self.emu.apply_currents()

    def apply_latched(self) -> None:
        """Apply the synchronous RPDO values received since the last SYNC (at this SYNC)."""
        if self._latched:
            values, self._latched = self._latched, {}
            self._apply(values)

    # -------------------------------------------------------------- SYNC output
    def values(self) -> dict[str, int]:
        """Every mappable value now, in drive units."""
        sim = self.emu.sim
        q, qd = sim.true_state().q[self.j], sim.true_state().qd[self.j]
        powered = self.state in (State.OPERATION_ENABLED, State.QUICK_STOP_ACTIVE)
        current = sim.currents()[self.j] if powered else 0.0
        pm = self.torque_actual()
        return {
            "statusword": cia402.statusword(self.state),
            "position_actual": self.units.increments(q),
            "velocity_actual": self.units.velocity_raw(qd),
            "torque_actual": pm,
            "current_actual": self.units.current_raw(current),
        }

    def advance(self) -> None:
        """Advance this drive's own state to the simulator's time (before this SYNC's RPDO
        values): in *Quick stop active*, the velocity controller follows the quick-stop ramp
        to 0; at its end code 2 switches to *switch on disabled*, code 6 holds 0."""
        if self.state is not State.QUICK_STOP_ACTIVE:
            return
        t = self.emu.sim.t_ns
        decel = QUICK_STOP_DECELERATION * 2.0 * math.pi / 60.0  # motor rad/s^2
        left = abs(self._qs_w0) - decel * (t - self._qs_t0) * 1e-9
        if left <= 0.0 and not cia402.quick_stop_stays(self._qs_code):
            self.set_state(State.SWITCH_ON_DISABLED)  # stopped: the power stage off
            return
        ramp = math.copysign(max(left, 0.0), self._qs_w0)
        err = self.motor_velocity() - ramp
        self._qs_integral += err * (t - self._qs_last) * 1e-9
        self._qs_last = t
        lim = self.get(0x3001, 2) / 1000.0  # output current limit, mA
        i = -VELOCITY_KP * err - VELOCITY_KI * self._qs_integral
        self._qs_current = max(-lim, min(lim, i))
        self.emu.apply_currents()

    def on_sync(self, count: int) -> None:
        """Send this drive's synchronous TPDOs."""
        vals = self.values()
        self.set("statusword", vals["statusword"])
        send = self.emu.network.send_message
        for layout, names, cob, every in self._tx:
            if 1 <= every <= 240 and count % every == 0:  # synchronous, every n-th SYNC
                send(cob, layout.pack(*(vals[n] for n in names)))
