"""The declared direction of imports between modules, for every module of both packages.

The layers are the folders (docs/architecture.md draws them), lowest first: the package
roots' plain definitions, ``core/``, ``drive/`` (the pure CiA 402 side), the simulator,
``drive/canopen/`` (python-can, python-canopen) with the emulated drives, ``bag/``, the
figures, ``ros/``, ``nodes/`` and ``apps/``. A module may import its own layer or lower ones,
never higher; the graph has no cycle; no node imports another node; only ``apps/`` (and the
simulator's own modules) import ``arm2dof_sim``; only the ROS-shell layers import ROS, only
the figure layer and above matplotlib, only ``apps/`` YAML (even transitively). An import is
an ``import`` statement anywhere in a module, a string naming a project module (what
``importlib``, ``python -m`` and ``cli.COMMANDS`` load), a console-script target of setup.py
or an import of a launch file. Every module must be placed, and every pattern must place a
module.
"""

from __future__ import annotations

import ast
import fnmatch
import re
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("arm2dof_control", "arm2dof_sim")

#: Layer name -> module patterns (fnmatch; where several match, the longest pattern wins),
#: lowest layer first. ``launch.*`` are the launch files.
LAYERS: dict[str, tuple[str, ...]] = {
    # Plain definitions everything may use: parameter metadata, share-data paths, the
    # progress display, the ROS interface's names and message layouts, the error root.
    "base": (
        "arm2dof_control",
        "arm2dof_sim",
        "arm2dof_control.schema",
        "arm2dof_control.schema.*",
        "arm2dof_control.paths",
        "arm2dof_control.progress",
        "arm2dof_control.ros_interface",
        "arm2dof_control.errors",
    ),
    # The pure numerical core, and the analysis on arrays that needs nothing else.
    "core": (
        "arm2dof_control.core",
        "arm2dof_control.core.*",
        "arm2dof_control.analysis",
        "arm2dof_control.analysis.metrics",
        "arm2dof_control.analysis.stats",
        "arm2dof_control.analysis.live_view",
        "arm2dof_control.analysis.study_verdicts",
    ),
    # The drives without a bus: CiA 402 state machine, objects, PDOs, profile, parameters.
    "drive": ("arm2dof_control.drive", "arm2dof_control.drive.*"),
    # The simulated rig and the offline engine.
    "plant": ("arm2dof_sim.*",),
    # The CAN side (python-can, python-canopen; no ROS): bus, master, the cycle loop, and
    # the emulated drives that stand in for the real ones.
    "canopen": (
        "arm2dof_control.drive.canopen",
        "arm2dof_control.drive.canopen.*",
        "arm2dof_sim.drive_emulator",
        "arm2dof_sim.emulated_drive",
    ),
    # The bag format and what reads or writes bags without ROS.
    "bag": (
        "arm2dof_control.bag",
        "arm2dof_control.bag.*",
        "arm2dof_control.analysis.extract",
        "arm2dof_control.analysis.extract.*",
        "arm2dof_sim.offline.recording",
    ),
    # Figures and the report (matplotlib).
    "report": (
        "arm2dof_control.analysis.plots",
        "arm2dof_control.analysis.report",
        "arm2dof_control.analysis.study_plots",
        "arm2dof_control.analysis.study_report",
    ),
    # The rclpy plumbing the nodes share.
    "ros": ("arm2dof_control.ros", "arm2dof_control.ros.*"),
    # The nodes: thin shells, one per process.
    "nodes": (
        "arm2dof_control.nodes",
        "arm2dof_control.nodes.*",
        "arm2dof_sim.nodes",
        "arm2dof_sim.nodes.*",
    ),
    # Applications: every command, the launch helpers, process management, entry points.
    "app": ("arm2dof_control.apps", "arm2dof_control.apps.*", "launch.*"),
}
ORDER = list(LAYERS)
#: Third-party modules allowed from a layer upwards (even transitively).
ALLOWED_FROM: dict[str, str] = {
    "rclpy": "ros",
    "rosidl_runtime_py": "ros",
    "rcl_interfaces": "ros",
    "sensor_msgs": "ros",
    "std_msgs": "ros",
    "std_srvs": "ros",
    "trajectory_msgs": "ros",
    "diagnostic_msgs": "ros",
    "builtin_interfaces": "ros",
    "lifecycle_msgs": "ros",
    "foxglove": "ros",
    "can": "canopen",
    "canopen": "canopen",
    "matplotlib": "report",
    "yaml": "app",
    "launch": "app",
    "launch_ros": "app",
}
_MODULE_STRING = re.compile(r"(arm2dof_(?:control|sim)(?:\.\w+)+)(?::\w+)?")


