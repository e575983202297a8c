"""The package installs and resolves its share data in all three ways: pip, colcon, source.

Also checks what ``ros2 run arm2dof <exe>`` relies on: the ament index marker and the
executables in ``<prefix>/lib/arm2dof/`` (ros2cli is not on PyPI, so we resolve the
package prefix the way it does, through ament_index_python).
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

from arm2dof_control.apps import rosenv

ROOT = Path(__file__).resolve().parent.parent
EXECUTABLES = (
    "controller_node",
    "sim_node",
    "recorder_node",
    "live_node",
    "drive_node",
    "drive_emulator",
    "arm2dof",
)
PY = "from arm2dof_control.paths import config_dir; print(config_dir())"


def clean_env(**extra: str) -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in ("AMENT_PREFIX_PATH", "ARM2DOF_SHARE", "PYTHONPATH")
    }
    env.update(extra)
    return env


def test_package_xml_is_format_3_ament_python_named_arm2dof() -> None:
    root = ET.parse(ROOT / "package.xml").getroot()
    assert root.get("format") == "3"
    assert root.findtext("name") == "arm2dof"
    assert root.findtext("export/build_type") == "ament_python"
    deps = {e.text for e in root.findall("exec_depend")}
    assert {"rclpy", "sensor_msgs", "std_msgs", "diagnostic_msgs", "python3-numpy"} <= deps
    assert (ROOT / "resource" / "arm2dof").is_file()
    assert "install_scripts=$base/lib/arm2dof" in (ROOT / "setup.cfg").read_text()


def test_source_tree_resolves_its_own_config(tmp_path: Path) -> None:
    # A bare interpreter with only the source tree on sys.path and no share anywhere.
    out = subprocess.run(
        [sys.executable, "-S", "-c", f"import sys; sys.path.insert(0, {str(ROOT)!r}); {PY}"],
        env=clean_env(),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    )
    found = Path(out.stdout.strip())
    assert found in (ROOT / "config", Path(sys.prefix) / "share" / "arm2dof" / "config")


def test_pip_install_puts_config_and_scripts_in_the_venv(tmp_path: Path) -> None:
    # `make` installs the package with `pip install .` (data_files -> <venv>/share/arm2dof).
    out = subprocess.run(
        [
            sys.executable,
            "-c",
            f"import arm2dof_control, sys; print(arm2dof_control.__file__); {PY}",
        ],
        env=clean_env(),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    )
    module_file, cfg = out.stdout.split()
    if not module_file.startswith(sys.prefix):
        pytest.skip("arm2dof is not pip-installed in this interpreter (run via make test)")
    assert Path(cfg) == Path(sys.prefix) / "share" / "arm2dof" / "config"
    assert sorted(p.name for p in Path(cfg).glob("*.yaml"))
    assert (Path(cfg).parent / "urdf" / "arm2dof.urdf").is_file()
    for exe in EXECUTABLES:
        assert (Path(sys.prefix) / "bin" / exe).is_file(), exe
    help_out = subprocess.run(
        [str(Path(sys.prefix) / "bin" / "arm2dof"), "--help"],
        env=clean_env(),
        capture_output=True,
        text=True,
        check=True,
    )
    assert "demo" in help_out.stdout and "analyze" in help_out.stdout
    # Every console script resolves to a callable (the ROS ones through rosenv's check).
    from importlib.metadata import distribution

    scripts = {
        ep.name: ep for ep in distribution("arm2dof").entry_points if ep.group == "console_scripts"
    }
    assert set(scripts) == set(EXECUTABLES)
    assert all(callable(ep.load()) for ep in scripts.values())
    assert {ep.value.split(":")[0] for n, ep in scripts.items() if n != "arm2dof"} == {
        "arm2dof_control.apps.rosenv"
    }


def setup_list(name: str) -> list[str]:
    """The literal list assigned to ``name`` in setup.py (the one dependency list)."""
    for node in ast.parse((ROOT / "setup.py").read_text()).body:
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == name for t in node.targets
        ):
            return list(ast.literal_eval(node.value))
    raise AssertionError(f"setup.py assigns no {name}")


def third_party_imports_by_file() -> dict[str, set[str]]:
    """Per source file (relative path): the top-level modules it imports that are neither
    stdlib, ours, nor ROS."""
    ros = {m.split(".")[0] for m in rosenv.ROS_MODULES}
    own = {"arm2dof_control", "arm2dof_sim"}
    out: dict[str, set[str]] = {}
    for pkg in own:
        for path in (ROOT / pkg).rglob("*.py"):
            found: set[str] = set()
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found.update(a.name.split(".")[0] for a in node.names)
                elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                    found.add(node.module.split(".")[0])
            rel = str(path.relative_to(ROOT))
            out[rel] = found - set(sys.stdlib_module_names) - own - ros - {"__future__"}
    return out


def third_party_imports() -> set[str]:
    """Top-level modules the package imports that are neither stdlib, ours, nor ROS."""
    return set().union(*third_party_imports_by_file().values())


def test_install_requires_covers_every_import_and_keeps_ros_in_the_extra() -> None:
    # pip, make and colcon all read setup.py; no requirements file may drift from it.
    assert not list(ROOT.glob("requirements*.txt"))
    runtime = {r.lower() for r in setup_list("RUNTIME")}
    optional = {r.lower() for r in setup_list("LIVE")}
    hardware = {r.lower() for r in setup_list("HARDWARE")}
    # The study extra's imports (sweeps, the study) count as declared too.
    study = {r.split("[")[0].lower() for r in setup_list("STUDY")}
    ros = setup_list("ROS")
    assert not [r for r in runtime if r.startswith(("ros-", "rclpy"))]
    assert {r.split("[")[0] for r in ros} == {"ros-jazzy-rclpy", "ros-jazzy-common-interfaces"}
    dists = packages_distributions()
    # ROS packages of package.xml's exec_depends (rosdistro "-": a ROS install provides
    # them) import under their own name: launch, launch_ros (arm2dof_control.apps.launch_common).
    names = rosdistro_names()
    from_ros = {n for n in package_xml_depends()["exec_depend"] if names[n] == "-"}
    missing = {
        mod: dists.get(mod)
        for mod in third_party_imports() - from_ros
        if not (runtime | optional | hardware | study) & {d.lower() for d in dists.get(mod, [])}
    }
    assert not missing, f"imported but not in setup.py RUNTIME (module: distributions): {missing}"
    # The live extra is imported only by the live view's node (rosenv checks it first).
    importers = {
        f
        for f, mods in third_party_imports_by_file().items()
        for mod in mods
        if optional & {d.lower() for d in dists.get(mod, [])}
    }
    assert importers == {"arm2dof_control/nodes/live_node.py"}, importers
    # The CANopen packages are the hardware extra's: only the drive modules import them.
    assert {
        m for m in third_party_imports() if {d.lower() for d in dists.get(m, [])} & hardware
    } == {
        "can",
        "canopen",
    }
    imported = {d.lower() for mod in third_party_imports() for d in dists.get(mod, [])}
    assert runtime <= imported, f"in RUNTIME but never imported: {runtime - imported}"
    assert study <= imported, f"in STUDY but never imported: {study - imported}"


ROSDISTRO_KEYS = ROOT / "test" / "rosdistro_keys.txt"


def rosdistro_names() -> dict[str, str]:
    """test/rosdistro_keys.txt: name -> the PyPI distribution it provides (``-``: ROS)."""
    out = {}
    for line in ROSDISTRO_KEYS.read_text().splitlines():
        if line.strip() and not line.startswith("#"):
            name, _, pypi = line.split()
            out[name] = pypi
    return out


def package_xml_depends() -> dict[str, list[str]]:
    """Every ``*depend`` element of package.xml: tag -> names, in order."""
    out: dict[str, list[str]] = {}
    for e in ET.parse(ROOT / "package.xml").getroot():
        if isinstance(e.tag, str) and e.tag.endswith("depend"):
            out.setdefault(e.tag, []).append((e.text or "").strip())
    return out


def test_every_package_xml_name_exists_in_rosdistro() -> None:
    # The list was checked against ros/rosdistro's rosdep/python.yaml and
    # jazzy/distribution.yaml at the commit its header names; nothing else may be used.
    header = ROSDISTRO_KEYS.read_text()
    assert re.search(r"at commit\n# [0-9a-f]{40} \(\d{4}-\d\d-\d\d\)", header)
    deps = package_xml_depends()
    names = [n for tag in deps.values() for n in tag]
    assert len(names) == len(set(names)), names
    assert not sorted(set(names) - set(rosdistro_names())), "not checked against rosdistro"
    for absent in ("python3-zstandard", "python3-lz4", "python3-mcap-pip"):
        assert absent in header and absent not in names


def test_package_xml_runs_what_setup_py_runs_and_the_readme_pips_the_rest() -> None:
    runtime = {r.lower() for r in setup_list("RUNTIME")}
    live = {r.lower() for r in setup_list("LIVE")}
    known = {k: v.lower() for k, v in rosdistro_names().items()}
    deps = package_xml_depends()
    assert set(deps) == {"exec_depend", "test_depend"}
    for tag, names in deps.items():
        for name in names:
            runs = known[name] == "-" or known[name] in runtime
            assert tag == ("exec_depend" if runs else "test_depend"), (tag, name)
    provided = {known[n] for n in deps["exec_depend"]}
    readme = (ROOT / "README.md").read_text()
    m = re.search(
        r"pip install --break-system-packages -c src/arm2dof/constraints\.txt "
        r"([\w\- ]+?)\s+#",
        readme,
    )
    assert m is not None, "README: the pip command for what rosdep cannot install"
    pip_only = set(m.group(1).split())
    assert pip_only == (runtime - provided) | live, pip_only
    pins = (ROOT / "constraints.txt").read_text()
    assert all(re.search(rf"^{re.escape(d)}==", pins, re.M | re.I) for d in pip_only)


#: The drive path: what ``drive_node`` and ``drive_emulator`` run of ours.
DRIVE_PATH = (
    "arm2dof_control/drive",
    "arm2dof_control/nodes/drive_node.py",
    "arm2dof_sim/drive_emulator.py",
    "arm2dof_sim/emulated_drive.py",
)


def drive_path_imports() -> set[str]:
    """Top-level modules the drive path's files import that are neither stdlib nor ours
    (ROS ones included)."""
    files = [
        f
        for d in DRIVE_PATH
        for f in ((ROOT / d).rglob("*.py") if (ROOT / d).is_dir() else [ROOT / d])
    ]
    found: set[str] = set()
    for path in files:
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                found.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                found.add(node.module.split(".")[0])
    own = {"arm2dof_control", "arm2dof_sim", "__future__"}
    return found - set(sys.stdlib_module_names) - own


def ros_install_lines() -> list[str]:
    """The command lines of the README's "On a ROS 2 Jazzy install" recipe."""
    readme = (ROOT / "README.md").read_text()
    section = readme.split("### On a ROS 2 Jazzy install", 1)[1].split("\n## ", 1)[0]
    block = re.search(r"```sh\n(.*?)```", section, re.S)
    assert block is not None, "README: the ROS-install commands"
    return [ln.split(" #", 1)[0].strip() for ln in block.group(1).splitlines() if ln.strip()]


