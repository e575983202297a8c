"""The ROS shell layer every arm2dof node shares: process life, executors, parameters, QoS.

- :func:`run_node`: the whole life of a node process (``rclpy.init``, build, run, clean
  shutdown on SIGINT/SIGTERM, exit code), :func:`spin` / :func:`spin_once` /
  :func:`attached`: executor choice (``single`` | ``events``) and shutdown-safe spinning.
- :class:`ParamBinding`: declares a node's parameters from its specs; the on-set callback
  only validates the whole resulting set, rclpy's post-set callback applies it.
- :data:`PUB_QOS`, :data:`SUB_QOS`; :class:`Diagnostics`; message helpers.

Parameter specs and the function that turns values into a configuration are arguments
(they live in :mod:`arm2dof_control.params`; this module does not import it). Importing this
module sets ``AMENT_PREFIX_PATH`` for a plain venv with ROS from PyPI (the message packages
live under ``sys.prefix``) before any node calls ``rclpy.init``.
"""

from __future__ import annotations

import math
import os
import signal
import sys
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any, Protocol, TypeVar

if not os.environ.get("AMENT_PREFIX_PATH") and (Path(sys.prefix) / "share/ament_index").is_dir():
    # A plain venv with ROS from PyPI: the message packages live under sys.prefix.
    os.environ["AMENT_PREFIX_PATH"] = sys.prefix

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rcl_interfaces.msg import ParameterType as RosParamType
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from arm2dof_control import interface

#: QoS of every publisher: reliable, volatile, keep last 1000. The deep history lets a slower
#: reader (a recorder, a test probe) fall up to 1000 messages behind a lockstep run without
#: losing any.
PUB_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
#: QoS of every subscription of the control loop: reliable, keep last 100.
SUB_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
N = TypeVar("N", bound=Node)
_INT64_MAX = 2**63 - 1
_ROS_TYPES: dict[str, int] = {
    "bool": RosParamType.PARAMETER_BOOL,
    "integer": RosParamType.PARAMETER_INTEGER,
    "double": RosParamType.PARAMETER_DOUBLE,
    "string": RosParamType.PARAMETER_STRING,
    "double_array": RosParamType.PARAMETER_DOUBLE_ARRAY,
    "string_array": RosParamType.PARAMETER_STRING_ARRAY,
}


class StartupError(RuntimeError):
    """A node cannot start (bad parameters, ...); :func:`run_node` prints
    ``<node>: <message>`` on one line and exits with status 2."""


# ------------------------------------------------------------------------------ parameters
class Spec(Protocol):
    """What this module reads of a parameter spec (:class:`arm2dof_control.params.ParamSpec`)."""

    @property
    def name(self) -> str: ...
    @property
    def type(self) -> Any: ...  # a str enum (``.value``) or the type name itself
    @property
    def default(self) -> Any: ...
    @property
    def description(self) -> str: ...
    @property
    def unit(self) -> str: ...
    @property
    def low(self) -> float | None: ...
    @property
    def high(self) -> float | None: ...
    @property
    def read_only(self) -> bool: ...
    def range_text(self) -> str: ...
    def check(self, value: object) -> Any: ...


def _type_name(spec: Spec) -> str:
    return str(getattr(spec.type, "value", spec.type))


def descriptor(spec: Spec) -> ParameterDescriptor:
    """The ROS parameter descriptor of ``spec`` (ranges only where ROS can express them)."""
    desc = spec.description
    if spec.unit:
        desc += f" [{spec.unit}]"
    if spec.range_text():
        desc += f"; range {spec.range_text()}"
    kind = _type_name(spec)
    d = ParameterDescriptor(
        name=spec.name,
        type=_ROS_TYPES[kind],
        description=desc,
        read_only=spec.read_only,
        additional_constraints=spec.range_text(),
    )
    bounded = spec.low is not None or spec.high is not None
    if kind == "double" and bounded:
        lo = -math.inf if spec.low is None else spec.low
        hi = math.inf if spec.high is None else spec.high
        d.floating_point_range = [FloatingPointRange(from_value=lo, to_value=hi, step=0.0)]
    if kind == "integer" and bounded:
        lo_i = -_INT64_MAX - 1 if spec.low is None else math.ceil(spec.low)
        hi_i = _INT64_MAX if spec.high is None else math.floor(spec.high)
        d.integer_range = [IntegerRange(from_value=lo_i, to_value=hi_i, step=0)]
    return d