def modules() -> dict[str, Path]:
    """Every module of both packages and every launch file: dotted name -> file."""
    out = {}
    for pkg in PACKAGES:
        for path in (ROOT / pkg).rglob("*.py"):
            rel = path.relative_to(ROOT).with_suffix("")
            out[".".join(rel.parts).removesuffix(".__init__")] = path
    for path in (ROOT / "launch").glob("*.launch.py"):
        out["launch." + path.name.removesuffix(".launch.py")] = path
    return out


def imports_of(path: Path, known: set[str], strings: bool = True) -> set[str]:
    """Modules ``path`` imports anywhere in it (functions too) or names in a string constant
    (``importlib``, ``-m``, command tables; unless ``strings`` is false): project modules by
    full name, third-party ones by top-level name."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            cands = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            cands = [f"{node.module}.{a.name}" for a in node.names] + [node.module]
        elif strings and isinstance(node, ast.Constant) and isinstance(node.value, str):
            m = _MODULE_STRING.fullmatch(node.value)
            cands = [m.group(1)] if m else []
        else:
            continue
        for c in cands:
            if c in known:
                names.add(c)
            elif c.split(".")[0] not in PACKAGES:
                names.add(c.split(".")[0])
            elif c.rsplit(".", 1)[0] in known and c.rsplit(".", 1)[0] != c:
                names.add(c.rsplit(".", 1)[0])
    return names


def _matches(module: str) -> list[tuple[int, str, str]]:
    return sorted(
        (len(p), p, name)
        for name, pats in LAYERS.items()
        for p in pats
        if fnmatch.fnmatchcase(module, p)
    )


def layer_of(module: str) -> str | None:
    """The layer a module is declared in: its longest matching pattern's (None: not
    placed, or two patterns of the same length place it in different layers)."""
    hits = _matches(module)
    if not hits:
        return None
    best = [h for h in hits if h[0] == hits[-1][0]]
    return best[0][2] if len({h[2] for h in best}) == 1 else None


def _is_node(module: str) -> bool:
    return layer_of(module) == "nodes" and module.endswith("_node")


def violations(
    graph: Mapping[str, set[str]], statements: Mapping[str, set[str]] | None = None
) -> list[str]:
    """Every breach of the declared direction in ``graph`` (module -> imported modules), and
    every import cycle of ``statements`` (the import statements alone; default ``graph``):
    a module may start another by name in a process, which is no import cycle."""
    bad: list[str] = []
    rank = {n: i for i, n in enumerate(ORDER)}
    for mod in sorted(graph):
        lay = layer_of(mod)
        if lay is None:
            bad.append(f"{mod}: not placed in exactly one layer of test_layering.LAYERS")
            continue
        for dep in sorted(graph[mod]):
            if dep in graph:
                dl = layer_of(dep)
                if dl is not None and rank[dl] > rank[lay]:
                    bad.append(f"{mod} ({lay}) imports {dep} ({dl}): against the direction")
                if _is_node(mod) and _is_node(dep):
                    bad.append(f"{mod} imports another node, {dep}")
                if (
                    mod.startswith("arm2dof_control.")
                    and dep.split(".")[0] == "arm2dof_sim"
                    and lay != "app"
                ):
                    bad.append(f"{mod} ({lay}) imports the simulator, {dep}: only apps/ may")
    # Third-party modules, transitively: a low module must not pull in ROS or matplotlib.
    for mod in sorted(graph):
        lay = layer_of(mod)
        if lay is None:
            continue
        seen, stack = set(), [mod]
        while stack:
            cur = stack.pop()
            if cur in seen:
                continue
            seen.add(cur)
            for dep in graph.get(cur, ()):
                if dep in graph:
                    stack.append(dep)
                elif dep in ALLOWED_FROM and rank[lay] < rank[ALLOWED_FROM[dep]]:
                    bad.append(f"{mod} ({lay}) reaches {dep} through {cur}")
    bad += [f"import cycle: {' -> '.join(c)}" for c in cycles(statements or graph)]
    return bad


def cycles(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component with more than one module (or a self loop)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1 or v in graph.get(v, ()):
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def project_graph(strings: bool = True) -> dict[str, set[str]]:
    """The import graph of the two packages and the launch files (every import statement,
    functions included; with ``strings``, also every module named in a string)."""
    mods = modules()
    known = set(mods)
    return {m: imports_of(p, known, strings) - {m} for m, p in mods.items()}


def test_every_module_follows_the_declared_direction() -> None:
    graph = project_graph()
    assert "arm2dof_control.core.model" in graph and "arm2dof_sim.nodes.sim_node" in graph
    bad = violations(graph, project_graph(strings=False))
    assert not bad, "\n".join(bad)


@pytest.mark.parametrize(
    ("module", "dep", "fragment"),
    [
        ("arm2dof_control.core.laws", "arm2dof_sim.plant", "against the direction"),
        ("arm2dof_control.core.model", "rclpy", "reaches rclpy"),
        ("arm2dof_sim.offline.engine", "matplotlib", "reaches matplotlib"),
        ("arm2dof_sim.nodes.sim_node", "arm2dof_control.nodes.controller_node", "another node"),
        ("arm2dof_control.schema", "arm2dof_control.core.laws", "against the direction"),
        ("arm2dof_control.bag.cdr", "arm2dof_control.analysis.plots", "against the direction"),
        ("arm2dof_control.analysis.live_view", "foxglove", "reaches foxglove"),
    ],
)
def test_a_planted_violation_is_found(module: str, dep: str, fragment: str) -> None:
    graph = project_graph()
    graph[module] = {*graph[module], dep}
    assert any(fragment in v and module in v for v in violations(graph))


def test_a_planted_cycle_and_an_unplaced_module_are_found() -> None:
    graph = project_graph()
    graph["arm2dof_control.core.reference"] = {
        *graph["arm2dof_control.core.reference"],
        "arm2dof_control.core.controller",
    }
    assert any("import cycle" in v for v in violations(graph))
    graph = project_graph()
    graph["arm2dof_control.mystery"] = set()
    assert any("arm2dof_control.mystery: not placed" in v for v in violations(graph))


def test_importing_the_core_loads_no_ros_yaml_or_matplotlib() -> None:
    forbidden = ("rclpy", "yaml", "matplotlib", "rosidl_runtime_py", "sensor_msgs", "std_msgs")
    code = (
        "import sys\n"
        "import arm2dof_control.core.model, arm2dof_control.core.laws\n"
        "import arm2dof_control.core.reference, arm2dof_control.ros_interface\n"
        "import arm2dof_control.schema, arm2dof_control.core.controller\n"
        "import arm2dof_control.core.transmission, arm2dof_control.core.controller_params\n"
        "import arm2dof_sim.offline.engine, arm2dof_sim.sim_params, arm2dof_control.bag\n"
        f"bad = [m for m in sys.modules if m.split('.')[0] in {forbidden!r}]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_every_pattern_places_a_module() -> None:
    mods = set(modules())
    phantom = [p for pats in LAYERS.values() for p in pats if not fnmatch.filter(mods, p)]
    assert not phantom, f"patterns that place no module: {phantom}"


@pytest.mark.parametrize(
    ("module", "dep"),
    [
        ("arm2dof_control.drive.canopen.loop", "arm2dof_sim.simulator"),
        ("arm2dof_control.nodes.drive_node", "arm2dof_sim.drive_emulator"),
        ("arm2dof_control.core.controller", "arm2dof_sim.plant"),
    ],
)
def test_a_control_module_outside_apps_importing_the_simulator_is_found(
    module: str, dep: str
) -> None:
    graph = project_graph()
    graph[module] = {*graph[module], dep}
    assert any(f"{module} " in v and "imports the simulator" in v for v in violations(graph))


def test_module_strings_are_imports() -> None:
    # cli.COMMANDS and rosenv load modules by name; python -m takes a name too.
    graph = project_graph()
    assert "arm2dof_control.apps.demo" in graph["arm2dof_control.apps.cli"]
    assert "arm2dof_control.nodes.drive_node" in graph["arm2dof_control.apps.rosenv"]
    assert "arm2dof_sim.nodes.sim_node" in graph["arm2dof_control.apps.demo"]
    code = 'X = "arm2dof_control.nodes.drive_node"\nY = "arm2dof_control.apps.cli:main"\n'
    path = ROOT / "build" / "layering_probe.py"
    path.parent.mkdir(exist_ok=True)
    try:
        path.write_text(code)
        assert imports_of(path, set(graph)) == {
            "arm2dof_control.nodes.drive_node",
            "arm2dof_control.apps.cli",
        }
    finally:
        path.unlink()


def _console_scripts() -> dict[str, str]:
    """setup.py's console scripts: name -> ``module:function``."""
    tree = ast.parse((ROOT / "setup.py").read_text())
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Constant) and isinstance(node.value, str):
            m = re.fullmatch(r"(\w+) = ([\w.]+:\w+)", node.value)
            if m:
                out[m.group(1)] = m.group(2)
    return out


