"""Write an offline run as a bag with the same topics, types and stamps as a ROS run.

So the analysis treats offline and ROS runs alike. Per control tick ``j`` (log time = sim
time of the tick, ``t_j``), in the order a lockstep ROS run produces them: ``/clock``,
``/joint_states`` and ``/arm2dof_sim/true_joint_states`` (stamp = the sample's stamp),
then the controller's ``/arm2dof_controller/command`` (JointState, effort = tau, stamp =
the answered sample), ``/effort_controller/commands``, ``/arm2dof_controller/
current_commands``, ``/arm2dof_controller/reference`` and ``/arm2dof_controller/state``.
"""

from __future__ import annotations

from pathlib import Path

from arm2dof_control import cdr
from arm2dof_control import interface as ifc
from arm2dof_control.bag import BagWriter
from arm2dof_sim.engine import RunResult

#: The topics of an offline run (path -> type), in the order a lockstep tick publishes them.
TOPICS: dict[str, str] = {
    t.path: t.type_name
    for t in (
        ifc.CLOCK,
        ifc.JOINT_STATES,
        ifc.TRUE_JOINT_STATES,
        ifc.COMMAND,
        ifc.EFFORT_COMMANDS,
        ifc.CURRENT_COMMANDS,
        ifc.REFERENCE,
        ifc.STATE,
    )
}


def _joint_state(
    stamp_ns: int,
    position: tuple[float, ...] = (),
    velocity: tuple[float, ...] = (),
    effort: tuple[float, ...] = (),
) -> cdr.JointState:
    return cdr.JointState(
        header=cdr.Header(stamp=cdr.Time.from_ns(stamp_ns), frame_id=""),
        name=list(ifc.DEFAULT_JOINTS),
        position=list(position),
        velocity=list(velocity),
        effort=list(effort),
    )


def _array(values: list[float], label: str = "") -> cdr.Float64MultiArray:
    dims = [cdr.MultiArrayDimension(label=label, size=len(values), stride=len(values))]
    return cdr.Float64MultiArray(layout=cdr.MultiArrayLayout(dim=dims, data_offset=0), data=values)


def write_run(result: RunResult, path: str | Path) -> Path:
    """Write ``result`` to a new MCAP bag at ``path`` (refuses to overwrite); return it."""
    path = Path(path)
    sc = result.scenario
    tpa = [d.constants.torque_per_amp for d in sc.sim.drives]
    state_label = ifc.layout_label(ifc.STATE_LABELS)
    joints_label = ifc.layout_label(ifc.DEFAULT_JOINTS)
    with BagWriter(path) as bag:
        for topic, type_name in TOPICS.items():
            bag.add_topic(topic, type_name)
        for j in range(result.t.shape[0]):
            t_ns = j * sc.control_period_ns
            stamp_ns = round(result.stamp[j] * 1e9)
            q, qd = tuple(result.q[j]), tuple(result.qd[j])
            tau = [float(x) for x in result.tau[j]]
            motor = result.motor_current[j]
            msgs: list[tuple[str, object]] = [
                (ifc.CLOCK.path, cdr.Clock(clock=cdr.Time.from_ns(t_ns))),
                (ifc.JOINT_STATES.path, _joint_state(stamp_ns, q, qd)),
                (
                    ifc.TRUE_JOINT_STATES.path,
                    _joint_state(
                        stamp_ns,
                        tuple(result.q_true[j]),
                        tuple(result.qd_true[j]),
                        (motor[0] * tpa[0], motor[1] * tpa[1]),
                    ),
                ),
                (ifc.COMMAND.path, _joint_state(stamp_ns, effort=tuple(tau))),
                (ifc.EFFORT_COMMANDS.path, _array(tau, joints_label)),
                (
                    ifc.CURRENT_COMMANDS.path,
                    _array([float(x) for x in result.current[j]], joints_label),
                ),
                (
                    ifc.REFERENCE.path,
                    _joint_state(stamp_ns, tuple(result.q_d[j]), tuple(result.qd_d[j])),
                ),
                (
                    ifc.STATE.path,
                    _array([float(x) for x in result.state[j]], state_label),
                ),
            ]
            for topic, msg in msgs:
                bag.write_message(topic, msg, t_ns, t_ns)
    return path