def test_the_readmes_ros_install_commands_name_every_import_of_the_drive_path() -> None:
    """Each third-party module the drive path imports comes, on a ROS install, from
    package.xml through rosdep (a ROS package or a key), from a rosdep key the recipe's apt
    line names, or from its pip lines; never from a pip line with the ``[ros]`` extra."""
    lines = ros_install_lines()
    assert any(ln.startswith("rosdep install --from-paths src") for ln in lines)
    assert not [ln for ln in lines if "[ros" in ln or "'." in ln], "no pip install of '.[...]'"
    apt = {w for ln in lines if ln.startswith("sudo apt install") for w in ln.split()[3:]}
    pip = {
        w.lower()
        for ln in lines
        if "pip install" in ln
        for w in ln.split()[ln.split().index("install") + 1 :]
        if not w.startswith("-") and "constraints.txt" not in w
    }
    keys = rosdistro_names()
    exec_deps = package_xml_depends()["exec_depend"]
    by_rosdep = {keys[n].lower() for n in [*exec_deps, *apt] if n in keys}
    ros = {n for n in exec_deps if keys[n] == "-"}
    dists = packages_distributions()
    imports = drive_path_imports()
    assert {"can", "canopen", "numpy", "rclpy"} <= imports, imports
    missing = {}
    for mod in sorted(imports):
        if mod in ros:
            continue
        named = {d.lower() for d in dists.get(mod, [])} & (by_rosdep | pip)
        if not named:
            missing[mod] = dists.get(mod)
    assert not missing, (
        f"the ROS-install recipe installs none of (module: distributions) {missing}"
    )