def test_console_scripts_start_in_apps_and_name_a_function() -> None:
    scripts = _console_scripts()
    assert {"arm2dof", "controller_node", "sim_node", "drive_node"} <= set(scripts)
    mods = modules()
    for name, target in scripts.items():
        module, func = target.split(":")
        assert layer_of(module) == "app", f"{name} -> {target}: not in apps/"
        defs = {
            n.name
            for n in ast.parse(mods[module].read_text()).body
            if isinstance(n, ast.FunctionDef)
        }
        assert func in defs, f"{name} -> {target}: no such function"


def test_launch_files_start_their_processes_through_the_bringup_cases() -> None:
    # The processes of every case are declared once (launch_common.bringup_processes; their
    # executables are checked against the console scripts in test/launch); a launch file
    # builds them or includes the one that does, and names no executable of its own.
    scripts = set(_console_scripts())
    files = sorted((ROOT / "launch").glob("*.launch.py"))
    assert files
    for path in files:
        text = path.read_text()
        used = set(re.findall(r'executable="(\w+)"', text))
        assert used <= scripts, f"{path.name}: {sorted(used - scripts)} are no console scripts"
        assert not used, f"{path.name}: starts {sorted(used)} outside the bringup cases"
        assert (
            "launch_common import bringup_" in text or 'with_name("bringup.launch.py")' in text
        ), f"{path.name}: neither builds the bringup cases nor includes bringup.launch.py"


