"""docs/extending.md's promise: a law registered in one place appears everywhere.

A toy fourth law (``U = q_d'' + M^-1(N + G) + k e'`` with a switching term) is registered
with :func:`arm2dof_control.core.laws.register_law` only; the test then finds it in the
controller's parameters, the presets and parameter files, the CLI (an offline demo runs
it end to end) and the launch file's choices.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from arm2dof_control import schema
from arm2dof_control.apps import launch_common
from arm2dof_control.core import laws
from arm2dof_control.core.controller_params import (
    controller_config,
    controller_params,
    preset_values,
)
from arm2dof_control.core.laws import LawInfo, Pair, SlidingModeLaw

REPO = Path(__file__).resolve().parents[3]


@dataclass(frozen=True)
class ToyGains:
    """The toy law's gains."""

    k: Pair = schema.positive((20.0, 20.0), "toy gain k on e'", "1/s", high=1e4)
    gamma: Pair = schema.nonnegative((5.0, 5.0), "toy switching gain", "rad/s^2", high=1e5)

    def __post_init__(self) -> None:
        schema.check(self, laws.LawError)


class Toy(SlidingModeLaw):
    """``U = q_d'' + M^-1(N + G) + k e' + gamma sw(e)``."""

    name = "toy"

    def _bind(self, gains: schema.Table) -> None:
        self._g: ToyGains = gains["toy"]

    def _continuous(
        self, e1: float, e2: float, ed1: float, ed2: float, dt: float
    ) -> tuple[float, float, float, float]:
        k = self._g.k
        return k[0] * ed1, k[1] * ed2, ed1 + e1, ed2 + e2

    def _gamma(self) -> Pair:
        return self._g.gamma


@pytest.fixture
def toy_law(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The toy law registered (and unregistered afterwards)."""
    monkeypatch.setattr(laws, "LAW_REGISTRY", dict(laws.LAW_REGISTRY))
    laws.register_law(LawInfo("toy", Toy, ToyGains, ("toy",), "toy law"))
    yield


@pytest.mark.usefixtures("toy_law")
def test_the_toy_law_is_in_the_parameters_and_presets() -> None:
    specs = {s.name: s for s in controller_params()}
    assert "toy" in specs["controller"].choices
    assert specs["toy.k"].default == [20.0, 20.0] and specs["toy.k"].range_text() == "(0, 10000]"
    cfg = controller_config({"controller": "toy", "toy.k": [30.0, 40.0]})
    assert cfg.core.law.law == "toy" and cfg.core.law.gains["toy"].k == (30.0, 40.0)
    assert laws.law_id("toy") == 4
    assert "toy" in laws.presets()
    assert preset_values("toy")["controller"] == "toy"
    from arm2dof_control.apps.paramfiles import config_files

    assert 'controller: "toy"' in config_files()["toy.yaml"]


@pytest.mark.usefixtures("toy_law")
def test_the_toy_law_runs_in_the_cli_offline_demo(tmp_path: Path) -> None:
    from arm2dof_control.apps.demo import demo_main

    rc = demo_main(
        ["--mode", "offline", "--laws", "toy,smc", "--duration", "0.3", "--out", str(tmp_path)]
    )
    assert rc == 0
    latest = tmp_path / "latest"
    metrics = (latest / "report" / "metrics.csv").read_text()
    assert "toy" in metrics and "smc" in metrics


def _fake_launch_modules() -> dict[str, types.ModuleType]:
    """Just enough of launch / launch_ros to build the launch description without ROS."""

    class Recorder:
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            self.args, self.kwargs = args, kwargs

    mods: dict[str, types.ModuleType] = {}
    for name in (
        "launch",
        "launch.actions",
        "launch.event_handlers",
        "launch.events",
        "launch.substitutions",
        "launch_ros",
        "launch_ros.actions",
    ):
        mods[name] = types.ModuleType(name)
    for mod, names in {
        "launch": ("LaunchContext", "LaunchDescription"),
        "launch.actions": (
            "DeclareLaunchArgument",
            "EmitEvent",
            "OpaqueFunction",
            "RegisterEventHandler",
        ),
        "launch.event_handlers": ("OnProcessExit",),
        "launch.events": ("Shutdown",),
        "launch.substitutions": ("LaunchConfiguration",),
        "launch_ros.actions": ("Node",),
    }.items():
        for n in names:
            setattr(mods[mod], n, type(n, (Recorder,), {}))
    return mods


@pytest.mark.usefixtures("toy_law")
def test_the_toy_law_is_a_launch_choice(monkeypatch: pytest.MonkeyPatch) -> None:
    for name, mod in _fake_launch_modules().items():
        monkeypatch.setitem(sys.modules, name, mod)
    path = REPO / "launch" / "bringup.launch.py"
    spec = importlib.util.spec_from_file_location("bringup_launch", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    desc = module.generate_launch_description()
    args = {
        a.args[0]: a.kwargs for a in desc.args[0] if type(a).__name__ == "DeclareLaunchArgument"
    }
    assert "toy" in args["law"]["choices"]
    assert launch_common.preset_name("toy", "b") == "toy"
    assert launch_common.preset_name("nismc", "b") == "nismc_b"
