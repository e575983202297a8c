"""The controller node as a process over DDS, driven by a test node playing the sim.

Every output is checked against the pure core (Controller) replayed on the same samples,
so the node adds nothing but transport: name matching, time base, rejects, switching.
"""

from __future__ import annotations

import math
import os
import random
import signal
import sys
from pathlib import Path
from typing import Any

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rosproc import J1, J2, PERIOD_NS, FakeSim, Nodes, Probe, diag_of, stamp
from sensor_msgs.msg import JointState

from arm2dof_control import ros_interface as ifc
from arm2dof_control.apps.processes import Process, module_argv
from arm2dof_control.core import controller_params as params
from arm2dof_control.core.controller import Controller, ControlStep
from arm2dof_control.core.model import mass_matrix_terms
from arm2dof_control.core.trajectory import IDLE, STATE_CODES
from arm2dof_control.ros import descriptor
from arm2dof_control.ros_interface import STATE_LABELS

pytestmark = pytest.mark.ros

NODE = f"/{ifc.CONTROLLER_NODE}"
IX = {name: i for i, name in enumerate(STATE_LABELS)}


def state_row(step: ControlStep) -> list[float]:
    """The ~/state row of ``step`` with no trajectory taken: the step's columns, then the
    idle trajectory columns (state idle, no path violations)."""
    return [*step.state_vector(), float(STATE_CODES[IDLE]), 0.0]


def start(nodes: Nodes, *args: str) -> Process:
    """The controller stepping on each sample, never stale in these tests (see test_safety)."""
    return nodes.controller("-p", "rate_hz:=0.0", "-p", "input_timeout:=10.0", *args)


def replay(values: dict[str, Any], sent: list, switch: tuple[int, dict] | None = None) -> list:
    """The core's steps for ``sent`` (optionally reconfigured before step ``switch[0]``)."""
    ctrl = Controller(params.controller_config(values).core)
    out = []
    origin = sent[0][0]
    for i, (st, q, qd) in enumerate(sent):
        if switch is not None and i == switch[0]:
            ctrl.reconfigure(params.controller_config({**values, **switch[1]}).core)
        out.append(ctrl.step((st - origin) * 1e-9, q, qd))
    return out


def test_descriptors_carry_type_range_and_read_only() -> None:
    spec = {s.name: s for s in params.controller_params()}
    d = descriptor(spec["input_timeout"])
    assert d.floating_point_range[0].from_value == 0.0
    assert d.floating_point_range[0].to_value == 10.0  # bounded (safety: no "never stale")
    assert "[s]" in d.description
    assert descriptor(spec["rate_hz"]).read_only
    assert not descriptor(spec["smc.lambda"]).floating_point_range  # arrays: checked by us


def test_outputs_answer_each_sample_by_name_and_stamp(nodes: Nodes, probe: Probe) -> None:
    start(nodes)
    sim = FakeSim(probe)
    sim.connect()
    for k in range(30):
        sim.step(k)
    sim.settle()
    expected = replay({"rate_hz": 0.0}, sim.sent)
    assert [stamp(m) for m in sim.cmd] == [s[0] for s in sim.sent]
    assert [stamp(m) for m in sim.ref] == [s[0] for s in sim.sent]
    for i, step in enumerate(expected):
        # Exact: the node runs the same core on the same numbers.
        assert list(sim.cmd[i].effort) == list(step.tau)
        assert list(sim.cmd[i].name) == [J1, J2]
        assert list(sim.eff[i].data) == list(step.tau)
        assert list(sim.cur[i].data) == list(step.current)
        assert list(sim.ref[i].position) == list(step.ref.q)
        assert list(sim.ref[i].velocity) == list(step.ref.qd)
        assert list(sim.state[i].data) == state_row(step)
    assert sim.state[0].layout.dim[0].label == ",".join(STATE_LABELS)
    assert sim.state[0].layout.dim[0].size == len(STATE_LABELS)
    assert sim.state[-1].data[IX["t"]] == pytest.approx(29 * PERIOD_NS * 1e-9, abs=1e-15)


