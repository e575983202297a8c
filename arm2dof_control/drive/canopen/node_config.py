"""The drive node's parameters: its configuration dataclass, declared once.

:class:`DriveNodeConfig` = the bus and cycle settings, the drive profile
(:class:`~arm2dof_control.drive.profile.DriveProfile`, ``profile.*``), the Hall velocity
estimate (:class:`~arm2dof_control.core.estimator.SensorParams`, ``sensors.*``, the sim's defaults)
and the controller core (:class:`~arm2dof_control.core.controller.ControllerConfig`, hoisted:
the same law, gain, model, reference and ``drive.*`` parameters as controller_node, used by
``control: internal``; its ``drive.*`` constants convert units in both modes) with the
trajectory margin and tolerances (``trajectory.*``, as controller_node's). Only the
controller core's parameters, ``trajectory.*`` and the cycle's timeouts (:data:`LIVE_LOOP`)
change at run time; the rest is read-only. The parameter
file ``config/epos4_ec45.yaml`` and the doc table are generated from it
(:mod:`arm2dof_control.apps.paramfiles`). No ROS.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

from arm2dof_control import ros_interface, schema
from arm2dof_control.core import urdf
from arm2dof_control.core.controller import ControllerConfig
from arm2dof_control.core.controller_params import RealTime, executor_param, frame_id_param
from arm2dof_control.core.estimator import SensorParams
from arm2dof_control.core.trajectory import TrajectoryConfig
from arm2dof_control.drive import pdo
from arm2dof_control.drive.canopen.loop import LoopConfig
from arm2dof_control.drive.profile import DriveProfile, drive_limits
from arm2dof_control.drive.watchdog import WatchdogConfig
from arm2dof_control.schema import ParamError, ParamSpec, Value

CONTROL_MODES: tuple[str, ...] = ("internal", "external")
#: The drive's range of the cycle (SYNC) period, in ms: EPOS4's interpolation time period
#: 0x60C2 (sub-index 1, UNSIGNED8, ms as sub-index 2 = -3), value range 1..100 in maxon's
#: EPOS4 firmware specification table (0: not set); unchecked on a real drive.
DRIVE_CYCLE_MS: tuple[int, int] = (1, 100)
COMMAND_INPUTS: tuple[str, ...] = ("effort", "command", "current")


@dataclass(frozen=True)
class CanConfig:
    """Which python-can bus the drives are on."""

    interface: str = schema.value(
        "socketcan",
        "python-can interface (socketcan on the rig; udp_multicast = the emulator's "
        "loopback-only multicast bus)",
    )
    channel: str = schema.value(
        "can0", "python-can channel (can0; udp_multicast: GROUP[:PORT], e.g. 239.74.163.2:43113)"
    )
    hop_limit: int = schema.value(
        0,
        "udp_multicast: IPv4 multicast TTL; 0 only (frames never leave the host)",
        "hops",
        low=0.0,
        high=0.0,
    )
    bitrate: int = schema.value(1_000_000, "CAN bit rate", "bit/s", low=10_000.0, high=1e6)


@dataclass(frozen=True)
class DriveNodeConfig:
    """Everything the drive node reads (see the module docstring)."""

    joints: tuple[str, str] = schema.value(
        ros_interface.DEFAULT_JOINTS,
        "joint names, in the order of every array (drive 1 = first joint)",
        unique=True,
    )
    frame_id: str = frame_id_param()
    control: str = schema.value(
        "internal",
        "internal: the controller core runs in this node on every SYNC; external: commands "
        "come from the command topic (command_input)",
        choices=CONTROL_MODES,
    )
    command_input: str = schema.value(
        "effort",
        "external: effort = /effort_controller/commands (N m), command = "
        "/arm2dof_controller/command (N m), current = /arm2dof_controller/current_commands (A)",
        choices=COMMAND_INPUTS,
    )
    can: CanConfig = schema.group(CanConfig)
    od_file: str = schema.value(
        "",
        "EDS or DCF describing the drives' object dictionary (for a real drive: the DCF EPOS "
        "Studio exports for it); empty: the shipped EPOS4 EDS, config/epos4_emulated.eds",
    )
    sync_period_ns: int = schema.positive(
        1_000_000,
        "SYNC rate = control rate of internal control (paper's sensor rate: 1 kHz)",
        "Hz",
        name="sync_rate_hz",
        codec=schema.RATE_HZ,
    )
    pace: bool = schema.value(
        True,
        "SYNC on the wall clock; false: the next SYNC right after each cycle (lockstep with "
        "the emulator, deterministic; never on a real drive)",
    )
    tpdo_timeout: float = schema.positive(
        0.01, "wait at most this long for every drive's TPDO1 after a SYNC", "s", high=10.0
    )
    max_missed_cycles: int = schema.value(
        10, "this many cycles in a row without every TPDO1 -> fault", low=1.0, high=1e6
    )
    command_timeout: float = schema.positive(
        0.05, "external: no command for this long -> target 0 and quick stop", "s", high=10.0
    )
    reenable: bool = schema.value(
        False, "external: re-enable the drives when commands return after a timeout"
    )
    enable_timeout: float = schema.positive(
        1.0, "a drive not in operation enabled this long after enabling -> fault", "s", high=60.0
    )
    duration: float = schema.nonnegative(
        0.0,
        "end the cycle once the sample time (SYNC count x period) reaches this: target 0 "
        "and quick stop, phase done (deactivate disables); 0: run until deactivated",
        "s",
    )
    sdo_timeout: float = schema.positive(
        1.0, "bound of each SDO state-machine step (enable, disable, fault reset)", "s"
    )
    profile: DriveProfile = schema.group(DriveProfile)
    watchdog: WatchdogConfig = schema.group(WatchdogConfig)
    sensors: SensorParams = schema.group(SensorParams)
    core: ControllerConfig = schema.group(ControllerConfig, name="")
    trajectory: TrajectoryConfig = schema.group(TrajectoryConfig)
    executor: str = executor_param()
    realtime: RealTime = schema.group(RealTime, name="")

    def __post_init__(self) -> None:
        schema.check(self)
        self._check_sync_rate()
        p, z = self.profile, self.sensors
        if (z.pole_pairs, z.hall_states) != (p.pole_pairs, p.hall_states):
            raise ParamError(
                "sensors.pole_pairs / sensors.hall_states must equal profile.pole_pairs / "
                f"profile.hall_states ({p.pole_pairs}, {p.hall_states}): the velocity "
                "estimate quantises to the drive's Hall steps"
            )

    def _check_sync_rate(self) -> None:
        """The SYNC rate within what the drive and the bus can carry: the drive's cycle period
        range (:data:`DRIVE_CYCLE_MS`) and every frame of a cycle on the bus at ``can.bitrate``
        with worst-case bit stuffing (:func:`~arm2dof_control.drive.pdo.cycle_load` <= 1)."""
        n = len(self.profile.node_ids)
        bits = pdo.cycle_load(1.0, 1.0, n, worst_case_stuffing=True)
        bus_s = bits / self.can.bitrate
        lo_ms, hi_ms = DRIVE_CYCLE_MS
        hi_hz = min(1e3 / lo_ms, 1.0 / bus_s)
        lo_hz = 1e3 / hi_ms
        period = self.sync_period_ns * 1e-9
        if lo_ms * 1e-3 <= period <= hi_ms * 1e-3 and period >= bus_s:
            return
        frames = sum(k for _, k in pdo.cycle_frames(n))
        raise ParamError(
            f"sync_rate_hz: {1.0 / period:g} Hz is outside {lo_hz:g}..{hi_hz:.6g} Hz: the "
            f"drive's cycle period is {lo_ms}..{hi_ms} ms (EPOS4 interpolation time period "
            f"0x60C2) and a cycle's {frames:g} frames ({bits:.0f} bits with worst-case bit "
            f"stuffing) take {bus_s * 1e6:.0f} us of the bus at can.bitrate {self.can.bitrate} "
            "bit/s"
        )

    def robot_description(self) -> str:
        """The URDF this node publishes on ``/robot_description``: the controller core's
        nominal model (``model.*``) with the profile's position limits and the core's torque
        and velocity limits (:func:`arm2dof_control.core.drive_limits`)."""
        lim = drive_limits(self.profile, self.core)
        return urdf.urdf_text(self.core.law.model, lim, self.joints)

    def loop_config(self) -> LoopConfig:
        """The cycle's settings."""
        return LoopConfig(
            period_ns=self.sync_period_ns,
            pace=self.pace,
            tpdo_timeout=self.tpdo_timeout,
            max_missed=self.max_missed_cycles,
            command_timeout=self.command_timeout,
            enable_timeout=self.enable_timeout,
            reenable=self.reenable,
            duration_ns=round(self.duration * 1e9),
            torque_limit=self.core.torque_limits,
        )


