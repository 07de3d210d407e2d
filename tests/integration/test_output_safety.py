"""Nothing a command writes takes a user's files with it (fiberdesign.outputs, docs/input_and_output.md, "Where results go").

Each test puts a user's file where a careless command would write, runs the command through the CLI's
``main`` and checks the exit code, the one-line error and that the user's file is still there, unchanged.
"""

import json

import pytest

from fiberdesign import Scene
from fiberdesign.cli import main
from fiberdesign.outputs import MARKER

pytestmark = pytest.mark.engine

SHORT = Scene().replace(operation__injection_time=0.02)  # 9 fibers through; about 5 s


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))


def users_files(folder):
    """A user's folder with a file in it; returns (folder, file, its text)."""
    folder.mkdir(parents=True, exist_ok=True)
    note = folder / "notes.txt"
    note.write_text("the user's own notes")
    return folder, note, note.read_text()


def only_error_line(err: str, code_expected: int, code: int) -> str:
    assert code == code_expected, err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("fiberdesign: error: "), err
    assert "Traceback" not in err
    return lines[0]


@pytest.mark.parametrize("target", ["existing", ".", ".."])
def test_run_out_refuses_a_users_folder_the_working_directory_and_its_parent(tmp_path, monkeypatch, capsys, target):
    work = tmp_path / "work" / "here"
    _, here_note, here_text = users_files(work)
    _, parent_note, parent_text = users_files(work.parent)
    _, other_note, other_text = users_files(work / "existing")
    scene = SHORT.to_toml(work / "scene.toml")
    monkeypatch.chdir(work)
    code = main(["run", str(scene), "--out", target])
    line = only_error_line(capsys.readouterr().err, 2, code)
    assert line.startswith("fiberdesign: error: --out must be ") and repr(target) in line
    for note, text in ((here_note, here_text), (parent_note, parent_text), (other_note, other_text)):
        assert note.read_text() == text
    assert (work / "scene.toml").is_file()
    assert main(["run", str(scene), "--out", target, "--overwrite"]) == 2  # --overwrite does not change that
    assert other_note.read_text() == other_text and here_note.read_text() == here_text


def test_a_run_folder_is_replaced_only_with_overwrite_and_the_old_one_is_kept_until_the_new_is_complete(
        tmp_path, capsys, monkeypatch):
    scene = SHORT.to_toml(tmp_path / "scene.toml")
    out = tmp_path / "run"
    assert main(["run", str(scene), "--out", str(out), "--json"]) == 0
    assert json.loads((out / MARKER).read_text())["kind"] == "run"
    first = (out / "result.json").read_text()
    capsys.readouterr()
    code = main(["run", str(scene), "--out", str(out)])
    assert "--overwrite" in only_error_line(capsys.readouterr().err, 2, code)
    # a new run that fails before it completes leaves the old folder whole
    import fiberdesign.plots

    def broken(*args, **kwargs):
        raise OSError("disk full (simulated)")

    monkeypatch.setattr(fiberdesign.plots, "plot_run", broken)
    with pytest.raises(OSError, match="disk full"):
        from fiberdesign.run import simulate

        simulate(SHORT.replace(seed=9), out, overwrite=True)
    assert (out / "result.json").read_text() == first
    monkeypatch.undo()
    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))
    assert main(["run", str(scene), "--out", str(out), "--overwrite", "--max-time", "5 ms"]) == 0
    assert json.loads((out / "result.json").read_text())["metadata"]["max_time_s"] == pytest.approx(0.005)
    assert not any(p.name.startswith(".run.") for p in tmp_path.iterdir())  # no work or old folder left


