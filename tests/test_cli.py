import subprocess
import sys

import pytest

from pft.cli import main


def test_help_lists_available_commands(capsys):
    assert main([]) == 2
    out = capsys.readouterr().out
    assert "usage: pft" in out


def test_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "pft", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert "COMMAND" in proc.stdout


def test_every_command_naming_a_robot_takes_a_name_or_a_file(capsys):
    for command in ("executor", "sim", "recovery", "demo", "show-robot", "learner", "router"):
        try:
            main([command, "--help"])
        except SystemExit as exc:
            assert exc.code == 0
        text = " ".join(capsys.readouterr().out.split())
        assert "--robot NAME_OR_FILE" in text, command
        assert "FILE.toml" in text, command
    main([])
    assert "robots" in capsys.readouterr().out


@pytest.mark.parametrize("what", ["tube", "environment", "pause", "resume"])
def test_send_subcommand_help_prints(what, capsys):
    from pft.cli import main

    with pytest.raises(SystemExit) as info:
        main(["send", what, "--help"])
    assert info.value.code == 0
    assert "--wait" in capsys.readouterr().out