#: The cycle's settings that change live (read by the cycle at its next cycle); the rest
#: of the bus, cycle and profile settings are read-only (they need a new configuration).
LIVE_LOOP: tuple[str, ...] = (
    "tpdo_timeout",
    "max_missed_cycles",
    "command_timeout",
    "enable_timeout",
)


def _core_names() -> frozenset[str]:
    """The controller core's parameters and the trajectory group's (``trajectory.*``)."""
    core = {s.name for s in schema.specs(ControllerConfig())}
    return frozenset(core | {f"trajectory.{s.name}" for s in schema.specs(TrajectoryConfig())})


def drive_params(base: DriveNodeConfig | None = None) -> tuple[ParamSpec, ...]:
    """The drive node's parameter specs: the controller core's and ``trajectory.*`` as on
    controller_node (the drive constants read-only) and the cycle's :data:`LIVE_LOOP`
    settings live, everything else read-only."""
    core = _core_names() | frozenset(LIVE_LOOP)
    out = []
    for s in schema.specs(base if base is not None else DriveNodeConfig()):
        ro = s.read_only or s.name not in core or s.name.startswith("drive.")
        out.append(replace(s, read_only=ro) if ro != s.read_only else s)
    return tuple(out)


def drive_config(
    values: Mapping[str, object], base: DriveNodeConfig | None = None
) -> DriveNodeConfig:
    """Validate a whole drive-node parameter set and build it (missing: ``base``'s values,
    else the defaults). Raises :class:`ParamError` naming the parameter."""
    cfg: DriveNodeConfig = schema.build(base if base is not None else DriveNodeConfig(), values)
    return cfg


def drive_values(cfg: DriveNodeConfig) -> dict[str, Value]:
    """Every drive-node parameter's value for ``cfg``."""
    return schema.values(cfg)


#: What the hardware profile file (config/epos4_ec45.yaml) sets: the drive profile, the
#: bus and the cycle, not the law (presets do that).
PROFILE_KEYS: tuple[str, ...] = (
    "can.",
    "sync_rate_hz",
    "tpdo_timeout",
    "max_missed_cycles",
    "command_timeout",
    "enable_timeout",
    "profile.",
    "watchdog.",
    "drive.",
)

__all__ = [
    "COMMAND_INPUTS",
    "CONTROL_MODES",
    "DRIVE_CYCLE_MS",
    "LIVE_LOOP",
    "PROFILE_KEYS",
    "CanConfig",
    "DriveNodeConfig",
    "ParamError",
    "drive_config",
    "drive_params",
    "drive_values",
]