def plain(value: Any) -> Any:
    """A ROS parameter value as a plain Python value (arrays -> lists)."""
    if isinstance(value, str | bytes | bool | int | float) or value is None:
        return value
    return list(value)


def one_line(exc: BaseException) -> str:
    """``str(exc)`` with every run of whitespace (newlines too) collapsed to one space."""
    return " ".join(str(exc).split())


def unknown_overrides(node: Node, specs: Sequence[Spec]) -> list[str]:
    """Names given on the command line / params files that are not declared parameters
    (neither in ``specs`` nor declared by rclpy itself, e.g. ``use_sim_time``)."""
    known = {s.name for s in specs} | set(node.get_parameters_by_prefix(""))
    overrides: dict[str, Any] = getattr(node, "_parameter_overrides", {})
    return sorted(n for n in overrides if n not in known and not n.startswith("qos_overrides."))


class ParamBinding:
    """Declares ``specs`` on ``node``; validates every change as a whole set, then applies it.

    ``build`` turns a complete ``{name: value}`` set into a configuration, raising
    ``ValueError`` (e.g. ``params.ParamError``) whose message is the reason. The on-set
    callback, registered before the declarations so that params-file values go through it
    too, only validates: each value against its spec and, after startup, the whole
    resulting set through ``build``; a reject returns the one-line reason and changes
    nothing. rclpy's post-set callback, called once every on-set callback accepted and the
    values are stored, applies: ``values`` and ``config`` become the new set and its
    configuration and ``apply(config, changed_names)`` runs (if given). Startup problems
    (a rejected value, a wrong type, an unknown name) raise :class:`StartupError`.
    """

    def __init__(
        self,
        node: Node,
        specs: Sequence[Spec],
        build: Callable[[dict[str, Any]], Any],
        apply: Callable[[Any, list[str]], None] | None = None,
    ) -> None:
        self._node = node
        self._specs = {s.name: s for s in specs}
        self._build = build
        self._apply = apply
        self._declaring = True
        self.last_reason = ""
        node.add_on_set_parameters_callback(self._validate)
        try:
            node.declare_parameters("", [(s.name, s.default, descriptor(s)) for s in specs])
        except InvalidParameterValueException as exc:
            raise StartupError(f"bad parameters: {self.last_reason or one_line(exc)}") from exc
        except InvalidParameterTypeException as exc:
            text = str(exc.args[0]) if exc.args else str(exc)
            name = text.rsplit(": ", 1)[-1]
            want = _type_name(self._specs[name]) if name in self._specs else "?"
            raise StartupError(
                f"bad parameters: {name}: wrong type, expected {want} "
                f"({text.rsplit(': ', 1)[0]}; write doubles with a decimal point)"
            ) from exc
        self._declaring = False
        unknown = unknown_overrides(node, specs)
        if unknown:
            raise StartupError(f"bad parameters: unknown parameter(s): {', '.join(unknown)}")
        self.values: dict[str, Any] = {n: plain(node.get_parameter(n).value) for n in self._specs}
        try:
            self.config = build(self.values)
        except ValueError as exc:
            raise StartupError(f"bad parameters: {one_line(exc)}") from exc
        node.add_post_set_parameters_callback(self._apply_accepted)

    def _changes(self, changes: list[Parameter]) -> tuple[list[str], dict[str, Any]]:
        """Our names among ``changes`` and the complete value set they would give."""
        ours = [p for p in changes if p.name in self._specs]
        return [p.name for p in ours], {**self.values, **{p.name: plain(p.value) for p in ours}}

    def _validate(self, changes: list[Parameter]) -> SetParametersResult:
        """On-set callback: accept or reject ``changes`` as a whole; applies nothing."""
        try:
            for p in changes:
                if p.name not in self._specs:
                    continue
                if p.type_ == Parameter.Type.NOT_SET:
                    raise ValueError(f"{p.name}: cannot be undeclared")
                self._specs[p.name].check(plain(p.value))
            if not self._declaring:  # (while declaring, the set is not complete yet)
                names, values = self._changes(changes)
                if names:
                    self._build(values)
        except ValueError as exc:
            self.last_reason = one_line(exc)
            return SetParametersResult(successful=False, reason=self.last_reason)
        return SetParametersResult(successful=True)

    def _apply_accepted(self, changes: list[Parameter]) -> None:
        """Post-set callback: the accepted ``changes`` are stored; make them the configuration
        (``build`` of the very set :meth:`_validate` accepted) and apply it."""
        names, values = self._changes(changes)
        if not names:
            return
        self.values = values
        self.config = self._build(values)
        if self._apply is not None:
            self._apply(self.config, names)


