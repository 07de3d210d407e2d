"""A non-editable install carries the LAMMPS templates, the data folder, the license and the compiled LAMMPS
fix, all inside the fiberdesign namespace: it takes no top-level name another project may own. The install
builds the fix, and says what to install when no compiler is there."""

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
    # the fiberdesign/fluid fix, compiled by the install (setup.py), and its source for a rebuild at run time
    assert {"fiberdesign/lammps_plugin/fiberdesign_fluid.so", "fiberdesign/lammps_plugin/fix_fiberdesign_fluid.cpp",
            "fiberdesign/lammps_plugin/build.py"} <= names
    assert {"fiberdesign/flowfield/__init__.py", "fiberdesign/surrogate/__init__.py", "fiberdesign/engine.py"} <= names
    assert {name.split("/")[0] for name in names if not name.split("/")[0].endswith(".dist-info")} == {"fiberdesign"}
    assert any(name.endswith(".dist-info/licenses/LICENSE") for name in names)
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


def test_installs_beside_unrelated_packages_named_surrogate_and_flowfield(wheel, tmp_path):
    """Two projects on the package index own the top-level names surrogate and flowfield: installed into the
    same site folder, theirs and ours both import, neither file overwritten."""
    target = tmp_path / "site"
    for other in ("surrogate", "flowfield"):
        (target / other).mkdir(parents=True)
        (target / other / "__init__.py").write_text(f"OWNER = 'another project ({other})'\n")
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                           str(wheel)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    code = ("import surrogate, flowfield, fiberdesign.surrogate.variables as v, fiberdesign.flowfield.grid as g; "
            "assert surrogate.OWNER.startswith('another') and flowfield.OWNER.startswith('another'); "
            "assert 'site' in v.__file__ and 'site' in g.__file__, (v.__file__, g.__file__); "
            "print(len(v.VARIABLES))")
    env = dict(os.environ, PYTHONPATH=str(target))
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    assert int(run.stdout) >= 5


def test_the_installed_copy_uses_the_fix_its_install_built(wheel, tmp_path):
    """The plugin in the wheel says it was built from this source for the installed lammps, and the installed
    package loads that one (no build at run time) into a LAMMPS instance."""
    target = tmp_path / "site"
    done = subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target),
                           str(wheel)], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    code = ("from fiberdesign.plugin import build; from fiberdesign.lammps_plugin import build as b; "
            "path = build(); assert 'site' in str(path) and b.matches(path), path; print(b.recorded_in(path))")
    env = dict(os.environ, PYTHONPATH=str(target), FIBERDESIGN_CACHE=str(tmp_path / "cache"))
    run = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "lammps=2025.7.22.4.0" in run.stdout and not (tmp_path / "cache").exists()


def test_an_install_without_a_compiler_stops_with_what_to_install(tmp_path):
    """No g++, c++ or CXX: pip's build fails with the message that names the compiler to install."""
    bare = tmp_path / "bin"
    bare.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "CXX"}
    env["PATH"] = str(bare)
    done = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                           "-w", str(tmp_path / "out"), str(ROOT)], capture_output=True, text=True, timeout=300,
                          env=env)
    assert done.returncode != 0
    assert "needs a C++17 compiler" in done.stdout + done.stderr and "apt-get install g++" in done.stdout + done.stderr
