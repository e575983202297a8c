"""rosnode.ParamBinding in-process: validation in the on-set callback, application after it."""

from __future__ import annotations

from typing import Any

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosproc import Probe

from arm2dof_control import rosnode
from arm2dof_control.params import ParamError, ParamSpec, ParamType

pytestmark = pytest.mark.ros

SPECS = (
    ParamSpec("gain", ParamType.DOUBLE, 1.0, "a gain", low=0.0),
    ParamSpec("limit", ParamType.DOUBLE, 5.0, "a limit", low=0.0),
    ParamSpec("shape", ParamType.STRING, "sine", "a shape", choices=("sine", "step")),
    ParamSpec("mode", ParamType.STRING, "a", "a mode", choices=("a", "b"), read_only=True),
)


def build(values: dict[str, Any]) -> tuple[float, float, str]:
    """A whole-set rule no single spec can check: gain <= limit."""
    if values["gain"] > values["limit"]:
        raise ParamError(f"gain: must be <= limit ({values['limit']:g}),\n got {values['gain']:g}")
    return (values["gain"], values["limit"], values["mode"])


class Bound:
    """A node with a binding whose ``apply`` records what it saw."""

    def __init__(self, probe: Probe, **kwargs: Any) -> None:
        self.node = Node("binding_test", context=probe.context, **kwargs)
        self.applied: list[tuple[Any, list[str], float]] = []
        self.binding = rosnode.ParamBinding(self.node, SPECS, build, self._apply)

    def _apply(self, cfg: Any, names: list[str]) -> None:
        # The stored value at apply time: the post-set callback runs after rclpy stored it.
        self.applied.append((cfg, names, self.node.get_parameter("gain").value))


def test_a_valid_change_is_applied_after_it_is_stored(probe: Probe) -> None:
    b = Bound(probe)
    assert b.binding.config == (1.0, 5.0, "a") and not b.applied
    (res,) = b.node.set_parameters([Parameter("gain", value=2.0)])
    assert res.successful
    assert b.applied == [((2.0, 5.0, "a"), ["gain"], 2.0)]
    assert b.binding.config == (2.0, 5.0, "a") and b.binding.values["gain"] == 2.0
    res = b.node.set_parameters_atomically(
        [Parameter("limit", value=1.0), Parameter("gain", value=0.5)]
    )
    assert res.successful
    assert b.applied[-1] == ((0.5, 1.0, "a"), ["limit", "gain"], 0.5)
    b.node.destroy_node()


def test_a_rejected_change_changes_nothing_and_gives_one_line(probe: Probe) -> None:
    b = Bound(probe)
    for change, reason in [
        ([Parameter("gain", value=9.0)], "gain: must be <= limit (5), got 9"),  # whole set
        ([Parameter("shape", value="ramp")], "shape: 'ramp' is not one of sine, step"),  # spec
        ([Parameter("gain", value=-1.0)], "out of range"),  # rclpy's descriptor range
        ([Parameter("mode", value="b")], "read-only"),  # rclpy's descriptor check
    ]:
        (res,) = b.node.set_parameters(change)
        assert not res.successful and reason in res.reason and "\n" not in res.reason
    assert not b.applied
    assert b.binding.config == (1.0, 5.0, "a")
    assert b.node.get_parameter("gain").value == 1.0
    b.node.destroy_node()


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ([Parameter("shape", value="ramp")], "bad parameters: shape: 'ramp' is not one of"),
        ([Parameter("gain", value=7.0)], "bad parameters: gain: must be <= limit (5), got 7"),
        ([Parameter("gian", value=1.0)], "bad parameters: unknown parameter(s): gian"),
        ([Parameter("gain", value=3)], "bad parameters: gain: wrong type, expected double"),
    ],
)
def test_bad_startup_values_raise_startup_error(
    probe: Probe, overrides: list[Parameter], message: str
) -> None:
    with pytest.raises(rosnode.StartupError) as err:
        Bound(probe, parameter_overrides=overrides)
    assert str(err.value).startswith(message), str(err.value)
    assert "\n" not in rosnode.one_line(err.value)


def test_startup_values_from_overrides_are_validated_as_a_set(probe: Probe) -> None:
    b = Bound(probe, parameter_overrides=[Parameter("gain", value=4.0)])
    assert b.binding.config == (4.0, 5.0, "a") and not b.applied
    b.node.destroy_node()
