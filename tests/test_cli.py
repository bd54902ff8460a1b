import subprocess
import sys

from pft.cli import main


def test_help_lists_available_commands(capsys):
    assert main([]) == 2
    out = capsys.readouterr().out
    assert "usage: pft" in out


def test_console_script_runs():
    proc = subprocess.run([sys.executable, "-m", "pft", "--help"], capture_output=True, text=True)
    assert proc.returncode == 0
    assert "COMMAND" in proc.stdout