def test_timer_mode_uses_each_sample_at_most_once(nodes: Nodes, probe: Probe) -> None:
    nodes.controller("-p", "input_timeout:=10.0")  # rate_hz 800
    sim = FakeSim(probe)
    sim.connect()
    stamps = []
    for k in range(15):
        st, q, qd = sim.good(k)
        stamps.append(st)
        sim.publish(st, q, qd)
        probe.spin_for(0.02)  # 16 timer periods between samples
    probe.spin_for(0.1)
    got = [stamp(m) for m in sim.cmd]
    assert got, "no command in timer mode"
    assert len(got) == len(set(got)), "a sample was answered twice"
    assert set(got) <= set(stamps)
    assert got == sorted(got)


def test_bad_samples_are_rejected_counted_and_never_reach_outputs(
    nodes: Nodes, probe: Probe
) -> None:
    start(nodes)
    sim = FakeSim(probe)
    sim.connect()
    sim.step(0)
    sim.step(1)
    st, q, qd = sim.good(2)
    bad = [
        (st, (math.nan, q[1]), qd, (J1, J2)),
        (st, q, (qd[0], math.inf), (J1, J2)),
        (st, q, qd, (J1, "wrist")),
        (st, q, qd, (J1, J1)),
        (sim.sent[1][0], q, qd, (J1, J2)),  # same stamp as the previous
        (sim.sent[0][0], q, qd, (J1, J2)),  # older stamp
    ]
    for b in bad:
        sim.publish(*b)
    wrong_size = JointState(name=[J1, J2], position=[0.1], velocity=[0.0, 0.0])
    wrong_size.header.stamp.nanosec = st
    sim.pub.publish(wrong_size)
    no_velocity = JointState(name=[J1, J2], position=[0.1, 0.2])
    no_velocity.header.stamp.nanosec = st
    sim.pub.publish(no_velocity)
    probe.spin_for(0.5)
    assert len(sim.cmd) == 2
    sim.step(2)  # the controller still works, and its time base is intact
    sim.step(3)
    sim.settle()
    vals = sim.diag_values()
    assert vals["rejected_nonfinite"] == "2"
    assert vals["rejected_names"] == "2"
    assert vals["rejected_stamp"] == "2"
    assert vals["rejected_size"] == "2"
    assert vals["rejected"] == "8"
    assert vals["steps"] == "4"
    expected = replay({"rate_hz": 0.0}, sim.sent)
    assert [list(m.effort) for m in sim.cmd] == [list(s.tau) for s in expected]
    for topic in (sim.eff, sim.cur, sim.state):
        assert all(math.isfinite(x) for m in topic for x in m.data)


def test_set_parameters_switches_or_rejects_with_reason(nodes: Nodes, probe: Probe) -> None:
    start(nodes)
    sim = FakeSim(probe)
    sim.connect()
    sim.step(0)
    before = probe.get_parameters(NODE, ["controller", "smc.lambda", "nismc.beta"])
    for change, reason in [
        ({"smc.lambda": [60.0]}, "smc.lambda: expected 2 elements"),
        ({"nismc.beta": [800.0, -1.0]}, "nismc.beta: must be (0, 10000]"),
        ({"controller": "pid"}, "controller: 'pid' is not one of"),
        ({"rate_hz": 100.0}, "read-only"),
        ({"smc.lambda": [60, 60]}, "Wrong parameter type"),  # integers: ROS type check
    ]:
        (res,) = probe.set_parameters(NODE, change)
        assert not res.successful, change
        assert reason in res.reason, res.reason
    (res,) = probe.set_parameters(NODE, {"no.such": 1.0})
    assert not res.successful
    assert probe.get_parameters(NODE, ["controller", "smc.lambda", "nismc.beta"]) == before
    sim.step(1)
    assert sim.state[-1].data[IX["law_id"]] == 1.0
    assert sim.state[-1].data[IX["switch_count"]] == 0.0
    res = probe.set_parameters(
        NODE, {"controller": "hnismc", "nismc.alpha": [800.0, 800.0]}, atomic=True
    )
    assert res.successful, res.reason
    assert probe.get_parameters(NODE, ["controller", "nismc.alpha"]) == [
        "hnismc",
        [800.0, 800.0],
    ]
    sim.step(2)
    sim.settle()
    assert sim.state[-1].data[IX["law_id"]] == 3.0
    assert sim.state[-1].data[IX["switch_count"]] == 1.0
    assert sim.diag_values()["law"] == "hnismc"


