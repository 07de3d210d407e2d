"""Tiny LAMMPS runs through the engine: hook, views, chunks, logs, errors, MPI ranks."""

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fiberdesign import EngineError, Fiber, Scene
from fiberdesign.engine import Engine, ForceFunction, build_fiber_system
from fiberdesign.runtime import mpiexec

pytestmark = pytest.mark.engine

PARTICLE = Scene(fiber=Fiber(spheres=1, length="1.6 mm"))


def test_constant_force_and_torque_from_the_hook(tmp_path):
    """Velocity Verlet is exact for a constant force: v = F t / m, omega = T t / I."""
    force, torque = np.array([2e-5, -1e-5, 3e-5]), np.array([0.0, 0.0, 4e-10])
    with Engine(tmp_path) as engine:
        system = build_fiber_system(engine, PARTICLE, walls=False, viscosity=None, max_speed=0.0)
        engine.add_fibers([[0.07, 0, 0]], [[1, 0, 0]])
        engine.set_force_provider(ForceFunction(lambda x, v, w, r: (np.tile(force, (len(x), 1)), np.tile(torque, (len(x), 1)))))
        engine.run(400, chunk=100)
        m = engine.masses()[0]
        inertia = 0.4 * m * engine.radii()[0] ** 2
        t = 400 * system.timestep
        assert engine.velocities()[0] == pytest.approx(force * t / m, rel=1e-9)
        assert engine.angular_velocities()[0] == pytest.approx(torque * t / inertia, rel=1e-9, abs=1e-12)
    assert (tmp_path / "log.lammps").stat().st_size > 0


def test_bare_steps_run_without_the_hook_and_put_it_back(tmp_path):
    force = np.array([2e-6, 0.0, 0.0])
    calls = []

    def provider(x, v, w, r):
        calls.append(len(x))
        return np.tile(force, (len(x), 1)), None

    with Engine(tmp_path) as engine:
        system = build_fiber_system(engine, PARTICLE, walls=False, viscosity=None, max_speed=0.0)
        engine.add_fibers([[0.07, 0, 0]], [[1, 0, 0]])
        engine.set_force_provider(ForceFunction(provider))
        engine.run(100, chunk=100)
        pushed = engine.velocities()[0].copy()
        with engine.bare():
            n = len(calls)
            engine.run(100, chunk=100)
            assert len(calls) == n  # not called
            assert engine.velocities()[0] == pytest.approx(pushed, rel=1e-12)  # and no force held either
        engine.run(100, chunk=100)
        assert len(calls) > n
        m = engine.masses()[0]
        assert engine.velocities()[0] == pytest.approx(force * 200 * system.timestep / m, rel=1e-9)


def test_a_scaled_rotational_inertia_outlives_bare_steps(tmp_path):
    """Numerics.rotational_inertia S beside the hook: omega = T t / (S I) under a constant torque, before and
    after steps run bare (the time step was chosen for S: the benchmarks' bare and hook timings of a preset
    with S > 1 must keep it, or the chain tears; issue 23's overhead benchmark found it)."""
    torque, scale = np.array([0.0, 0.0, 4e-10]), 3.0
    with Engine(tmp_path) as engine:
        system = build_fiber_system(engine, PARTICLE, walls=False, viscosity=None, max_speed=0.0)
        engine.add_fibers([[0.07, 0, 0]], [[1, 0, 0]])
        engine.set_force_provider(ForceFunction(lambda x, v, w, r: (np.zeros_like(x), np.tile(torque, (len(x), 1)))))
        engine.scale_rotational_inertia(scale)
        engine.run(100, chunk=100)
        inertia = scale * 0.4 * engine.masses()[0] * engine.radii()[0] ** 2
        assert engine.angular_velocities()[0] == pytest.approx(torque * 100 * system.timestep / inertia, rel=1e-9)
        with engine.bare():
            engine.run(100, chunk=100)
        engine.run(100, chunk=100)
        assert engine.angular_velocities()[0] == pytest.approx(torque * 200 * system.timestep / inertia, rel=1e-9)


