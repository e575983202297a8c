"""The package installs and resolves its share data in all three ways: pip, colcon, source.

Also checks what ``ros2 run arm2dof <exe>`` relies on: the ament index marker and the
executables in ``<prefix>/lib/arm2dof/`` (ros2cli is not on PyPI, so we resolve the
package prefix the way it does, through ament_index_python).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
EXECUTABLES = ("controller_node", "sim_node", "recorder_node", "arm2dof")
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