@pytest.mark.parametrize(
    ("old", "new"),
    [
        ("smc", {"controller": "nismc"}),
        ("nismc", {"controller": "hnismc"}),
        ("hnismc", {"controller": "smc", "smc.gamma": [12.0, 8.0]}),
    ],
)
def test_switch_is_bumpless(nodes: Nodes, probe: Probe, old: str, new: dict) -> None:
    # docs/ros_interface.md, "The bumpless bound": at the switch step k,
    # tau_new(k) - tau_old(k) = M(q_k) (u_r,new + u_h,new - u_r,old - u_h,old) exactly.
    values = {"rate_hz": 0.0, "controller": old}
    start(nodes, "-p", f"controller:={old}")
    sim = FakeSim(probe)
    sim.connect()
    k = 12
    for i in range(k):
        sim.step(i)
    res = probe.set_parameters(NODE, new, atomic=True)
    assert res.successful, res.reason
    for i in range(k, k + 10):
        sim.step(i)
    sim.settle()
    old_run = replay(values, sim.sent)
    new_run = replay(values, sim.sent, switch=(k, new))
    got = [list(m.effort) for m in sim.cmd]
    assert got == [list(s.tau) for s in new_run]  # the node did exactly the core's switch
    s_new, s_old = new_run[k], old_run[k]
    assert s_new.switch_count == 1 and not any(s_new.saturated) and not any(s_old.saturated)
    model = params.controller_config(values).core.law.model
    m11, m12, m22 = mass_matrix_terms(model, sim.sent[k][1][1])
    d = [
        s_new.law.u_r[j] + s_new.law.u_h[j] - s_old.law.u_r[j] - s_old.law.u_h[j] for j in range(2)
    ]
    jump = (m11 * d[0] + m12 * d[1], m12 * d[0] + m22 * d[1])
    for j in range(2):
        assert got[k][j] - s_old.tau[j] == pytest.approx(jump[j], abs=1e-9)
    state = sim.state[k].data
    assert state[IX["law_id"]] == {"smc": 1, "nismc": 2, "hnismc": 3}[new.get("controller", old)]
    assert state[IX["t"]] == pytest.approx(k * PERIOD_NS * 1e-9, abs=1e-15)


@pytest.mark.parametrize(
    ("yaml_body", "fragment"),
    [
        ("smc.lambda: [50.0]", "smc.lambda: expected 2 elements"),
        ("smc.lamda: [50.0, 50.0]", "unknown parameter(s): smc.lamda"),
        ("controller: fuzzy", "controller: 'fuzzy' is not one of"),
        ("smc.gamma: [10, 10]", "smc.gamma"),  # integer array: ROS type check
        ("input_timeout: -0.5", "input_timeout"),
    ],
)
def test_bad_startup_parameters_exit_nonzero_with_one_line(
    nodes: Nodes, tmp_path: Path, yaml_body: str, fragment: str
) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(f"{ifc.CONTROLLER_NODE}:\n  ros__parameters:\n    {yaml_body}\n")
    proc = nodes.controller("--params-file", str(f))
    assert proc.wait(timeout=20.0) == 2
    lines = [ln for ln in proc.output().splitlines() if "bad parameters" in ln]
    assert len(lines) == 1, proc.output()
    assert lines[0].startswith(f"{ifc.CONTROLLER_NODE}: bad parameters:")
    assert fragment in lines[0]