def test_torque_called_every_n_steps_keeps_the_impulse(tmp_path):
    torque = np.array([0.0, 4e-10, 0.0])
    with Engine(tmp_path) as engine:
        system = build_fiber_system(engine, PARTICLE, walls=False, viscosity=None, max_speed=0.0, hook_every=5)
        engine.add_fibers([[0.07, 0, 0]], [[1, 0, 0]])
        engine.set_force_provider(ForceFunction(lambda x, v, w, r: (np.zeros_like(x), np.tile(torque, (len(x), 1)))))
        engine.run(400, chunk=100)
        inertia = 0.4 * engine.masses()[0] * engine.radii()[0] ** 2
        expected = torque * 400 * system.timestep / inertia
        assert engine.angular_velocities()[0] == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_state_views_and_metadata(tmp_path):
    scene = Scene()
    with Engine(tmp_path) as engine:
        system = build_fiber_system(engine, scene)
        engine.add_fibers([[0.05, 0, 0], [0.08, 0, 0.004]], [[1, 0, 0], [0, 1, 1]])
        n = 2 * scene.fiber.spheres
        assert engine.natoms == n
        assert engine.positions().shape == (n, 3) and engine.quaternions().shape == (n, 4)
        assert set(engine.fiber_ids()) == {1, 2}
        assert engine.radii() == pytest.approx(np.full(n, scene.fiber.diameter / 2))
        assert engine.masses().sum() == pytest.approx(2 * scene.fiber.mass)
        meta = system.metadata()
        assert meta["timestep_s"] == pytest.approx(scene.numerics.timestep_safety * min(meta["timestep_limits_s"].values()))
        assert meta["timestep_controlling_limit"] in meta["timestep_limits_s"]
        engine.run(200)
        assert engine.step == 200
        diag = engine.diagnostics()
        assert diag["atoms"] == n and diag["kinetic_energy"] == 0.0


def test_bad_command_names_the_command_and_the_log(tmp_path):
    with Engine(tmp_path) as engine:
        with pytest.raises(EngineError, match=r"fix nonsense.*log: .*log\.lammps"):
            engine.command("fix nonsense all no_such_style")


def test_template_needs_all_its_variables(tmp_path):
    with Engine(tmp_path) as engine:
        with pytest.raises(EngineError, match="needs variables"):
            engine.include("contacts.lmp", contact_modulus=1e6)


def test_provider_needs_a_hook(tmp_path):
    with Engine(tmp_path) as engine:
        build_fiber_system(engine, Scene(), hook=False)
        with pytest.raises(EngineError, match="without the hook"):
            engine.set_force_provider(ForceFunction(lambda x, v, w, r: (np.zeros_like(x), None)))


MPI_JOB = Path(__file__).with_name("mpi_job.py")


def _run_job(tmp_path, ranks):
    out = tmp_path / f"job{ranks}.json"
    cmd = [sys.executable, str(MPI_JOB), str(tmp_path / f"run{ranks}"), str(out)]
    if ranks > 1:
        cmd = [mpiexec(), "-n", str(ranks)] + cmd
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(out.read_text())


def test_two_ranks_give_the_serial_answer(tmp_path):
    """Domain decomposition (balanced cuts along x) reproduces the serial run.

    Not bit for bit: LAMMPS's balancing moves positions by round-off
    (~1e-17 m) and bpm/rotational takes acos of a cosine near 1, which lifts
    such round-off to ~sqrt(1e-16) = 1e-8 rad in shear angles. The bound is
    therefore 1e-6 of a sphere diameter in position and 1e-3 of the speed.
    """
    serial, parallel = _run_job(tmp_path, 1), _run_job(tmp_path, 2)
    assert parallel["ranks"] == 2 and serial["ranks"] == 1
    assert parallel["atoms"] == serial["atoms"] == 120 and parallel["bonds"] == 108
    x1, x2 = np.array(serial["x"]), np.array(parallel["x"])
    v1, v2 = np.array(serial["v"]), np.array(parallel["v"])
    assert serial["rotational_energy"] > 1e-6 * serial["kinetic_energy"]  # the fibers bend and turn
    assert np.abs(x2 - x1).max() <= 1e-6 * 1.6e-3
    assert np.abs(v2 - v1).max() <= 1e-3 * np.abs(v1).max()
    assert math.isclose(parallel["kinetic_energy"], serial["kinetic_energy"], rel_tol=1e-4)


def test_neighbor_builds_count_a_moving_sphere_s_rebuilds_not_a_resting_one_s(tmp_path):
    """LAMMPS rebuilds its neighbour lists when a sphere has moved half the skin (``neigh_modify check yes``):
    none in 200 steps at rest, at least one for a sphere moving 2 diameters in them."""
    with Engine(tmp_path) as engine:
        system = build_fiber_system(engine, PARTICLE, walls=False, viscosity=None, max_speed=0.0)
        engine.add_fibers([[0.07, 0, 0]], [[1, 0, 0]])
        engine.run(10, chunk=10)  # the set-up's own build
        engine.run(200, chunk=200)
        assert engine.neighbor_builds == 0
        speed = 2 * PARTICLE.fiber.diameter / (200 * system.timestep)
        engine.command(f"velocity all set {speed} 0 0")
        engine.run(200, chunk=200)
        assert engine.neighbor_builds >= 1