@pytest.mark.slow
def test_colcon_build_installs_where_ros2_run_looks(tmp_path: Path) -> None:
    colcon = Path(sys.prefix) / "bin" / "colcon"
    if not colcon.exists():
        pytest.skip("colcon is not installed in this environment")
    src = tmp_path / "src" / "arm2dof"
    files = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for rel in files:
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    env = clean_env(AMENT_PREFIX_PATH=sys.prefix)
    subprocess.run(
        [str(colcon), "build", "--base-paths", "src"],
        cwd=tmp_path,
        env=env,
        check=True,
        capture_output=True,
        timeout=300,
    )
    prefix = tmp_path / "install" / "arm2dof"
    assert (prefix / "share" / "ament_index" / "resource_index" / "packages" / "arm2dof").is_file()
    assert (prefix / "share" / "arm2dof" / "package.xml").is_file()
    assert (prefix / "share" / "arm2dof" / "config" / "foxglove" / "arm2dof.json").is_file()
    assert (prefix / "share" / "arm2dof" / "config" / "plotjuggler" / "arm2dof.xml").is_file()
    for launch_file in ("bringup", "sim", "hardware"):  # the wrappers include bringup beside them
        assert (prefix / "share" / "arm2dof" / "launch" / f"{launch_file}.launch.py").is_file()
    assert (prefix / "share" / "arm2dof" / "urdf" / "arm2dof.urdf").is_file()
    assert (prefix / "share" / "arm2dof" / "config" / "ros2_controllers.yaml").is_file()
    for preset in sorted((ROOT / "config" / "tuned").glob("*/*.yaml")):
        assert (prefix / "share" / "arm2dof" / preset.relative_to(ROOT)).is_file(), preset
    # What `ros2 run arm2dof X` does: prefix from the ament index, then lib/<pkg>/X.
    run_env = clean_env(AMENT_PREFIX_PATH=f"{prefix}{os.pathsep}{sys.prefix}")
    found = subprocess.run(
        [
            sys.executable,
            "-c",
            "from ament_index_python.packages import get_package_prefix;"
            "print(get_package_prefix('arm2dof'))",
        ],
        env=run_env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    assert Path(found) == prefix
    for exe in EXECUTABLES:
        path = prefix / "lib" / "arm2dof" / exe
        assert path.is_file() and os.access(path, os.X_OK), exe
    site = next((prefix / "lib").glob("python3*/site-packages"))
    run_env["PYTHONPATH"] = str(site)
    out = subprocess.run(
        [str(prefix / "lib" / "arm2dof" / "arm2dof"), "presets"],
        env=run_env,
        cwd=tmp_path,
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert str(prefix / "share" / "arm2dof" / "config") in out
