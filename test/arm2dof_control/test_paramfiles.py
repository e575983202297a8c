"""The generated parameter files and doc tables: up to date and complete."""

from __future__ import annotations

from pathlib import Path

import yaml

from arm2dof_control import paramfiles
from arm2dof_control.drive.params import drive_params
from arm2dof_control.params import controller_params
from arm2dof_control.record_config import recorder_params
from arm2dof_sim.params import sim_params

REPO = Path(__file__).resolve().parents[2]


def test_generated_files_are_up_to_date() -> None:
    # Fails after a parameter change until `python -m arm2dof_control.paramfiles --write`.
    assert paramfiles.main(["--root", str(REPO)]) == 0


def test_doc_tables_list_every_parameter_of_every_node() -> None:
    text = (REPO / "docs" / "ros_interface.md").read_text()
    for s in (*controller_params(), *sim_params(), *recorder_params(), *drive_params()):
        assert f"| `{s.name}` |" in text, s.name
        assert s.description, s.name


def test_config_files_are_valid_ros_parameter_files() -> None:
    for name, text in paramfiles.config_files().items():
        data = yaml.safe_load(text)
        assert all("ros__parameters" in body for body in data.values()), name


def test_a_missing_generated_block_is_a_clear_error(tmp_path: Path) -> None:
    import pytest

    from arm2dof_control.schema import ParamError

    with pytest.raises(ParamError, match="document has no block"):
        paramfiles.render_doc("no blocks here")