def test_a_run_whose_output_path_holds_a_space_a_dollar_and_a_hash_completes(tmp_path, capsys):
    """LAMMPS substitutes $HOME and cuts at # even inside quotes: the engine names files through a safe alias."""
    scene = SHORT.to_toml(tmp_path / "scene.toml")
    out = tmp_path / "my runs $HOME #1" / "run 1"
    assert main(["run", str(scene), "--out", str(out), "--dump", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["outcome"] == "none" and summary["fibers_injected"] > 0
    for name in ("scene.toml", "result.json", "series.csv", "summary.png", "log.lammps", "fibers.dump"):
        assert (out / name).is_file(), name
    assert "ITEM: ATOMS id mol" in (out / "fibers.dump").read_text()
    assert not any(p.name.startswith("fiberdesign-") and p.is_symlink() for p in (tmp_path).iterdir())


def test_scene_new_flow_name_and_train_never_replace_a_file_silently(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _, note, text = users_files(tmp_path / "d")
    target = tmp_path / "x.toml"
    target.write_text("# the user's scene\n")
    assert main(["scene", "new", str(target)]) == 2
    assert "scene new PATH must be a file that does not exist yet (or --overwrite" in capsys.readouterr().err
    assert target.read_text() == "# the user's scene\n"
    assert main(["scene", "new", str(target), "--overwrite"]) == 0
    assert Scene.from_toml(target) == Scene()
    for name in ("../x", "/etc/x", "a/b", "..", "", "."):
        code = main(["flow", str(target), "--out", "d", "--name", name])
        line = only_error_line(capsys.readouterr().err, 2, code)
        assert line.startswith("fiberdesign: error: --name must be a plain file name")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d", "x.toml"] and note.read_text() == text
    (tmp_path / "m.dataset.csv").write_text("the user's table\n")
    code = main(["train", str(tmp_path), "--out", "m"])
    line = only_error_line(capsys.readouterr().err, 2, code)
    assert "--out must be a file that does not exist yet" in line and "m.dataset.csv" in line
    assert (tmp_path / "m.dataset.csv").read_text() == "the user's table\n"


def test_envelope_and_calibrate_folders_follow_the_same_rule(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    folder, note, text = users_files(tmp_path / "mine")
    code = main(["envelope", "--fix", "viscosity=60cP", "--n", "5", "--out", "mine"])
    line = only_error_line(capsys.readouterr().err, 2, code)
    assert "it holds notes.txt" in line and note.read_text() == text
    assert main(["envelope", "--fix", "viscosity=60cP", "--n", "5", "--out", "env"]) == 0
    assert main(["envelope", "--fix", "viscosity=60cP", "--n", "5", "--out", "env"]) == 2
    assert main(["envelope", "--fix", "viscosity=60cP", "--n", "6", "--out", "env", "--overwrite"]) == 0
    assert sorted(p.name for p in (tmp_path / "env").iterdir()) == [MARKER, "boundary.csv", "envelope.png", "seed_spread.csv"]
    capsys.readouterr()
    code = main(["calibrate", "--moduli", "3.7MPa", "--out", "mine"])
    only_error_line(capsys.readouterr().err, 2, code)
    assert sorted(p.name for p in folder.iterdir()) == ["notes.txt"]
    code = main(["sample", str(tmp_path / "no-plan.toml"), "--out", "mine"])
    only_error_line(capsys.readouterr().err, 2, code)


def test_a_preset_option_that_conflicts_with_the_scene_file_is_an_error_naming_both(tmp_path, capsys):
    path = tmp_path / "scene.toml"
    path.write_text("[numerics]\nflow_resolution = 2.0\n")
    code = main(["scene", "check", str(path), "--preset", "fast"])
    line = only_error_line(capsys.readouterr().err, 2, code)
    assert "--preset must be a preset that agrees with the scene file" in line
    assert "Numerics.flow_resolution = 2.0" in line and "'fast' sets 1.0" in line
    path.write_text("[numerics]\npreset = 'balanced'\n")
    code = main(["run", str(path), "--preset", "fast", "--out", str(tmp_path / "r")])
    line = only_error_line(capsys.readouterr().err, 2, code)
    assert "preset = 'balanced'" in line and not (tmp_path / "r").exists()
    SHORT.to_toml(path)  # a complete scene file: knobs at their defaults take the preset's values
    assert main(["scene", "check", str(path), "--preset", "fast", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["scene"]["numerics"]["timestep_safety"] == 0.6  # PRESETS["fast"]


def test_bending_calibration_uses_the_fibers_own_sphere_count(monkeypatch):
    import fiberdesign.calibration as calibration

    seen = []

    def bend_once(fiber, folder, **kwargs):
        seen.append(fiber.spheres)
        raise StopIteration  # no engine: the sphere count is all this test needs

    monkeypatch.setattr(calibration, "bend_once", bend_once)
    with pytest.raises(StopIteration):
        calibration.calibrate_bending(Scene().fiber, [3.7e6])
    assert seen == [Scene().fiber.spheres] == [10]


def test_a_run_folder_context_commits_on_success_and_keeps_a_failed_runs_folder(tmp_path):
    """RunFolder: the partial folder takes the final one's place only through commit; a temporary folder
    (no out) is removed after a run that ended, and kept (its log) after one that raised."""
    from fiberdesign.outputs import RunFolder

    with RunFolder(tmp_path / "run", "run") as folder:
        assert folder.path.name == ".run.partial" and not (tmp_path / "run").exists()
        folder.commit(lambda path: (path / "result.json").write_text("{}"))
    assert (tmp_path / "run" / "result.json").is_file() and not folder.path.exists()
    with RunFolder(None, "run") as temporary:
        (temporary.path / "log.lammps").write_text("ok")
    assert not temporary.path.exists()
    with pytest.raises(RuntimeError):
        with RunFolder(None, "run") as failed:
            (failed.path / "log.lammps").write_text("the cause")
            raise RuntimeError("unstable")
    assert (failed.path / "log.lammps").read_text() == "the cause"
    import shutil

    shutil.rmtree(failed.path)  # the test's own
