"""Every parameter of the controller and sim nodes, declared once as data, and its conversion.

Pure (no rclpy, no yaml): a :class:`ParamSpec` holds name, type, default, range, unit and
description; the nodes turn specs into ``rcl_interfaces`` descriptors. Defaults are read from
the core dataclasses (:class:`ControllerConfig`, :class:`SimConfig` and their parts), never
written twice. :func:`controller_config` / :func:`sim_config` validate a whole flat
``{name: value}`` set (types, array sizes, signs, enums, unknown names) and build the frozen
configurations; every problem raises :class:`ParamError` with the parameter's name.
:func:`controller_values` / :func:`sim_values` are the inverse (used for presets and docs).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, fields, is_dataclass, replace
from enum import Enum
from typing import Any

from arm2dof_control import interface
from arm2dof_control.actuation import DriveConstants
from arm2dof_control.controller import ControllerConfig
from arm2dof_control.laws import (
    LAW_NAMES,
    HnismcGains,
    LawConfig,
    NismcGains,
    SmcGains,
    Surface,
    SwitchFunction,
    Switching,
)
from arm2dof_control.model import ArmParams, CoriolisForm
from arm2dof_control.reference import REFERENCE_TYPES, Reference

INF = math.inf
#: Parameters every rclpy node has; never reported as unknown.
ROS_BUILTIN_PARAMS: tuple[str, ...] = ("use_sim_time", "start_type_description_service")
EXECUTORS: tuple[str, ...] = ("single", "events")
TIMEOUT_MODES: tuple[str, ...] = ("zero", "hold")


class ParamError(ValueError):
    """A parameter set is invalid; the message names the parameter and the reason."""


class ParamType(str, Enum):
    """ROS 2 parameter types used here (names as in ``rcl_interfaces/ParameterType``)."""

    BOOL = "bool"
    INTEGER = "integer"
    DOUBLE = "double"
    STRING = "string"
    DOUBLE_ARRAY = "double_array"
    STRING_ARRAY = "string_array"


Value = bool | int | float | str | list[float] | list[str]


def _is_number(x: object) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool)


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, type, default, range (``low``/``high``, per element), doc.

    ``low_open`` makes the lower bound strict (``> low``); ``allow_inf`` admits ``inf`` (e.g.
    "no limit"); ``length`` is the exact array length; ``choices`` the allowed strings;
    ``read_only`` parameters can only be set at startup.
    """

    name: str
    type: ParamType
    default: Value
    description: str
    unit: str = ""
    low: float | None = None
    high: float | None = None
    low_open: bool = False
    allow_inf: bool = False
    length: int | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = False

    def __post_init__(self) -> None:
        self.check(self.default)  # a spec with an invalid default is a programming error

    def _number(self, x: object) -> float:
        if not _is_number(x):
            raise ParamError(f"{self.name}: expected a number, got {x!r}")
        v = float(x)  # type: ignore[arg-type]
        if math.isnan(v) or (math.isinf(v) and not self.allow_inf):
            raise ParamError(f"{self.name}: must be finite, got {v}")
        if self.low is not None and (v < self.low or (self.low_open and v == self.low)):
            raise ParamError(f"{self.name}: must be {self.range_text()}, got {v}")
        if self.high is not None and v > self.high:
            raise ParamError(f"{self.name}: must be {self.range_text()}, got {v}")
        return v

    def _string(self, x: object) -> str:
        if not isinstance(x, str):
            raise ParamError(f"{self.name}: expected a string, got {x!r}")
        if self.choices and x not in self.choices:
            raise ParamError(f"{self.name}: {x!r} is not one of {', '.join(self.choices)}")
        return x

    def _items(self, x: object) -> list[Any]:
        if isinstance(x, str | bytes) or not isinstance(x, Iterable):
            raise ParamError(f"{self.name}: expected an array, got {x!r}")
        items = list(x)
        if self.length is not None and len(items) != self.length:
            raise ParamError(
                f"{self.name}: expected {self.length} elements (one per joint), got {len(items)}"
            )
        return items

    def check(self, value: object) -> Value:
        """Return ``value`` normalised (float for double, list for arrays) or raise."""
        t = self.type
        if t is ParamType.BOOL:
            if not isinstance(value, bool):
                raise ParamError(f"{self.name}: expected true or false, got {value!r}")
            return value
        if t is ParamType.INTEGER:
            if not isinstance(value, int) or isinstance(value, bool):
                raise ParamError(f"{self.name}: expected an integer, got {value!r}")
            self._number(value)
            return value
        if t is ParamType.DOUBLE:
            return self._number(value)
        if t is ParamType.STRING:
            return self._string(value)
        if t is ParamType.DOUBLE_ARRAY:
            return [self._number(v) for v in self._items(value)]
        out = [self._string(v) for v in self._items(value)]
        if len(set(out)) != len(out):
            raise ParamError(f"{self.name}: names must be distinct, got {out}")
        if any(not s for s in out):
            raise ParamError(f"{self.name}: names must not be empty, got {out}")
        return out

    def range_text(self) -> str:
        """Human-readable range, e.g. ``> 0`` or ``[0, 1]``; empty if unbounded."""
        if self.choices:
            return " | ".join(self.choices)
        lo, hi = self.low, self.high
        if lo is not None and hi is not None:
            return f"{'(' if self.low_open else '['}{_num(lo)}, {_num(hi)}]"
        if lo is not None:
            return f"{'>' if self.low_open else '>='} {_num(lo)}"
        if hi is not None:
            return f"<= {_num(hi)}"
        return ""