def test_presets_and_scenario_file_load(nodes: Nodes, probe: Probe) -> None:
    cfg = Path(__file__).resolve().parents[2] / "config"
    nodes.controller(
        "--params-file",
        str(cfg / "sim_default.yaml"),
        "--params-file",
        str(cfg / "hnismc_b.yaml"),
        "-p",
        "rate_hz:=0.0",
    )
    names = ["controller", "nismc.alpha", "nismc.beta", "model.rotor_inertia", "torque_limit"]
    assert probe.spin_until(lambda: probe.node.count_publishers(ifc.STATE.path) >= 1, 15.0)
    got = probe.get_parameters(NODE, names)
    assert got[:3] == ["hnismc", [800.0, 800.0], [50.0, 50.0]]
    assert got[3] == pytest.approx([0.181, 0.181], rel=1e-12)
    assert all(math.isinf(x) for x in got[4])


def test_installed_console_script_runs(nodes: Nodes) -> None:
    # `pip install .` puts controller_node next to the interpreter (PYTHONPATH points the
    # script at this source tree, so it runs the code under test).
    script = Path(sys.executable).parent / "controller_node"
    if not script.is_file():
        pytest.skip("controller_node is not installed in this interpreter's bin/")
    proc = nodes.start("script", [str(script), "--ros-args", "-p", "controller:=pd"])
    try:
        assert proc.wait(timeout=20.0) == 2
        assert f"{ifc.CONTROLLER_NODE}: bad parameters: controller: 'pd'" in proc.output()
    finally:
        proc.stop()


def test_a_limit_change_is_not_a_law_switch(nodes: Nodes, probe: Probe) -> None:
    # Finding 9: "reconfigure (torque_limit)" was logged and counted as a law switch.
    ctrl = start(nodes)
    sim = FakeSim(probe)
    sim.connect()
    sim.step(0)
    for change in ({"torque_limit": [3.0, 2.0]}, {"drive.current_limit": [4.0, 4.0]}):
        assert probe.set_parameters(NODE, change, atomic=True).successful
    for k in (1, 2):
        sim.step(k)
    sim.settle()
    assert sim.state[-1].data[IX["switch_count"]] == 0.0
    assert sim.diag_values()["switch_count"] == "0"
    out = ctrl.output()
    assert "limits or settings changed (torque_limit)" in out
    assert "switched to law" not in out and "reconfigure requested" not in out
    assert probe.set_parameters(NODE, {"smc.gamma": [9.0, 8.0]}, atomic=True).successful
    sim.step(3)
    sim.settle()
    assert sim.state[-1].data[IX["switch_count"]] == 1.0  # a gain change still is one


def test_autostart_configures_and_activates_at_start(nodes: Nodes, probe: Probe) -> None:
    start(nodes)
    sim = FakeSim(probe)
    sim.connect()
    assert probe.lifecycle_state(NODE) == "active"
    cli = nodes.start(
        "lifecycle", module_argv("arm2dof_control.apps.cli", "lifecycle", "get", NODE)
    )
    assert cli.wait(30.0) == 0, cli.output()
    assert cli.output().strip().splitlines()[-1] == "active", cli.output()
    sim.step(0)
    assert sim.diag_values()["lifecycle"] == "active"


def fed_unanswered(probe: Probe, sim: FakeSim, ks: range, total: int) -> dict[str, str]:
    """Publish samples ``ks`` without waiting for answers; the controller's diagnostics once
    they report ``total`` samples accepted in all (every command it sent for them was sent
    before that report)."""
    for k in ks:
        sim.publish(*sim.good(k))
        probe.spin_for(0.005)
    vals: dict[str, str] = {}

    def counted() -> bool:
        vals.update(diag_of(sim.diag, f"{ifc.CONTROLLER_NODE}: "))
        return vals.get("samples") == str(total)

    assert probe.spin_until(counted, 10.0), vals
    probe.spin_for(0.2)  # the other topics' writers: what was sent before has arrived
    return vals


