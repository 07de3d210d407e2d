"""The command line's notes and warnings: one line each on stderr, through logging; --quiet and --verbose."""

import logging
import warnings

import pytest

from fiberdesign import Scene
from fiberdesign.cli import OneLine, main


@pytest.fixture
def five_sphere_scene(tmp_path):
    """A valid scene whose fiber draws a FiberModelWarning (sphere centres > 2 diameters apart)."""
    path = tmp_path / "five.toml"
    Scene().replace(fiber__spheres=5).to_toml(path)
    return path


def test_a_python_warning_is_one_line_on_stderr(five_sphere_scene, capsys):
    with warnings.catch_warnings():
        warnings.simplefilter("always")  # the fixture drew it once already: a fresh process would show it
        assert main(["scene", "check", str(five_sphere_scene)]) == 0
    out, err = capsys.readouterr()
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("warning: Fiber: sphere centres are 2.09 diameters apart"), err
    assert "valid" in out and "warning:" not in out
    logger = logging.getLogger("fiberdesign")  # as it was before the command: no handler of its own left
    assert logger.propagate and not any(isinstance(h.formatter, OneLine) for h in logger.handlers)


def test_quiet_keeps_warnings_and_drops_notes(five_sphere_scene, capsys):
    """A check given a scene and a loading notes the replaced value; --quiet drops that note, not the warning
    the answer carries (extrapolation at 60 g/L), which goes to stderr, not into the answer on stdout."""
    argv = ["check", str(five_sphere_scene), "--loading", "60g/L", "--other-scene"]
    assert main(argv) == 0
    out, err = capsys.readouterr()
    assert "note: --loading 60 g/L replaces the scene's" in err
    assert "warning: loading = 60 g/L lies outside the training range" in err
    assert "P(bridge)" in out and "warning:" not in out
    assert main([*argv, "--quiet"]) == 0
    out, err = capsys.readouterr()
    assert "note:" not in err and "warning: loading = 60 g/L lies outside the training range" in err
    assert "P(bridge)" in out


def test_quiet_and_verbose_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as stop:
        main(["scene", "check", "x.toml", "--quiet", "--verbose"])
    assert stop.value.code == 2 and "not allowed with argument" in capsys.readouterr().err
