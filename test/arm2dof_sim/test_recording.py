"""Offline runs become bags with the ROS run's topics, readable by rosbags and our reader."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arm2dof_control import interface as ifc
from arm2dof_control.bag import BagError, read_bag
from arm2dof_sim import engine, recording


@pytest.fixture(scope="module")
def short_run() -> engine.RunResult:
    return engine.run(dataclasses.replace(engine.default_scenario("hnismc"), duration=0.25))


def test_every_topic_has_one_message_per_tick(short_run: engine.RunResult, tmp_path: Path) -> None:
    from rosbags.highlevel import AnyReader

    path = recording.write_run(short_run, tmp_path / "run.mcap")
    n = short_run.t.shape[0]
    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == dict.fromkeys(recording.TOPICS, n)
        js: list[Any] = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages(
                [c for c in reader.connections if c.topic == ifc.JOINT_STATES.path]
            )
        ]
        tau: list[Any] = [
            reader.deserialize(raw, c.msgtype)
            for c, _, raw in reader.messages(
                [c for c in reader.connections if c.topic == ifc.EFFORT_COMMANDS.path]
            )
        ]
    np.testing.assert_array_equal([m.position for m in js], short_run.q)
    np.testing.assert_array_equal([m.data for m in tau], short_run.tau)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in js]
    np.testing.assert_array_equal(np.array(stamps) * 1e-9, short_run.stamp)


def test_a_run_is_a_bag_folder_by_default_with_sim_time_log_times(
    short_run: engine.RunResult, tmp_path: Path
) -> None:
    from rosbags.highlevel import AnyReader

    path = recording.write_run(short_run, tmp_path / "run")
    assert sorted(p.name for p in path.iterdir()) == ["metadata.yaml", "run_0.mcap"]
    with AnyReader([path]) as reader:
        assert {c.topic for c in reader.connections} == set(recording.TOPICS)
    period = short_run.scenario.control_period_ns
    sensor_ns = short_run.scenario.sim.sensor_period_ns
    with read_bag(path) as r:
        states = list(r.messages([ifc.JOINT_STATES.path]))
    logs = [m.log_time_ns for m in states]
    assert logs == [j * period for j in range(short_run.t.shape[0])]  # sim time from 0
    offsets = [m.log_time_ns - cdr_ns(m.message.header.stamp) for m in states]
    assert all(0 <= d < sensor_ns for d in offsets)  # the sample's stamp, within its period
    assert recording.write_run(short_run, tmp_path / "flat", layout="file").is_file()


def cdr_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def test_state_topic_round_trips_through_our_reader(
    short_run: engine.RunResult, tmp_path: Path
) -> None:
    path = recording.write_run(short_run, tmp_path / "run.mcap")
    rows = [rec.message.data for rec in read_bag(path).messages([ifc.STATE.path])]
    np.testing.assert_array_equal(np.array(rows), short_run.state)


def test_refuses_to_overwrite(short_run: engine.RunResult, tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(BagError, match="overwrite"):
        recording.write_run(short_run, path)
    assert path.read_bytes() == b"precious"