@pytest.mark.parametrize("rate_hz", ["0.0", "800.0"])
def test_autostart_false_commands_only_while_active(
    nodes: Nodes, probe: Probe, rate_hz: str
) -> None:
    ctrl = nodes.controller(
        "-p", f"rate_hz:={rate_hz}", "-p", "input_timeout:=10.0", "-p", "autostart:=false"
    )
    sim = FakeSim(probe)
    sim.connect()
    outputs = (sim.cmd, sim.eff, sim.cur, sim.ref, sim.state)

    def counts() -> list[int]:
        return [len(m) for m in outputs]

    assert probe.lifecycle_state(NODE) == "unconfigured"
    vals = fed_unanswered(probe, sim, range(0, 10), 10)
    assert vals["lifecycle"] == "unconfigured" and vals["steps"] == "0"
    assert counts() == [0] * 5, "commanded while unconfigured"
    # Parameters and a law switch are taken while not active, and apply at activation.
    assert probe.set_parameters(NODE, {"controller": "hnismc"}, atomic=True).successful
    assert probe.change_state(NODE, "configure") and probe.lifecycle_state(NODE) == "inactive"
    vals = fed_unanswered(probe, sim, range(10, 20), 20)
    assert vals["lifecycle"] == "inactive" and vals["law_requested"] == "hnismc"
    assert counts() == [0] * 5, "commanded while inactive"

    assert probe.change_state(NODE, "activate") and probe.lifecycle_state(NODE) == "active"
    for k in range(20, 30):
        sim.step(k)
    sim.settle()
    assert counts() == [10] * 5
    # Exactly the core's run from activation on: the law with the new parameters, fresh,
    # law time 0 at the first sample after activation.
    expected = replay({"controller": "hnismc"}, sim.sent)
    assert [list(m.effort) for m in sim.cmd] == [list(s.tau) for s in expected]
    assert [list(m.data) for m in sim.state] == [state_row(s) for s in expected]
    assert sim.state[0].data[IX["t"]] == 0.0 and sim.state[-1].data[IX["law_id"]] == 3.0
    assert sim.state[-1].data[IX["switch_count"]] == 0.0

    # deactivate: one zero command (on_timeout: zero) on the three command topics, then none.
    assert probe.change_state(NODE, "deactivate") and probe.lifecycle_state(NODE) == "inactive"
    fed_unanswered(probe, sim, range(30, 40), 40)
    assert counts() == [11, 11, 11, 10, 10], ctrl.output()
    assert list(sim.cmd[-1].effort) == [0.0, 0.0] and list(sim.cmd[-1].name) == [J1, J2]
    assert list(sim.eff[-1].data) == [0.0, 0.0] and list(sim.cur[-1].data) == [0.0, 0.0]
    assert "commanding stopped (one zero command sent)" in ctrl.output()

    # cleanup, configure, activate: commanding again, the law time from 0 again.
    for transition, state in [("cleanup", "unconfigured"), ("configure", "inactive"),
                              ("activate", "active")]:  # fmt: skip
        assert probe.change_state(NODE, transition), transition
        assert probe.lifecycle_state(NODE) == state
    sim.step(40)
    sim.step(41)
    sim.settle()
    assert counts() == [13, 13, 13, 12, 12]
    assert sim.state[-2].data[IX["t"]] == 0.0
    assert sim.state[-1].data[IX["t"]] == pytest.approx(PERIOD_NS * 1e-9, abs=1e-15)

    # shutdown from active: the same one safe command, then nothing, whatever comes in.
    assert probe.change_state(NODE, "shutdown") and probe.lifecycle_state(NODE) == "finalized"
    vals = fed_unanswered(probe, sim, range(42, 50), 50)
    assert vals["lifecycle"] == "finalized"
    assert counts() == [14, 14, 14, 12, 12]
    assert list(sim.eff[-1].data) == [0.0, 0.0]
    assert not probe.change_state(NODE, "activate")  # finalized is final


