"""Progress bars only on a terminal (``--no-progress`` everywhere), and ``pft --version``."""

import argparse
import importlib
import io
import os
import subprocess
import sys
from pathlib import Path

import pytest

from pft.cli import main as pft
from pft.cli import version
from pft.commands.progress import show_progress

COMMANDS_WITH_BARS = ("demo", "learner", "recovery")


def parse(command: str, *argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    importlib.import_module(f"pft.commands.{command}").add_arguments(parser)
    return parser.parse_args(list(argv))


def test_a_bar_only_on_a_terminal_and_never_with_no_progress() -> None:
    master, slave = os.openpty()
    try:
        with os.fdopen(slave, "w", closefd=False) as tty:
            assert tty.isatty()
            assert show_progress(argparse.Namespace(no_progress=False), tty)
            assert not show_progress(argparse.Namespace(no_progress=True), tty)
            assert show_progress(argparse.Namespace(), tty)
    finally:
        os.close(master)
        os.close(slave)
    log = io.StringIO()  # a log file, a pipe
    assert not show_progress(argparse.Namespace(no_progress=False), log)


@pytest.mark.parametrize("command", COMMANDS_WITH_BARS)
def test_every_command_with_a_bar_takes_no_progress(command: str) -> None:
    extra = ("--demos", "d") if command == "learner" else ()
    assert parse(command, *extra, "--no-progress").no_progress
    assert not parse(command, *extra).no_progress


def test_experiment_takes_no_progress_and_its_old_quiet() -> None:
    assert parse("experiment", "table1", "--no-progress").no_progress
    assert parse("experiment", "lasa", "--quiet").no_progress
    assert not parse("experiment", "encircle").no_progress


def test_a_command_with_stderr_in_a_file_draws_no_bar(tmp_path: Path) -> None:
    """``pft recovery`` (the quickest command with a bar) writes no bar into a log file."""
    log = tmp_path / "err.log"
    with log.open("w") as err:
        code = subprocess.run(
            [sys.executable, "-m", "pft", "recovery", "--robot", "ur5", "--trials", "1",
             "--json", str(tmp_path / "rec.json")],
            stdout=subprocess.DEVNULL, stderr=err, timeout=600,
        ).returncode  # fmt: skip
    assert code == 0, log.read_text()
    text = log.read_text()
    assert "\r" not in text and "trial/s" not in text and "it/s" not in text


def test_version(capsys: pytest.CaptureFixture[str]) -> None:
    from importlib.metadata import version as installed

    assert version() == installed("pft")
    with pytest.raises(SystemExit) as stop:
        pft(["--version"])
    assert stop.value.code == 0
    assert capsys.readouterr().out == f"pft {installed('pft')}\n"
