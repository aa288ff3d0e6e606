"""The README's fenced `bomp` and `make` commands: each is one the project accepts.

`bomp` commands are parsed by the real command line (an unknown subcommand, flag or value
fails) and the quick ones run in a scratch copy of the layout; `make` commands are dry runs
(`make -n`: the target exists and its recipe expands), since `make test` is this suite.
"""

from __future__ import annotations

import shlex
import subprocess

import pytest

from bomp_core.cli.main import build_parser
from bomp_core.cli.main import main as bomp
from docs_blocks import README, ROOT, shell_commands

VENV_BOMP = ".venv/bin/bomp"


def _words(command: str) -> list[str]:
    return shlex.split(command, comments=True)


def _bomp_commands() -> list[list[str]]:
    found = [_words(c) for c in shell_commands(README)]
    return [w[1:] for w in found if w and w[0] in (VENV_BOMP, "bomp")]


def _make_commands() -> list[list[str]]:
    return [w for w in (_words(c) for c in shell_commands(README)) if w and w[0] == "make"]


def test_the_readme_has_the_two_set_up_commands_and_a_bomp_plan():
    assert [w[1] for w in _make_commands()] == ["demo", "test"]
    assert any(w[0] == "plan" for w in _bomp_commands())


@pytest.mark.parametrize("argv", _bomp_commands(), ids=" ".join)
def test_every_bomp_command_parses(argv, capsys):
    parser = build_parser()
    if argv == ["--version"]:
        with pytest.raises(SystemExit) as done:
            parser.parse_args(argv)
        assert done.value.code == 0
        return
    args = parser.parse_args(argv)  # SystemExit(2) on anything the command line does not accept
    assert callable(args.func)


@pytest.mark.parametrize("argv", _make_commands(), ids=" ".join)
def test_every_make_command_names_a_target_with_a_recipe(argv):
    dry = subprocess.run([*argv[:1], "-n", *argv[1:]], cwd=ROOT, capture_output=True, text=True)
    assert dry.returncode == 0, dry.stderr
    assert ".venv" in dry.stdout  # the recipe runs in the project's venv


def test_the_bomp_commands_run_in_order(tmp_path, monkeypatch, capsys):
    """The README's `bomp` lines, run one after another from a directory laid out like a clone."""
    (tmp_path / "bomp_core").symlink_to(ROOT / "bomp_core")
    monkeypatch.chdir(tmp_path)
    for argv in _bomp_commands():
        if argv == ["--version"]:
            with pytest.raises(SystemExit) as done:
                bomp(argv)
            assert done.value.code == 0
            continue
        assert bomp(argv) == 0, argv
    assert (tmp_path / "traj.json").is_file() and (tmp_path / "traj.png").is_file()
