"""``arm2dof``: the usage lists every command, dispatch passes the arguments on."""

from __future__ import annotations

import pytest

from arm2dof_control.cli import COMMANDS, main


def test_usage_lists_every_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main([]) == 0
    out = capsys.readouterr().out
    assert all(f"  {name} " in out for name in COMMANDS)


def test_unknown_command_is_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulat"]) == 2
    assert "unknown command 'simulat'" in capsys.readouterr().err


def test_simulate_gets_its_arguments(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", "--duration", "0.05", "--laws", "nismc", "--reading", "b"]) == 0
    rows = [ln[:12].strip() for ln in capsys.readouterr().out.splitlines()[4:]]
    assert rows == ["nismc (b)", "nismc (b)"]  # joints 1 and 2


def test_demo_help_names_the_reading_option(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["demo", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: arm2dof demo") and "--reading {a,b}" in out
    assert "--variant" not in out


def test_the_study_commands_are_listed_with_their_help(capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("sweep", "study", "stability"):
        assert name in COMMANDS
        with pytest.raises(SystemExit) as exc:
            main([name, "--help"])
        assert exc.value.code == 0
        assert capsys.readouterr().out.startswith(f"usage: arm2dof {name}")