def test_the_drive_path_imports_without_the_simulator_installed() -> None:
    # The real arm's process: drive_node with its bus, master and cycle loop; arm2dof_sim
    # made unimportable as if it were not installed.
    code = (
        "import sys, importlib.abc\n"
        "class Block(importlib.abc.MetaPathFinder):\n"
        "    def find_spec(self, name, path=None, target=None):\n"
        "        if name.split('.')[0] == 'arm2dof_sim':\n"
        "            raise ModuleNotFoundError(f'blocked: {name}')\n"
        "        return None\n"
        "sys.meta_path.insert(0, Block())\n"
        "import arm2dof_control.nodes.drive_node\n"
        "import arm2dof_control.drive.canopen.loop, arm2dof_control.drive.canopen.master\n"
        "import arm2dof_control.drive.canopen.bus, arm2dof_control.drive.canopen.node_config\n"
        "import arm2dof_control.apps.lifecycle, arm2dof_control.apps.param\n"
        "assert not [m for m in sys.modules if m.startswith('arm2dof_sim')]\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
    # ... and the blocker does block: the simulator's node does not import under it.
    bad = code.replace(
        "import arm2dof_control.nodes.drive_node\n", "import arm2dof_sim.nodes.sim_node\n"
    )
    res = subprocess.run(
        [sys.executable, "-c", bad], check=False, capture_output=True, text=True, cwd=ROOT
    )
    assert res.returncode != 0 and "blocked: arm2dof_sim" in res.stderr


def _private(name: str) -> bool:
    return name.startswith("_") and not (name.startswith("__") and name.endswith("__"))


def private_uses(path: Path, module: str, known: set[str]) -> list[str]:
    """Where ``path`` (module ``module``) uses another project module's private name: ``from
    m import _x``, an import of a private module ``m._x``, or ``alias._x`` where ``alias``
    names a project module (``import m as alias``, ``from pkg import mod [as alias]``)."""
    tree = ast.parse(path.read_text())
    out: list[str] = []
    alias: dict[str, str] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            if node.module.split(".")[0] not in PACKAGES:
                continue
            for a in node.names:
                full = f"{node.module}.{a.name}"
                if full in known:
                    alias[a.asname or a.name] = full
                if _private(a.name) and module not in (node.module, full):
                    out.append(f"{path.name}:{node.lineno}: from {node.module} import {a.name}")
        elif isinstance(node, ast.Import):
            for a in node.names:
                if any(_private(part) for part in a.name.split(".")) and a.name != module:
                    out.append(f"{path.name}:{node.lineno}: import {a.name}")
                if a.name in known and a.asname:
                    alias[a.asname] = a.name
    for node in ast.walk(tree):
        if (
            isinstance(node, ast.Attribute)
            and isinstance(node.value, ast.Name)
            and node.value.id in alias
            and alias[node.value.id] != module
            and _private(node.attr)
        ):
            out.append(f"{path.name}:{node.lineno}: {node.value.id}.{node.attr}")
    return out


def test_no_module_uses_another_modules_private_names() -> None:
    mods = modules()
    known = set(mods)
    bad = [v for m, p in sorted(mods.items()) for v in private_uses(p, m, known)]
    assert not bad, "\n".join(bad)


def test_a_planted_private_use_is_found(tmp_path: Path) -> None:
    path = tmp_path / "probe.py"
    known = set(modules())
    path.write_text(
        "from arm2dof_control.core.reference import _hidden, sine_scalar\n"
        "from arm2dof_control.core import laws as L\n"
        "import arm2dof_control.core.model as model\n"
        "x = L._secret + model._other + model.__name__ + L.law_names\n"
    )
    found = private_uses(path, "arm2dof_control.probe", known)
    assert [v.split(": ", 1)[1] for v in found] == [
        "from arm2dof_control.core.reference import _hidden",
        "L._secret",
        "model._other",
    ]
    # A module's own private names are its own business.
    assert private_uses(path, "arm2dof_control.core.reference", known) == [
        f"{path.name}:4: L._secret",
        f"{path.name}:4: model._other",
    ]