@pytest.mark.parametrize(
    ("sig", "executor"), [(signal.SIGINT, "events"), (signal.SIGTERM, "single")]
)
def test_an_interrupt_sends_one_safe_command_before_exit(
    nodes: Nodes, probe: Probe, sig: signal.Signals, executor: str
) -> None:
    # Active and commanding, then SIGINT/SIGTERM: the shutdown transition's one zero command
    # (on_timeout: zero) on the three command topics, received here before the exit.
    ctrl = start(nodes, "-p", f"executor:={executor}")
    sim = FakeSim(probe)
    sim.connect()
    for k in range(5):
        sim.step(k)
    sim.settle()
    assert [len(m) for m in (sim.cmd, sim.eff, sim.cur)] == [5, 5, 5]
    assert all(any(x != 0.0 for x in m.effort) for m in sim.cmd)  # gravity: never zero
    ctrl.send(sig)
    assert probe.spin_until(lambda: min(len(sim.cmd), len(sim.eff), len(sim.cur)) >= 6, 10.0), (
        ctrl.output()
    )
    assert ctrl.wait(10.0) == 0, ctrl.output()
    probe.spin_for(0.2)  # nothing more comes
    assert [len(m) for m in (sim.cmd, sim.eff, sim.cur)] == [6, 6, 6]
    assert list(sim.cmd[-1].effort) == [0.0, 0.0] and list(sim.cmd[-1].name) == [J1, J2]
    assert list(sim.eff[-1].data) == [0.0, 0.0] and list(sim.cur[-1].data) == [0.0, 0.0]
    assert len(sim.ref) == len(sim.state) == 5  # not a step: no reference, no state
    assert "commanding stopped (one zero command sent)" in ctrl.output()


def test_an_interrupt_before_any_command_sends_nothing(nodes: Nodes, probe: Probe) -> None:
    ctrl = start(nodes)
    sim = FakeSim(probe)
    sim.connect()
    ctrl.send(signal.SIGINT)
    assert ctrl.wait(10.0) == 0, ctrl.output()
    probe.spin_for(0.3)
    assert [len(m) for m in (sim.cmd, sim.eff, sim.cur)] == [0, 0, 0]
    assert "commanding stopped (nothing had been commanded)" in ctrl.output()


def test_the_direct_reader_agrees_with_the_full_decoder() -> None:
    # cdr.read_joint_state reads the usual sample itself; anything else must come back None
    # (then the node decodes it in full), and the fields must equal the full decoder's.
    from rclpy.serialization import serialize_message

    from arm2dof_control.bag import cdr
    from arm2dof_control.bag.cdr import read_joint_state

    names = (J1.encode() + b"\0", J2.encode() + b"\0")
    rnd = random.Random(3)
    usual = 0
    for _ in range(3000):
        nm = rnd.choice([[J1, J2], [J2, J1], [J1, J2, "w"], [J1], [], [J1, "elbo"]])
        msg = JointState(
            name=nm,
            position=[rnd.uniform(-1, 1) for _ in range(rnd.choice([len(nm), 2, 1, 0]))],
            velocity=[rnd.uniform(-1, 1) for _ in range(rnd.choice([len(nm), 2, 3]))],
            effort=[1.0] * rnd.randint(0, 3),
        )
        msg.header.frame_id = "f" * rnd.randint(0, 9)
        msg.header.stamp.sec = rnd.randint(0, 2**31 - 1)
        msg.header.stamp.nanosec = rnd.randint(0, 10**9 - 1)
        data = serialize_message(msg)
        got = read_joint_state(data, names)
        ref = cdr.deserialize_prefix(ifc.JOINT_STATE_TYPE, data)[0]
        if list(ref.name) == [J1, J2] and len(ref.position) == 2 and len(ref.velocity) == 2:
            usual += 1
            st = ref.header.stamp.sec * 1_000_000_000 + ref.header.stamp.nanosec
            assert got == (st, tuple(ref.position), tuple(ref.velocity))
        else:
            assert got is None, msg
    assert usual > 100
    assert read_joint_state(b"\x00\x00\x00\x00" + data[4:], names) is None  # big endian
    assert read_joint_state(data[:20], names) is None  # truncated


