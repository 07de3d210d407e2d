"""A non-editable install carries the LAMMPS templates and the data folder."""

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def wheel(tmp_path_factory):
    out = tmp_path_factory.mktemp("wheel")
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(out), str(ROOT)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    (path,) = out.glob("fiberdesign-*.whl")
    return path


def test_wheel_holds_packages_templates_and_data(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    for template in (ROOT / "lammps_inputs").glob("*.lmp"):
        assert f"fiberdesign/lammps_inputs/{template.name}" in names
    assert "fiberdesign/data/README.md" in names
    assert {"flowfield/__init__.py", "surrogate/__init__.py", "fiberdesign/engine.py"} <= names
    entry_points = next(n for n in names if n.endswith("entry_points.txt"))
    assert "fiberdesign = fiberdesign.cli:main" in zipfile.ZipFile(wheel).read(entry_points).decode()


def test_installed_copy_reads_templates_outside_the_source_tree(wheel, tmp_path):
    target = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                           str(wheel)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    code = ("import fiberdesign, fiberdesign.engine as e; "
            "assert 'site' in fiberdesign.__file__, fiberdesign.__file__; "
            "print(len(e.template_text('system.lmp')))")
    env = dict(os.environ, PYTHONPATH=str(target))
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert int(run.stdout) > 500