def _num(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else repr(float(x))


# --------------------------------------------------------------------------------------------
# Helpers to build spec tables with defaults taken from dataclass instances.


def _pair_spec(
    name: str, default: Sequence[float], description: str, unit: str = "", **kw: Any
) -> ParamSpec:
    return ParamSpec(
        name,
        ParamType.DOUBLE_ARRAY,
        [float(v) for v in default],
        description,
        unit,
        length=2,
        **kw,
    )


def _double(name: str, default: float, description: str, unit: str = "", **kw: Any) -> ParamSpec:
    return ParamSpec(name, ParamType.DOUBLE, float(default), description, unit, **kw)


def _choice(name: str, default: str, choices: Iterable[str], description: str) -> ParamSpec:
    return ParamSpec(name, ParamType.STRING, default, description, choices=tuple(choices))


def _enum_value(x: object) -> str:
    return str(x.value) if isinstance(x, Enum) else str(x)


# --------------------------------------------------------------------------------------------
# Controller node


@dataclass(frozen=True)
class ControllerNodeConfig:
    """The controller core's configuration plus the node's own settings.

    ``rate_hz``: control timer rate (0 = step on every new sample); ``input_timeout`` (s):
    no valid sample for this long -> safe torque per ``on_timeout`` (``zero`` | ``hold``).
    """

    core: ControllerConfig = field(default_factory=ControllerConfig)
    joints: tuple[str, str] = interface.DEFAULT_JOINTS
    rate_hz: float = 800.0
    input_timeout: float = 0.1
    on_timeout: str = "zero"
    executor: str = "events"

    def __post_init__(self) -> None:
        if len(self.joints) != 2 or len(set(self.joints)) != 2:
            raise ParamError(f"joints: expected 2 distinct names, got {list(self.joints)}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz >= 0.0):
            raise ParamError(f"rate_hz: must be >= 0, got {self.rate_hz}")
        if not (math.isfinite(self.input_timeout) and self.input_timeout > 0.0):
            raise ParamError(f"input_timeout: must be > 0, got {self.input_timeout}")
        if self.on_timeout not in TIMEOUT_MODES:
            raise ParamError(f"on_timeout: {self.on_timeout!r} is not one of zero, hold")
        if self.executor not in EXECUTORS:
            raise ParamError(f"executor: {self.executor!r} is not one of single, events")


REFERENCE_NAMES: dict[type, str] = {cls: name for name, cls in REFERENCE_TYPES.items()}

# Per reference type: field -> (description, unit, extra spec keywords).
_REF_FIELD_DOCS: dict[str, tuple[str, str, dict[str, Any]]] = {
    "q": ("held position", "rad", {}),
    "amplitude": ("sine amplitude", "rad", {}),
    "frequency": ("sine frequency", "Hz", {"low": 0.0, "low_open": True}),
    "offset": ("sine offset", "rad", {}),
    "phase": ("sine phase", "rad", {}),
    "start": ("start position", "rad", {}),
    "goal": ("goal position", "rad", {}),
    "t0": ("start time of the move (law time)", "s", {}),
    "duration": ("duration of the move", "s", {"low": 0.0, "low_open": True}),
    "rise": ("0-100% rise time", "s", {"low": 0.0, "low_open": True}),
}


def _reference_specs() -> list[ParamSpec]:
    default_ref = ControllerConfig().reference
    specs = [
        _choice(
            "reference.type",
            REFERENCE_NAMES[type(default_ref)],
            REFERENCE_TYPES,
            "desired trajectory; its parameters are reference.<type>.*",
        )
    ]
    for name, cls in REFERENCE_TYPES.items():
        inst: Any = default_ref if isinstance(default_ref, cls) else cls()
        for f in fields(inst):
            desc, unit, kw = _REF_FIELD_DOCS[f.name]
            value = getattr(inst, f.name)
            pname = f"reference.{name}.{f.name}"
            if isinstance(value, tuple):
                specs.append(_pair_spec(pname, value, f"{name}: {desc}", unit, **kw))
            else:
                specs.append(_double(pname, value, f"{name}: {desc}", unit, **kw))
    return specs


def _model_specs(prefix: str, model: ArmParams, what: str) -> list[ParamSpec]:
    pos = {"low": 0.0, "low_open": True}
    return [
        _double(f"{prefix}.l1", model.l1, f"{what}: link 1 length (paper)", "m", **pos),
        _double(f"{prefix}.l2", model.l2, f"{what}: link 2 length (paper)", "m", **pos),
        _double(f"{prefix}.m1", model.m1, f"{what}: link 1 point mass (paper)", "kg", **pos),
        _double(f"{prefix}.m2", model.m2, f"{what}: link 2 point mass (paper)", "kg", **pos),
        _double(
            f"{prefix}.g", model.g, f"{what}: gravity (0 = horizontal plane)", "m/s^2", low=0.0
        ),
        _pair_spec(
            f"{prefix}.rotor_inertia",
            model.rotor_inertia,
            f"{what}: extra diagonal joint inertia, e.g. ratio^2 J_rotor",
            "kg m^2",
            low=0.0,
        ),
        _choice(
            f"{prefix}.coriolis",
            _enum_value(model.coriolis),
            [c.value for c in CoriolisForm],
            f"{what}: Coriolis row 2 (corrected; paper = Appendix A literal, wrong)",
        ),
    ]


def _drive_specs(prefix: str, drives: Sequence[DriveConstants], what: str) -> list[ParamSpec]:
    def col(attr: str) -> list[float]:
        return [float(getattr(d, attr)) for d in drives]

    pos = {"low": 0.0, "low_open": True}
    return [
        _pair_spec(
            f"{prefix}.torque_constant",
            col("torque_constant"),
            f"{what}: motor torque constant (EC45 flat 70 W datasheet)",
            "N m/A",
            **pos,
        ),
        _pair_spec(
            f"{prefix}.gear_ratio",
            col("gear_ratio"),
            f"{what}: harmonic drive ratio, motor turns per joint turn (assumption)",
            "",
            **pos,
        ),
        _pair_spec(
            f"{prefix}.efficiency",
            col("efficiency"),
            f"{what}: gear efficiency, constant factor (assumption)",
            "",
            high=1.0,
            **pos,
        ),
        _pair_spec(
            f"{prefix}.current_limit",
            col("current_limit"),
            f"{what}: motor current limit (assumption)",
            "A",
            **pos,
        ),
    ]


def _controller_specs() -> tuple[ParamSpec, ...]:
    node = ControllerNodeConfig()
    law = node.core.law
    nonneg = {"low": 0.0}
    pos = {"low": 0.0, "low_open": True}
    specs: list[ParamSpec] = [
        _choice(
            "controller",
            law.law,
            LAW_NAMES,
            "active law: smc (Eqs. 6-12), nismc (19-25), hnismc (31-32); switch live, bumpless",
        ),
        ParamSpec(
            "joints",
            ParamType.STRING_ARRAY,
            list(node.joints),
            "joint names, in the order of every array (matched by name in input)",
            length=2,
            read_only=True,
        ),
        _pair_spec("smc.lambda", law.smc.lam, "SMC surface slope lambda (Eq. 6)", "1/s", **pos),
        _pair_spec(
            "smc.gamma", law.smc.gamma, "SMC switching gain Gamma (Eq. 11)", "rad/s^2", **nonneg
        ),
        _pair_spec(
            "nismc.alpha", law.nismc.alpha, "NISMC gain alpha on e (Eq. 19)", "1/s^2", **pos
        ),
        _pair_spec("nismc.beta", law.nismc.beta, "NISMC gain beta on e' (Eq. 19)", "1/s", **pos),
        _pair_spec(
            "nismc.gamma",
            law.nismc.gamma,
            "NISMC switching gain Gamma (Eq. 24)",
            "rad/s^2",
            **nonneg,
        ),
        _pair_spec(
            "hnismc.xi1", law.hnismc.xi1, "HNISMC gain xi1 on sw(e) (Eq. 32)", "rad/s^2", **nonneg
        ),
        _pair_spec(
            "hnismc.xi2", law.hnismc.xi2, "HNISMC gain xi2 on sw(e') (Eq. 32)", "rad/s^2", **nonneg
        ),
        _choice(
            "switching.surface",
            _enum_value(law.switching.surface),
            [s.value for s in Surface],
            "reaching term switches on e (paper) or sigma (textbook)",
        ),
        _choice(
            "switching.function",
            _enum_value(law.switching.function),
            [s.value for s in SwitchFunction],
            "switching function; sat/tanh use switching.boundary_layer",
        ),
        _pair_spec(
            "switching.boundary_layer",
            law.switching.boundary_layer,
            "boundary layer phi of sat/tanh (0 = pure sign)",
            "rad or rad/s",
            **nonneg,
        ),
        *_model_specs("model", law.model, "nominal model"),
        *_reference_specs(),
        _pair_spec(
            "torque_limit",
            law.torque_limit,
            "joint torque limit (inf = only the drive's current limit)",
            "N m",
            allow_inf=True,
            **pos,
        ),
        *_drive_specs("drive", node.core.drives, "tau -> current"),
        _double(
            "bumpless_tau",
            node.core.bumpless_tau,
            "decay time of the bumpless switching offset (0 = off)",
            "s",
            **nonneg,
        ),
        _double(
            "rate_hz",
            node.rate_hz,
            "control rate; 0 = step on every new sample",
            "Hz",
            read_only=True,
            **nonneg,
        ),
        _double(
            "input_timeout",
            node.input_timeout,
            "no valid sample for this long -> safe torque (on_timeout)",
            "s",
            **pos,
        ),
        _choice(
            "on_timeout",
            node.on_timeout,
            TIMEOUT_MODES,
            "safe torque on stale input: zero, or hold = nominal G(q_last)",
        ),
        ParamSpec(
            "executor",
            ParamType.STRING,
            node.executor,
            "rclpy executor: single (SingleThreadedExecutor) or events (EventsExecutor)",
            choices=EXECUTORS,
            read_only=True,
        ),
    ]
    return tuple(specs)


CONTROLLER_PARAMS: tuple[ParamSpec, ...] = _controller_specs()


# --------------------------------------------------------------------------------------------
# Generic validation


def spec_map(specs: Iterable[ParamSpec]) -> dict[str, ParamSpec]:
    """Specs by name."""
    return {s.name: s for s in specs}


def defaults(specs: Iterable[ParamSpec]) -> dict[str, Value]:
    """``{name: default}`` of ``specs``."""
    return {s.name: s.default for s in specs}


def check_values(
    specs: Iterable[ParamSpec], values: Mapping[str, object], *, complete: bool = True
) -> dict[str, Value]:
    """Check each value against its spec; unknown names are an error.

    With ``complete`` the result holds every spec'd name (defaults fill the gaps).
    """
    table = spec_map(specs)
    unknown = sorted(n for n in values if n not in table and n not in ROS_BUILTIN_PARAMS)
    if unknown:
        raise ParamError(f"unknown parameter(s): {', '.join(unknown)}")
    out: dict[str, Value] = defaults(table.values()) if complete else {}
    for name, value in values.items():
        if name in table:
            out[name] = table[name].check(value)
    return out


def _build(name: str, fn: Callable[[], Any]) -> Any:
    try:
        return fn()
    except ParamError:
        raise
    except (ValueError, TypeError) as exc:
        raise ParamError(f"{name}: {exc}") from exc


def _pair(v: Mapping[str, Value], name: str) -> tuple[float, float]:
    x = v[name]
    assert isinstance(x, list)
    return float(x[0]), float(x[1])


def _f(v: Mapping[str, Value], name: str) -> float:
    x = v[name]
    assert isinstance(x, int | float)
    return float(x)


def _s(v: Mapping[str, Value], name: str) -> str:
    x = v[name]
    assert isinstance(x, str)
    return x


def _model_from(v: Mapping[str, Value], prefix: str) -> ArmParams:
    return _build(
        prefix,
        lambda: ArmParams(
            l1=_f(v, f"{prefix}.l1"),
            l2=_f(v, f"{prefix}.l2"),
            m1=_f(v, f"{prefix}.m1"),
            m2=_f(v, f"{prefix}.m2"),
            g=_f(v, f"{prefix}.g"),
            rotor_inertia=_pair(v, f"{prefix}.rotor_inertia"),
            coriolis=CoriolisForm(_s(v, f"{prefix}.coriolis")),
        ),
    )


def _drives_from(v: Mapping[str, Value], prefix: str) -> tuple[DriveConstants, DriveConstants]:
    def one(j: int) -> DriveConstants:
        return DriveConstants(
            torque_constant=_pair(v, f"{prefix}.torque_constant")[j],
            gear_ratio=_pair(v, f"{prefix}.gear_ratio")[j],
            efficiency=_pair(v, f"{prefix}.efficiency")[j],
            current_limit=_pair(v, f"{prefix}.current_limit")[j],
        )

    return _build(prefix, lambda: (one(0), one(1)))


def _reference_from(v: Mapping[str, Value]) -> Reference:
    kind = _s(v, "reference.type")
    cls = REFERENCE_TYPES[kind]
    kwargs: dict[str, Any] = {}
    for f in fields(cls):
        x = v[f"reference.{kind}.{f.name}"]
        kwargs[f.name] = (float(x[0]), float(x[1])) if isinstance(x, list) else x
    ref: Reference = _build(f"reference.{kind}", lambda: cls(**kwargs))
    return ref


def _reference_values(ref: Reference) -> dict[str, Value]:
    kind = REFERENCE_NAMES.get(type(ref))
    if kind is None:
        raise ParamError(f"reference type {type(ref).__name__} has no parameters")
    out: dict[str, Value] = {"reference.type": kind}
    assert is_dataclass(ref)
    for f in fields(ref):
        x = getattr(ref, f.name)
        out[f"reference.{kind}.{f.name}"] = list(x) if isinstance(x, tuple) else float(x)
    return out


def controller_config(values: Mapping[str, object]) -> ControllerNodeConfig:
    """Validate a whole controller parameter set (missing names = defaults) and build it."""
    v = check_values(CONTROLLER_PARAMS, values)
    law = _build(
        "controller",
        lambda: LawConfig(
            law=_s(v, "controller"),
            smc=SmcGains(lam=_pair(v, "smc.lambda"), gamma=_pair(v, "smc.gamma")),
            nismc=NismcGains(
                alpha=_pair(v, "nismc.alpha"),
                beta=_pair(v, "nismc.beta"),
                gamma=_pair(v, "nismc.gamma"),
            ),
            hnismc=HnismcGains(xi1=_pair(v, "hnismc.xi1"), xi2=_pair(v, "hnismc.xi2")),
            switching=Switching(
                surface=Surface(_s(v, "switching.surface")),
                function=SwitchFunction(_s(v, "switching.function")),
                boundary_layer=_pair(v, "switching.boundary_layer"),
            ),
            torque_limit=_pair(v, "torque_limit"),
            model=_model_from(v, "model"),
        ),
    )
    core = _build(
        "controller",
        lambda: ControllerConfig(
            law=law,
            reference=_reference_from(v),
            drives=_drives_from(v, "drive"),
            bumpless_tau=_f(v, "bumpless_tau"),
        ),
    )
    joints = v["joints"]
    assert isinstance(joints, list)
    return ControllerNodeConfig(
        core=core,
        joints=(str(joints[0]), str(joints[1])),
        rate_hz=_f(v, "rate_hz"),
        input_timeout=_f(v, "input_timeout"),
        on_timeout=_s(v, "on_timeout"),
        executor=_s(v, "executor"),
    )


def _model_values(prefix: str, m: ArmParams) -> dict[str, Value]:
    return {
        f"{prefix}.l1": m.l1,
        f"{prefix}.l2": m.l2,
        f"{prefix}.m1": m.m1,
        f"{prefix}.m2": m.m2,
        f"{prefix}.g": m.g,
        f"{prefix}.rotor_inertia": list(m.rotor_inertia),
        f"{prefix}.coriolis": _enum_value(m.coriolis),
    }


def _drive_values(prefix: str, drives: Sequence[DriveConstants]) -> dict[str, Value]:
    return {
        f"{prefix}.{a}": [float(getattr(d, a)) for d in drives]
        for a in ("torque_constant", "gear_ratio", "efficiency", "current_limit")
    }


def controller_values(cfg: ControllerNodeConfig) -> dict[str, Value]:
    """Every controller parameter's value for ``cfg`` (inverse of :func:`controller_config`)."""
    law = cfg.core.law
    out: dict[str, Value] = defaults(CONTROLLER_PARAMS)
    out.update(
        {
            "controller": law.law,
            "joints": list(cfg.joints),
            "smc.lambda": list(law.smc.lam),
            "smc.gamma": list(law.smc.gamma),
            "nismc.alpha": list(law.nismc.alpha),
            "nismc.beta": list(law.nismc.beta),
            "nismc.gamma": list(law.nismc.gamma),
            "hnismc.xi1": list(law.hnismc.xi1),
            "hnismc.xi2": list(law.hnismc.xi2),
            "switching.surface": _enum_value(law.switching.surface),
            "switching.function": _enum_value(law.switching.function),
            "switching.boundary_layer": list(law.switching.boundary_layer),
            "torque_limit": list(law.torque_limit),
            "bumpless_tau": cfg.core.bumpless_tau,
            "rate_hz": cfg.rate_hz,
            "input_timeout": cfg.input_timeout,
            "on_timeout": cfg.on_timeout,
            "executor": cfg.executor,
        }
    )
    out.update(_model_values("model", law.model))
    out.update(_reference_values(cfg.core.reference))
    out.update(_drive_values("drive", cfg.core.drives))
    return check_values(CONTROLLER_PARAMS, out)


def law_preset_values(law: LawConfig) -> dict[str, Value]:
    """The parameters that select ``law`` and its gains (what a preset file holds)."""
    full = controller_values(ControllerNodeConfig(core=ControllerConfig(law=law)))
    keys = ("controller", "smc.", "nismc.", "hnismc.", "switching.")
    return {k: x for k, x in full.items() if k.startswith(keys)}


def changed(old: ControllerNodeConfig, new: ControllerNodeConfig) -> list[str]:
    """Names of the controller parameters whose values differ between two configs."""
    a, b = controller_values(old), controller_values(new)
    return [k for k in a if a[k] != b[k]]


def with_core(cfg: ControllerNodeConfig, core: ControllerConfig) -> ControllerNodeConfig:
    """Copy of ``cfg`` with another core configuration."""
    return replace(cfg, core=core)


# --------------------------------------------------------------------------------------------
# Sim node


SIM_MODES: tuple[str, ...] = ("realtime", "lockstep")
COMMAND_INPUTS: tuple[str, ...] = ("effort", "command", "current")


def _default_control_period_ns() -> int:
    from arm2dof_sim.engine import Scenario

    return Scenario().control_period_ns


def _rate_to_period_ns(name: str, rate_hz: float) -> int:
    period = 1e9 / rate_hz
    n = round(period)
    if n <= 0 or abs(period - n) > 1e-6:
        raise ParamError(f"{name}: {rate_hz:g} Hz does not give a whole period in ns")
    return n


@dataclass(frozen=True)
class SimNodeConfig:
    """The simulator's configuration plus the sim node's own settings.

    ``mode``: ``realtime`` (wall-clock timer at the sensor rate) or ``lockstep`` (one control
    tick per answered sample, see arm2dof_sim.sim_node); ``command_input``: which topic
    drives the motors; ``control_period_ns``: lockstep tick; ``duration`` (s, 0 = forever);
    ``start_subscribers``: lockstep starts once ``/joint_states`` has this many readers;
    ``start_timeout``/``lockstep_timeout`` (s, wall): bounded waits for them / each command.
    """

    sim: Any = None  # SimConfig; Any keeps this module importable without arm2dof_sim typing
    joints: tuple[str, str] = interface.DEFAULT_JOINTS
    mode: str = "realtime"
    command_input: str = "effort"
    control_period_ns: int = field(default_factory=_default_control_period_ns)
    duration: float = 0.0
    start_subscribers: int = 1
    start_timeout: float = 30.0
    lockstep_timeout: float = 5.0
    executor: str = "events"

    def __post_init__(self) -> None:
        if self.sim is None:
            from arm2dof_sim.simulator import SimConfig

            object.__setattr__(self, "sim", SimConfig())
        if self.mode not in SIM_MODES:
            raise ParamError(f"mode: {self.mode!r} is not one of {', '.join(SIM_MODES)}")
        if self.command_input not in COMMAND_INPUTS:
            raise ParamError(
                f"command_input: {self.command_input!r} is not one of {', '.join(COMMAND_INPUTS)}"
            )
        p, h = self.control_period_ns, self.sim.substep_ns
        if not (isinstance(p, int) and p > 0 and p % h == 0):
            raise ParamError(
                f"control_rate_hz: the control period ({p} ns) must be a multiple of the "
                f"plant sub-step ({h} ns)"
            )
        if not (math.isfinite(self.duration) and self.duration >= 0.0):
            raise ParamError(f"duration: must be >= 0, got {self.duration}")


def _sim_specs() -> tuple[ParamSpec, ...]:
    node = SimNodeConfig()
    sim = node.sim
    plant = sim.plant
    fr = plant.friction
    dist = plant.disturbance
    d0 = sim.drives[0]
    sens = sim.sensors
    pos = {"low": 0.0, "low_open": True}
    nonneg = {"low": 0.0}

    def col(getter: Callable[[Any], float]) -> list[float]:
        return [float(getter(d)) for d in sim.drives]

    def integer(name: str, default: int, description: str, unit: str = "", **kw: Any) -> ParamSpec:
        return ParamSpec(name, ParamType.INTEGER, int(default), description, unit, **kw)

    def boolean(name: str, default: bool, description: str) -> ParamSpec:
        return ParamSpec(name, ParamType.BOOL, bool(default), description)

    specs: list[ParamSpec] = [
        ParamSpec(
            "joints",
            ParamType.STRING_ARRAY,
            list(node.joints),
            "joint names published on /joint_states (and the order of command arrays)",
            length=2,
            read_only=True,
        ),
        _choice(
            "mode",
            node.mode,
            SIM_MODES,
            "realtime: wall-clock timer at sensor_rate_hz; lockstep: wait for each command",
        ),
        _choice(
            "command_input",
            node.command_input,
            COMMAND_INPUTS,
            "effort: /effort_controller/commands (N m); command: /arm2dof_controller/command"
            " (N m); current: /arm2dof_controller/current_commands (A)",
        ),
        _double(
            "sensor_rate_hz",
            1e9 / sim.sensor_period_ns,
            "Hall sampling rate; the period must be a whole multiple of substep_ns (paper: 1 kHz)",
            "Hz",
            **pos,
        ),
        _double(
            "control_rate_hz",
            1e9 / node.control_period_ns,
            "lockstep: control ticks per second of sim time (paper: 800 Hz)",
            "Hz",
            **pos,
        ),
        boolean(
            "fast",
            sim.fast,
            "numba kernel for the plant sub-steps (same numbers; false = pure Python)",
        ),
        integer(
            "substep_ns",
            sim.substep_ns,
            "plant integration sub-step (RK4); divides all other periods",
            "ns",
            low=1.0,
        ),
        _double(
            "command_timeout",
            sim.command_timeout,
            "drive watchdog: no command for this long (sim time) -> current 0 (inf = off)",
            "s",
            allow_inf=True,
            **pos,
        ),
        _double(
            "duration",
            node.duration,
            "stop after this much sim time (0 = run forever); lockstep exits by itself",
            "s",
            **nonneg,
        ),
        integer("seed", dist.seed, "seed of the disturbance noise", low=0.0),
        _pair_spec("initial.q", sim.q0, "initial joint angles (true plant)", "rad"),
        _pair_spec("initial.qd", sim.qd0, "initial joint velocities (true plant)", "rad/s"),
        *_model_specs("plant", plant.arm, "true plant"),
        _pair_spec(
            "friction.coulomb", fr.coulomb, "Coulomb friction (assumption)", "N m", **nonneg
        ),
        _pair_spec(
            "friction.viscous", fr.viscous, "viscous friction (assumption)", "N m s/rad", **nonneg
        ),
        _pair_spec(
            "friction.stribeck",
            fr.stribeck,
            "Stribeck breakaway above Coulomb (0 = none)",
            "N m",
            **nonneg,
        ),
        _pair_spec(
            "friction.stribeck_velocity", fr.stribeck_velocity, "Stribeck velocity", "rad/s", **pos
        ),
        _double(
            "friction.smoothing_velocity",
            fr.smoothing_velocity,
            "tanh smoothing velocity of the Coulomb term",
            "rad/s",
            **pos,
        ),
        _pair_spec(
            "disturbance.sine_amplitude",
            dist.sine_amplitude,
            "sinusoidal disturbance torque amplitude",
            "N m",
        ),
        _pair_spec(
            "disturbance.sine_frequency",
            dist.sine_frequency,
            "sinusoidal disturbance frequency",
            "Hz",
            **pos,
        ),
        _pair_spec(
            "disturbance.sine_phase", dist.sine_phase, "sinusoidal disturbance phase", "rad"
        ),
        _pair_spec(
            "disturbance.step_amplitude", dist.step_amplitude, "step disturbance torque", "N m"
        ),
        _double("disturbance.step_time", dist.step_time, "time of the step disturbance", "s"),
        _pair_spec(
            "disturbance.noise_std",
            dist.noise_std,
            "std of the seeded Gaussian noise torque",
            "N m",
            **nonneg,
        ),
        integer(
            "disturbance.noise_period_ns",
            dist.noise_period_ns,
            "noise is constant over cells of this length",
            "ns",
            low=1.0,
        ),
        _pair_spec(
            "drive.torque_constant",
            col(lambda d: d.motor.torque_constant),
            "motor torque constant (EC45 flat 70 W datasheet)",
            "N m/A",
            **pos,
        ),
        _pair_spec(
            "drive.resistance",
            col(lambda d: d.motor.resistance),
            "terminal resistance (datasheet)",
            "ohm",
            **pos,
        ),
        _pair_spec(
            "drive.inductance",
            col(lambda d: d.motor.inductance),
            "terminal inductance (datasheet)",
            "H",
            **pos,
        ),
        _pair_spec(
            "drive.rotor_inertia",
            col(lambda d: d.motor.rotor_inertia),
            "rotor inertia (datasheet); its reflection is in plant.rotor_inertia",
            "kg m^2",
            **pos,
        ),
        _pair_spec(
            "drive.nominal_current",
            col(lambda d: d.motor.nominal_current),
            "nominal current (datasheet)",
            "A",
            **pos,
        ),
        _pair_spec(
            "drive.nominal_voltage",
            col(lambda d: d.motor.nominal_voltage),
            "nominal voltage (datasheet)",
            "V",
            **pos,
        ),
        integer("drive.pole_pairs", d0.motor.pole_pairs, "motor pole pairs (datasheet)", low=1.0),
        _pair_spec(
            "drive.gear_ratio",
            col(lambda d: d.gear_ratio),
            "harmonic drive ratio (assumption)",
            "",
            **pos,
        ),
        _pair_spec(
            "drive.efficiency",
            col(lambda d: d.efficiency),
            "gear efficiency (assumption)",
            "",
            high=1.0,
            **pos,
        ),
        _pair_spec(
            "drive.current_limit",
            col(lambda d: d.current_limit),
            "drive current limit (assumption)",
            "A",
            **pos,
        ),
        _pair_spec(
            "drive.supply_voltage", col(lambda d: d.supply_voltage), "supply voltage", "V", **pos
        ),
        _pair_spec(
            "drive.loop.kp",
            col(lambda d: d.loop.kp),
            "current loop proportional gain",
            "V/A",
            **pos,
        ),
        _pair_spec(
            "drive.loop.ki",
            col(lambda d: d.loop.ki),
            "current loop integral gain (0 = the paper's P-only reading)",
            "V/(A s)",
            **nonneg,
        ),
        integer(
            "drive.loop.period_ns",
            d0.loop.period_ns,
            "current loop period (paper: 50 us)",
            "ns",
            low=1.0,
        ),
        _pair_spec(
            "drive.loop.feedback_zeta",
            col(lambda d: d.loop.feedback_zeta),
            "current feedback low-pass damping (paper: 0.9)",
            "",
            **pos,
        ),
        _pair_spec(
            "drive.loop.feedback_omega0",
            col(lambda d: d.loop.feedback_omega0),
            "current feedback low-pass omega0 (paper: 3000)",
            "rad/s",
            **pos,
        ),
        integer(
            "drive.loop.feedback_decimation",
            d0.loop.feedback_decimation,
            "loop periods per feedback sample",
            low=1.0,
        ),
        boolean(
            "drive.loop.hard_limit",
            d0.loop.hard_limit,
            "drive keeps the unfiltered current within the limit",
        ),
        integer(
            "sensors.pole_pairs", sens.pole_pairs, "pole pairs seen by the Hall sensors", low=1.0
        ),
        integer(
            "sensors.hall_states",
            sens.hall_states,
            "Hall states per electrical revolution",
            low=1.0,
        ),
        boolean("sensors.quantise", sens.quantise, "quantise the angle to Hall steps"),
        integer(
            "sensors.velocity_window",
            sens.velocity_window,
            "samples spanned by the velocity difference",
            low=1.0,
        ),
        boolean("sensors.filter_velocity", sens.filter_velocity, "low-pass the velocity estimate"),
        boolean("sensors.filter_position", sens.filter_position, "low-pass the angle"),
        _double(
            "sensors.filter_zeta",
            sens.filter_zeta,
            "sensor low-pass damping (paper 0.9)",
            "",
            **pos,
        ),
        _double(
            "sensors.filter_omega0",
            sens.filter_omega0,
            "sensor low-pass omega0 (paper: 30; see docs/parameters.md)",
            "rad/s",
            **pos,
        ),
        integer(
            "start_subscribers",
            node.start_subscribers,
            "start the clock once /joint_states has this many subscribers (0 = at once)",
            low=0.0,
        ),
        _double(
            "start_timeout",
            node.start_timeout,
            "lockstep: give up (exit 1) if they are not there after this long (wall)",
            "s",
            **pos,
        ),
        _double(
            "lockstep_timeout",
            node.lockstep_timeout,
            "lockstep: wait at most this long (wall) for each command",
            "s",
            **pos,
        ),
        ParamSpec(
            "executor",
            ParamType.STRING,
            node.executor,
            "rclpy executor: single (SingleThreadedExecutor) or events (EventsExecutor)",
            choices=EXECUTORS,
            read_only=True,
        ),
    ]
    # The plant does not change mid-run: every sim parameter is fixed at startup.
    return tuple(replace(s, read_only=True) for s in specs)


_SIM_PARAMS: tuple[ParamSpec, ...] | None = None


def sim_params() -> tuple[ParamSpec, ...]:
    """The sim node's parameter specs (built on first use: needs arm2dof_sim)."""
    global _SIM_PARAMS
    if _SIM_PARAMS is None:
        _SIM_PARAMS = _sim_specs()
    return _SIM_PARAMS


def _i(v: Mapping[str, Value], name: str) -> int:
    x = v[name]
    assert isinstance(x, int)
    return x


def _b(v: Mapping[str, Value], name: str) -> bool:
    x = v[name]
    assert isinstance(x, bool)
    return x


def sim_config(values: Mapping[str, object]) -> SimNodeConfig:
    """Validate a whole sim parameter set (missing names = defaults) and build it."""
    from arm2dof_sim.actuator import CurrentLoopParams, DriveParams, MotorParams
    from arm2dof_sim.plant import DisturbanceParams, FrictionParams, PlantParams
    from arm2dof_sim.sensors import SensorParams
    from arm2dof_sim.simulator import SimConfig

    v = check_values(sim_params(), values)

    def drive(j: int) -> DriveParams:
        def at(name: str) -> float:
            return _pair(v, name)[j]

        return DriveParams(
            motor=MotorParams(
                torque_constant=at("drive.torque_constant"),
                resistance=at("drive.resistance"),
                inductance=at("drive.inductance"),
                rotor_inertia=at("drive.rotor_inertia"),
                nominal_current=at("drive.nominal_current"),
                nominal_voltage=at("drive.nominal_voltage"),
                pole_pairs=_i(v, "drive.pole_pairs"),
            ),
            gear_ratio=at("drive.gear_ratio"),
            efficiency=at("drive.efficiency"),
            current_limit=at("drive.current_limit"),
            supply_voltage=at("drive.supply_voltage"),
            loop=CurrentLoopParams(
                kp=at("drive.loop.kp"),
                ki=at("drive.loop.ki"),
                period_ns=_i(v, "drive.loop.period_ns"),
                feedback_zeta=at("drive.loop.feedback_zeta"),
                feedback_omega0=at("drive.loop.feedback_omega0"),
                feedback_decimation=_i(v, "drive.loop.feedback_decimation"),
                hard_limit=_b(v, "drive.loop.hard_limit"),
            ),
        )

    plant = _build(
        "plant",
        lambda: PlantParams(
            arm=_model_from(v, "plant"),
            friction=FrictionParams(
                coulomb=_pair(v, "friction.coulomb"),
                viscous=_pair(v, "friction.viscous"),
                stribeck=_pair(v, "friction.stribeck"),
                stribeck_velocity=_pair(v, "friction.stribeck_velocity"),
                smoothing_velocity=_f(v, "friction.smoothing_velocity"),
            ),
            disturbance=DisturbanceParams(
                sine_amplitude=_pair(v, "disturbance.sine_amplitude"),
                sine_frequency=_pair(v, "disturbance.sine_frequency"),
                sine_phase=_pair(v, "disturbance.sine_phase"),
                step_amplitude=_pair(v, "disturbance.step_amplitude"),
                step_time=_f(v, "disturbance.step_time"),
                noise_std=_pair(v, "disturbance.noise_std"),
                seed=_i(v, "seed"),
                noise_period_ns=_i(v, "disturbance.noise_period_ns"),
            ),
        ),
    )
    sensors = _build(
        "sensors",
        lambda: SensorParams(
            pole_pairs=_i(v, "sensors.pole_pairs"),
            hall_states=_i(v, "sensors.hall_states"),
            quantise=_b(v, "sensors.quantise"),
            velocity_window=_i(v, "sensors.velocity_window"),
            filter_velocity=_b(v, "sensors.filter_velocity"),
            filter_position=_b(v, "sensors.filter_position"),
            filter_zeta=_f(v, "sensors.filter_zeta"),
            filter_omega0=_f(v, "sensors.filter_omega0"),
        ),
    )
    drives = _build("drive", lambda: (drive(0), drive(1)))
    sensor_period = _rate_to_period_ns("sensor_rate_hz", _f(v, "sensor_rate_hz"))
    sim = _build(
        "sim",
        lambda: SimConfig(
            plant=plant,
            drives=drives,
            sensors=sensors,
            substep_ns=_i(v, "substep_ns"),
            sensor_period_ns=sensor_period,
            q0=_pair(v, "initial.q"),
            qd0=_pair(v, "initial.qd"),
            command_timeout=_f(v, "command_timeout"),
            fast=_b(v, "fast"),
        ),
    )
    joints = v["joints"]
    assert isinstance(joints, list)
    return SimNodeConfig(
        sim=sim,
        joints=(str(joints[0]), str(joints[1])),
        mode=_s(v, "mode"),
        command_input=_s(v, "command_input"),
        control_period_ns=_rate_to_period_ns("control_rate_hz", _f(v, "control_rate_hz")),
        duration=_f(v, "duration"),
        start_subscribers=_i(v, "start_subscribers"),
        start_timeout=_f(v, "start_timeout"),
        lockstep_timeout=_f(v, "lockstep_timeout"),
        executor=_s(v, "executor"),
    )


def _same(name: str, a: Value, b: Value) -> Value:
    if a != b:
        raise ParamError(f"{name}: differs between the joints ({a} vs {b}); one value only")
    return a


def sim_values(cfg: SimNodeConfig) -> dict[str, Value]:
    """Every sim parameter's value for ``cfg`` (inverse of :func:`sim_config`)."""
    sim = cfg.sim
    plant = sim.plant
    fr, dist = plant.friction, plant.disturbance
    d0, d1 = sim.drives
    sens = sim.sensors

    def col(getter: Callable[[Any], float]) -> list[float]:
        return [float(getter(d0)), float(getter(d1))]

    out: dict[str, Value] = {
        "joints": list(cfg.joints),
        "mode": cfg.mode,
        "command_input": cfg.command_input,
        "sensor_rate_hz": 1e9 / sim.sensor_period_ns,
        "control_rate_hz": 1e9 / cfg.control_period_ns,
        "substep_ns": sim.substep_ns,
        "fast": sim.fast,
        "command_timeout": float(sim.command_timeout),
        "duration": cfg.duration,
        "seed": dist.seed,
        "initial.q": list(sim.q0),
        "initial.qd": list(sim.qd0),
        **_model_values("plant", plant.arm),
        "friction.coulomb": list(fr.coulomb),
        "friction.viscous": list(fr.viscous),
        "friction.stribeck": list(fr.stribeck),
        "friction.stribeck_velocity": list(fr.stribeck_velocity),
        "friction.smoothing_velocity": fr.smoothing_velocity,
        "disturbance.sine_amplitude": list(dist.sine_amplitude),
        "disturbance.sine_frequency": list(dist.sine_frequency),
        "disturbance.sine_phase": list(dist.sine_phase),
        "disturbance.step_amplitude": list(dist.step_amplitude),
        "disturbance.step_time": dist.step_time,
        "disturbance.noise_std": list(dist.noise_std),
        "disturbance.noise_period_ns": dist.noise_period_ns,
        "drive.torque_constant": col(lambda d: d.motor.torque_constant),
        "drive.resistance": col(lambda d: d.motor.resistance),
        "drive.inductance": col(lambda d: d.motor.inductance),
        "drive.rotor_inertia": col(lambda d: d.motor.rotor_inertia),
        "drive.nominal_current": col(lambda d: d.motor.nominal_current),
        "drive.nominal_voltage": col(lambda d: d.motor.nominal_voltage),
        "drive.pole_pairs": _same("drive.pole_pairs", d0.motor.pole_pairs, d1.motor.pole_pairs),
        "drive.gear_ratio": col(lambda d: d.gear_ratio),
        "drive.efficiency": col(lambda d: d.efficiency),
        "drive.current_limit": col(lambda d: d.current_limit),
        "drive.supply_voltage": col(lambda d: d.supply_voltage),
        "drive.loop.kp": col(lambda d: d.loop.kp),
        "drive.loop.ki": col(lambda d: d.loop.ki),
        "drive.loop.period_ns": _same(
            "drive.loop.period_ns", d0.loop.period_ns, d1.loop.period_ns
        ),
        "drive.loop.feedback_zeta": col(lambda d: d.loop.feedback_zeta),
        "drive.loop.feedback_omega0": col(lambda d: d.loop.feedback_omega0),
        "drive.loop.feedback_decimation": _same(
            "drive.loop.feedback_decimation",
            d0.loop.feedback_decimation,
            d1.loop.feedback_decimation,
        ),
        "drive.loop.hard_limit": _same(
            "drive.loop.hard_limit", d0.loop.hard_limit, d1.loop.hard_limit
        ),
        "sensors.pole_pairs": sens.pole_pairs,
        "sensors.hall_states": sens.hall_states,
        "sensors.quantise": sens.quantise,
        "sensors.velocity_window": sens.velocity_window,
        "sensors.filter_velocity": sens.filter_velocity,
        "sensors.filter_position": sens.filter_position,
        "sensors.filter_zeta": sens.filter_zeta,
        "sensors.filter_omega0": sens.filter_omega0,
        "start_subscribers": cfg.start_subscribers,
        "start_timeout": cfg.start_timeout,
        "lockstep_timeout": cfg.lockstep_timeout,
        "executor": cfg.executor,
    }
    return check_values(sim_params(), out)


# --------------------------------------------------------------------------------------------
# Parameter files (presets, scenario) and documentation, as plain text

#: Preset files in config/: file stem -> laws.PRESETS key (the paper's gains).
PRESET_FILES: dict[str, str] = {
    "smc": "paper_smc",
    "nismc_a": "paper_nismc_a",
    "nismc_b": "paper_nismc_b",
    "hnismc_a": "paper_hnismc_a",
    "hnismc_b": "paper_hnismc_b",
}
#: Which parameters a scenario file sets (name prefixes), per node.
SCENARIO_SIM_KEYS: tuple[str, ...] = (
    "plant.",
    "friction.",
    "disturbance.",
    "seed",
    "initial.",
    "sensor_rate_hz",
    "control_rate_hz",
    "substep_ns",
    "command_timeout",
    "duration",
)
SCENARIO_CONTROLLER_KEYS: tuple[str, ...] = (
    "model.",
    "reference.",
    "drive.",
    "torque_limit",
    "bumpless_tau",
)
CONTROLLER_NODE = interface.CONTROLLER_NODE
SIM_NODE = interface.SIM_NODE


def _yaml_scalar(x: object) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, float):
        if math.isinf(x):
            return ".inf" if x > 0 else "-.inf"
        return repr(x)
    if isinstance(x, int):
        return str(x)
    return '"' + str(x).replace("\\", "\\\\").replace('"', '\\"') + '"'


def yaml_text(sections: Mapping[str, Mapping[str, Value]], header: str = "") -> str:
    """A ROS 2 parameter file (``node: ros__parameters: {...}``) as text; pure, no yaml."""
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    for node, values in sections.items():
        lines += [f"{node}:", "  ros__parameters:"]
        for name, value in values.items():
            if isinstance(value, list):
                shown = "[" + ", ".join(_yaml_scalar(v) for v in value) + "]"
            else:
                shown = _yaml_scalar(value)
            lines.append(f"    {name}: {shown}")
    return "\n".join(lines) + "\n"


def preset_values(preset: str) -> dict[str, Value]:
    """Controller parameters of ``laws.PRESETS[preset]`` (law, gains, switching)."""
    from arm2dof_control.laws import PRESETS

    return law_preset_values(PRESETS[preset])


def scenario_values(scenario: Any) -> dict[str, dict[str, Value]]:
    """``{node: values}`` for an ``engine.Scenario``: the keys of a scenario file."""
    sim = sim_values(
        SimNodeConfig(
            sim=scenario.sim,
            control_period_ns=scenario.control_period_ns,
            duration=scenario.duration,
        )
    )
    ctrl = controller_values(ControllerNodeConfig(core=scenario.controller))
    return {
        SIM_NODE: {k: x for k, x in sim.items() if k.startswith(SCENARIO_SIM_KEYS)},
        CONTROLLER_NODE: {k: x for k, x in ctrl.items() if k.startswith(SCENARIO_CONTROLLER_KEYS)},
    }


def config_files() -> dict[str, str]:
    """Every generated file of config/: name -> text."""
    from arm2dof_sim.engine import default_scenario

    out: dict[str, str] = {}
    for stem, preset in PRESET_FILES.items():
        header = (
            f"Controller preset {stem}: laws.PRESETS[{preset!r}] (the paper's gains; "
            "docs/ros_interface.md).\nGenerated by `python -m arm2dof_control.params "
            "--write`; do not edit by hand.\nUse: controller_node --ros-args --params-file "
            f"{stem}.yaml"
        )
        out[f"{stem}.yaml"] = yaml_text({CONTROLLER_NODE: preset_values(preset)}, header)
    header = (
        "The offline engine's default scenario (arm2dof_sim.engine.default_scenario,\n"
        "docs/scenario.md) for both nodes; combine with a controller preset.\n"
        "Generated by `python -m arm2dof_control.params --write`; do not edit by hand."
    )
    out["sim_default.yaml"] = yaml_text(scenario_values(default_scenario()), header)
    return out


# --------------------------------------------------------------------------------------------
# Documentation


def markdown_table(specs: Iterable[ParamSpec]) -> str:
    """A Markdown table of ``specs``: name, type, default, range, unit, description."""
    rows = [
        "| name | type | default | range | unit | live | description |",
        "|---|---|---|---|---|---|---|",
    ]
    for s in specs:
        default = s.default
        if isinstance(default, list):
            shown = "[" + ", ".join(_yaml_scalar(x) for x in default) + "]"
        else:
            shown = _yaml_scalar(default)
        cells = [
            f"`{s.name}`",
            s.type.value,
            f"`{shown}`",
            s.range_text(),
            s.unit,
            "no" if s.read_only else "yes",
            s.description,
        ]
        rows.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
    return "\n".join(rows) + "\n"


def _section(tag: str) -> tuple[str, str]:
    return f"<!-- BEGIN GENERATED: {tag} -->\n", f"<!-- END GENERATED: {tag} -->"


def doc_sections() -> dict[str, str]:
    """Generated blocks of docs/ros_interface.md: tag -> Markdown."""
    return {
        "controller parameters": markdown_table(CONTROLLER_PARAMS),
        "sim parameters": markdown_table(sim_params()),
    }


def render_doc(text: str) -> str:
    """``text`` with every generated block replaced by its current content."""
    for tag, body in doc_sections().items():
        begin, end = _section(tag)
        i, j = text.find(begin), text.find(end)
        if i < 0 or j < i:
            raise ParamError(f"document has no block {begin.strip()} ... {end}")
        text = text[: i + len(begin)] + body + text[j:]
    return text


def main(argv: Sequence[str] | None = None) -> int:
    """``--write``: regenerate config/*.yaml and docs/ros_interface.md; ``--check``: compare."""
    import argparse
    from pathlib import Path

    ap = argparse.ArgumentParser(prog="python -m arm2dof_control.params")
    ap.add_argument("--root", default=str(Path(__file__).resolve().parent.parent))
    ap.add_argument("--write", action="store_true", help="write the files (else only check)")
    args = ap.parse_args(argv)
    root = Path(args.root)
    wanted = {root / "config" / n: t for n, t in config_files().items()}
    doc = root / "docs" / "ros_interface.md"
    wanted[doc] = render_doc(doc.read_text())
    stale = [p for p, t in wanted.items() if not p.is_file() or p.read_text() != t]
    if args.write:
        for p in stale:
            p.write_text(wanted[p])
            print(f"wrote {p}")
        return 0
    for p in stale:
        print(f"out of date: {p}")
    return 1 if stale else 0


if __name__ == "__main__":
    raise SystemExit(main())
