"""The engine starts in a plain shell: no LD_LIBRARY_PATH, MPI preloaded by the package."""

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.engine


def _plain_env():
    env = {k: v for k, v in os.environ.items() if not k.startswith(("LD_", "MPI", "I_MPI", "HYDRA"))}
    env["PYTHONPATH"] = os.pathsep.join(sys.path)
    return env


def test_lammps_starts_without_environment_variables():
    code = ("from fiberdesign.runtime import lammps_module, preload_mpi; m = lammps_module(); "
            "l = m.lammps(cmdargs=['-nocite', '-log', 'none', '-screen', 'none']); print(l.version()); "
            "print(preload_mpi())")
    out = subprocess.run([sys.executable, "-c", code], env=_plain_env(), capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    version, mpi = out.stdout.split()
    assert version == "20250722"
    assert mpi.endswith("libmpi.so.12")


def test_missing_engine_error_says_what_to_install():
    code = ("import sys; sys.modules['lammps'] = None\n"
            "from fiberdesign.runtime import lammps_module\n"
            "from fiberdesign.errors import EngineError\n"
            "try:\n    lammps_module()\nexcept EngineError as err:\n    print(err)\n")
    out = subprocess.run([sys.executable, "-c", code], env=_plain_env(), capture_output=True, text=True, timeout=120)
    assert "not installed" in out.stdout and "pip install 'lammps[mpi]==2025.7.22.4.0'" in out.stdout