def test_a_latched_output_fault_is_an_error_until_cleared(probe: Probe) -> None:
    # No accepted parameter or input trips the core's output guard (its property test,
    # test/arm2dof_control/core/test_safety.py), so the latch is set here as a trip sets it, to
    # check what the node reports and that ~/clear_fault unlatches it.
    from std_srvs.srv import Trigger

    from arm2dof_control.nodes.controller_node import ControllerNode

    node = ControllerNode(context=probe.context)
    probe.executor.add_node(node)
    diag = probe.collect(DiagnosticArray, ifc.DIAGNOSTICS.path)
    try:
        node.controller.fault = "command out of limits or not finite: tau [nan, 0.0]"
        node.controller.fault_count += 1
        n = len(diag)
        assert probe.spin_until(lambda: len(diag) > n, 3.0)
        (st,) = diag[-1].status
        values = {kv.key: kv.value for kv in st.values}
        assert st.level == DiagnosticStatus.ERROR
        assert st.message.startswith("output fault latched (command out of limits")
        assert values["output_faults"] == "1" and "tau [nan, 0.0]" in values["output_fault"]
        srv = f"{NODE}/clear_fault"
        res = probe._call(Trigger, srv, Trigger.Request(), 5.0)
        assert res.success and res.message.startswith("output fault cleared: command out")
        assert node.controller.fault is None
        res = probe._call(Trigger, srv, Trigger.Request(), 5.0)
        assert res.success and res.message == "no output fault latched"
        n = len(diag)
        assert probe.spin_until(lambda: len(diag) > n, 3.0)
        assert diag[-1].status[0].level != DiagnosticStatus.ERROR
        assert {kv.key: kv.value for kv in diag[-1].status[0].values}["output_faults"] == "1"
    finally:
        probe.executor.remove_node(node)
        node.destroy_node()


@pytest.mark.parametrize(
    "module", ["arm2dof_control.nodes.controller_node", "arm2dof_sim.nodes.sim_node"]
)
def test_rt_priority_and_cpu_affinity_apply_to_every_thread_or_warn(
    nodes: Nodes, module: str
) -> None:
    proc = nodes.node(module, "-p", "rt_priority:=3", "-p", "cpu_affinity:=0")
    proc.wait_ready(log_line="CPU affinity", timeout=60.0)
    out = proc.output()
    fifo = "SCHED_FIFO priority 3 for" in out
    assert fifo or "rt_priority 3: SCHED_FIFO not permitted" in out, out
    threads = [int(t) for t in os.listdir(f"/proc/{proc.pid}/task")]
    n = int(out.split("CPU affinity [0] for ")[1].split()[0])
    assert len(threads) >= n
    for tid in sorted(threads)[:n]:  # the threads there at startup (lowest ids)
        assert os.sched_getaffinity(tid) == {0}
        if fifo:
            assert os.sched_getscheduler(tid) == os.SCHED_FIFO
            assert os.sched_getparam(tid).sched_priority == 3


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("-p", "rt_priority:=100"), "rt_priority out of range"),
        (("-p", "cpu_affinity:=a-b"), "cpu_affinity: 'a-b' is not a CPU list"),
        (("-p", "loop_rate_min_fraction:=0.0"), "loop_rate_min_fraction: must be (0, 1]"),
        (("-p", "max_stamp_ahead:=-1.0"), "max_stamp_ahead out of range"),
    ],
)
def test_bad_safety_and_realtime_parameters_exit_2(
    nodes: Nodes, args: tuple[str, ...], message: str
) -> None:
    proc = nodes.controller(*args)
    assert proc.wait(30.0) == 2
    lines = proc.output().strip().splitlines()
    assert len(lines) == 1 and message in lines[0], lines