# ------------------------------------------------------------------------------ executors
def make_executor(name: str) -> Any:
    """``single`` -> SingleThreadedExecutor, ``events`` -> rclpy's experimental EventsExecutor."""
    if name == "events":
        from rclpy.experimental import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


@contextmanager
def attached(node: Node, executor_name: str) -> Iterator[Any]:
    """An executor (:func:`make_executor`) with ``node`` added; removed and shut down after."""
    ex = make_executor(executor_name)
    ex.add_node(node)
    try:
        yield ex
    finally:
        ex.remove_node(node)
        ex.shutdown()


def spin_once(executor: Any, timeout: float) -> bool:
    """One spin bounded by ``timeout`` s; False once the context is shut down.

    A SIGINT/SIGTERM shuts the context down asynchronously, so a callback running at that
    moment may fail to publish; that error is the shutdown, not a fault.
    """
    try:
        executor.spin_once(timeout_sec=timeout)
    except ExternalShutdownException:
        return False
    except Exception:
        if rclpy.ok():
            raise
        return False
    return rclpy.ok()


def spin(node: Node, executor_name: str, until: Callable[[], bool] | None = None) -> None:
    """Spin ``node`` until shutdown (or ``until()``); every spin has a finite timeout (the
    EventsExecutor hangs otherwise)."""
    with attached(node, executor_name) as ex:
        while not (until is not None and until()) and spin_once(ex, 0.1):
            pass


# ------------------------------------------------------------------------------ process
def init(node_name: str, args: Sequence[str] | None, signal_handlers: bool = True) -> bool:
    """``rclpy.init`` (with rclpy's SIGINT/SIGTERM handlers unless ``signal_handlers`` is
    False); on bad ``--ros-args`` print one line and return False."""
    options = None if signal_handlers else SignalHandlerOptions.NO  # None: rclpy's default
    try:
        rclpy.init(args=list(args) if args is not None else None, signal_handler_options=options)
    except Exception as exc:  # rclpy raises RCLError subclasses for bad arguments
        print(f"{node_name}: bad arguments: {one_line(exc)}", file=sys.stderr)
        return False
    return True


def shutdown() -> None:
    """``rclpy.try_shutdown()``, tolerating the race with a signal handler that shut the
    context down between its ``ok()`` check and its ``shutdown()`` (RCLError "rcl_shutdown
    already called")."""
    try:
        rclpy.try_shutdown()
    except RuntimeError:
        if rclpy.ok():
            raise


