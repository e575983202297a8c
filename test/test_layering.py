"""The numerical core imports neither rclpy, nor yaml, nor matplotlib (even transitively)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("arm2dof_control", "arm2dof_sim")
#: The thin shells allowed to import ROS, YAML or matplotlib.
ADAPTERS = {
    "arm2dof_control.controller_node",
    "arm2dof_control.recorder_node",
    "arm2dof_control.cli",
    "arm2dof_control.demo",
    "arm2dof_control.param_cli",
    "arm2dof_control.rosenv",
    "arm2dof_control.analysis.plots",
    "arm2dof_control.analysis.report",
    "arm2dof_control.analysis.cli",
    "arm2dof_sim.sim_node",
}
FORBIDDEN = ("rclpy", "yaml", "matplotlib", "rosidl_runtime_py", "sensor_msgs", "std_msgs")


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            name = ".".join(rel.parts)
            out[name.removesuffix(".__init__")] = path
    return out


def imports_of(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{a.name}" for a in node.names)
    return names


def test_pure_modules_do_not_reach_ros_yaml_or_matplotlib() -> None:
    mods = modules()
    assert "arm2dof_control.model" in mods and "arm2dof_control.laws" in mods
    graph = {m: imports_of(p) for m, p in mods.items()}
    bad = []
    for start in sorted(set(mods) - ADAPTERS):
        seen, stack = set(), [start]
        while stack:
            cur = stack.pop()
            if cur in seen:
                continue
            seen.add(cur)
            for dep in graph.get(cur, ()):
                if dep.split(".")[0] in FORBIDDEN:
                    bad.append(f"{start} -> {cur} imports {dep}")
                if dep in graph and dep not in ADAPTERS:
                    stack.append(dep)
                elif dep in ADAPTERS:
                    bad.append(f"{start} imports adapter {dep}")
    assert not bad, "\n".join(bad)


def test_importing_the_core_loads_no_forbidden_module() -> None:
    code = (
        "import sys\n"
        "import arm2dof_control.model, arm2dof_control.laws, arm2dof_control.reference\n"
        "import arm2dof_control.controller, arm2dof_control.actuation\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {FORBIDDEN!r}]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
