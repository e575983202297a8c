"""The ROS shell every arm2dof node shares, split by job (layer ``ros``: rclpy).

- :mod:`.process`: process life (``AMENT_PREFIX_PATH``, ``rclpy.init``, executors, spin,
  SIGINT/SIGTERM, shutdown);
- :mod:`.parameters`: declaring, validating and applying parameters (:class:`ParamBinding`);
- :mod:`.qos`: the QoS profiles; :mod:`.realtime`: SCHED_FIFO and CPU affinity;
- :mod:`.lifecycle`: lifecycle state and autostart; :mod:`.diagnostics`: /diagnostics and
  throttled logging; :mod:`.messages`: message helpers;
- :mod:`.start_barrier`, :mod:`.step_publisher`, :mod:`.trajectory_input`: the run's start
  barrier, the controller step's topics and ``~/joint_trajectory`` (imported by their own
  paths: they load more than the plumbing).

The names below are the public API; nodes import them from here.
"""

from arm2dof_control.ros.diagnostics import ERROR, OK, WARN, Diagnostics, LogThrottle
from arm2dof_control.ros.lifecycle import autostart, lifecycle_state
from arm2dof_control.ros.messages import (
    fill_joint_state,
    joint_state,
    labelled_array,
    publish_robot_description,
    stamp_ns,
)
from arm2dof_control.ros.parameters import (
    REASON_MAX,
    REASON_TOKEN_MAX,
    ParamBinding,
    Spec,
    descriptor,
    float_word,
    plain,
    short_reason,
    unknown_overrides,
)
from arm2dof_control.ros.process import (
    StartupError,
    StopFlag,
    attached,
    ensure_ament_prefix,
    init,
    make_executor,
    one_line,
    run_node,
    running,
    shutdown,
    spin,
    spin_once,
)
from arm2dof_control.ros.qos import INPUT_QOS, LATCHED_QOS, PUB_QOS, SUB_QOS
from arm2dof_control.ros.realtime import RealTimeSettings, apply_realtime, process_threads

__all__ = [
    "ERROR",
    "INPUT_QOS",
    "LATCHED_QOS",
    "OK",
    "PUB_QOS",
    "REASON_MAX",
    "REASON_TOKEN_MAX",
    "SUB_QOS",
    "WARN",
    "Diagnostics",
    "LogThrottle",
    "ParamBinding",
    "RealTimeSettings",
    "Spec",
    "StartupError",
    "StopFlag",
    "apply_realtime",
    "attached",
    "autostart",
    "descriptor",
    "ensure_ament_prefix",
    "fill_joint_state",
    "float_word",
    "init",
    "joint_state",
    "labelled_array",
    "lifecycle_state",
    "make_executor",
    "one_line",
    "plain",
    "process_threads",
    "publish_robot_description",
    "run_node",
    "running",
    "short_reason",
    "shutdown",
    "spin",
    "spin_once",
    "stamp_ns",
    "unknown_overrides",
]