class StopFlag:
    """Calling it says whether SIGINT/SIGTERM asked the node to stop (``own_signals``)."""

    def __init__(self) -> None:
        self.requested = False

    def __call__(self) -> bool:
        return self.requested

    def request(self, signum: int, frame: FrameType | None) -> None:
        """Signal handler: remember the request; the node's loop ends at its next check."""
        self.requested = True


def run_node(
    node_name: str,
    args: Sequence[str] | None,
    make: Callable[[], N],
    body: Callable[[N, StopFlag], int],
    *,
    finish: Callable[[N], None] | None = None,
    own_signals: bool = False,
) -> int:
    """Run a node process from ``rclpy.init`` to shutdown; return its exit code.

    Bad ``--ros-args``, or ``make()`` / ``body`` raising :class:`StartupError` or a rclpy
    ``ParameterException``: one line ``<node_name>: ...`` on stderr, exit 2. Otherwise
    ``body(node, stop)`` runs the node and returns the exit code. SIGINT/SIGTERM: by default
    rclpy's handlers shut the context down, so every spin loop ends (KeyboardInterrupt,
    ExternalShutdownException and an error raised under a shut-down context count as a clean
    stop); with ``own_signals`` they only set ``stop()``, so that ``body`` can end at a
    message boundary. Finally ``finish(node)`` (if given), ``destroy_node()`` and
    :func:`shutdown`; signal handlers installed here are restored.
    """
    stop = StopFlag()
    if not init(node_name, args, signal_handlers=not own_signals):
        return 2
    previous: dict[int, Any] = {}
    if own_signals:
        previous = {s: signal.signal(s, stop.request) for s in (signal.SIGINT, signal.SIGTERM)}
    node: N | None = None
    code = 0
    try:
        node = make()
        code = body(node, stop)
    except StartupError as exc:
        print(f"{node_name}: {one_line(exc)}", file=sys.stderr)
        code = 2
    except ParameterException as exc:
        print(f"{node_name}: bad parameters: {one_line(exc)}", file=sys.stderr)
        code = 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise
        # else: SIGINT/SIGTERM shut the context down under a publish; a clean stop.
    finally:
        if node is not None:
            if finish is not None:
                finish(node)
            node.destroy_node()
        shutdown()
        for s, handler in previous.items():
            signal.signal(s, handler)
    return code


# ------------------------------------------------------------------------------ messages
def stamp_ns(msg: Any) -> int:
    """Header stamp of ``msg`` in integer nanoseconds."""
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def labelled_array(labels: Sequence[str]) -> Float64MultiArray:
    """A Float64MultiArray of ``len(labels)`` zeros whose layout carries the labels."""
    n = len(labels)
    msg = Float64MultiArray(data=[0.0] * n)
    msg.layout.dim = [MultiArrayDimension(label=interface.layout_label(labels), size=n, stride=n)]
    return msg


class Diagnostics:
    """Publishes one status ``<node name>: <what>`` on /diagnostics every ``period`` s (steady
    clock); ``report()`` gives its level (:data:`OK`, :data:`WARN`, :data:`ERROR`), message and
    key/value pairs."""

    def __init__(
        self,
        node: Node,
        what: str,
        hardware_id: str,
        report: Callable[[], tuple[bytes, str, Mapping[str, str]]],
        period: float = 1.0,
    ) -> None:
        self._node = node
        self._name = f"{node.get_name()}: {what}"
        self._hardware_id = hardware_id
        self._report = report
        self.pub = node.create_publisher(DiagnosticArray, interface.DIAGNOSTICS.name, PUB_QOS)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timer = node.create_timer(period, self.publish, clock=steady)

    def publish(self) -> None:
        """Publish the current report now."""
        level, message, values = self._report()
        status = DiagnosticStatus(
            level=level,
            name=self._name,
            message=message,
            hardware_id=self._hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in values.items()],
        )
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self._node.get_clock().now().to_msg()
        self.pub.publish(arr)
