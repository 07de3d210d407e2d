"""A record's command reads back as the arguments that made it (fiberdesign.provenance), and no script builds
its own: the rule is one fact."""

import os
import re
import shlex
from pathlib import Path

from fiberdesign.provenance import cli_command, script_command

ROOT = Path(__file__).parents[2]


def test_cli_command_quotes_what_needs_it():
    argv = ["run", "my scene.toml", "--out", "runs/a b", "--loading", "12g/L"]
    text = cli_command(argv)
    assert text == "fiberdesign run 'my scene.toml' --out 'runs/a b' --loading 12g/L"
    assert shlex.split(text) == ["fiberdesign", *argv]


def test_script_command_is_relative_to_the_working_directory(tmp_path, monkeypatch):
    script = tmp_path / "benchmarks" / "x.py"
    script.parent.mkdir()
    script.touch()
    monkeypatch.chdir(tmp_path)
    text = script_command([str(script), "--out", "a b", "--tables-only"], leave_out=["--tables-only"])
    assert shlex.split(text) == ["python", os.path.join("benchmarks", "x.py"), "--out", "a b"]


def test_script_command_keeps_a_path_outside_the_working_directory(tmp_path, monkeypatch):
    inside, outside = tmp_path / "work", tmp_path / "elsewhere" / "y.py"
    inside.mkdir()
    monkeypatch.chdir(inside)
    assert shlex.split(script_command([str(outside), "-n", "3"])) == ["python", str(outside), "-n", "3"]


def test_no_script_builds_its_own_command():
    """A recorded command is built only by fiberdesign.provenance (a copy elsewhere would drift: unquoted
    joins, absolute paths)."""
    own = re.compile(r"shlex\.join\(|\" \"\.join\(\[?\"?(fiberdesign|python)|\" \"\.join\(sys\.argv")
    offenders = [f"{path.relative_to(ROOT)}:{number}"
                 for folder in ("fiberdesign", "flowfield", "surrogate", "benchmarks", "studies")
                 for path in sorted((ROOT / folder).rglob("*.py")) if path.name != "provenance.py"
                 for number, line in enumerate(path.read_text().splitlines(), 1) if own.search(line)]
    assert offenders == []
