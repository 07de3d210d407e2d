"""The compiled fiberdesign/fluid fix against the numba kernels it replaces (issue 23).

Reference: ``fiberdesign.forces.one_way_step`` (the Python/numba path, itself tested against the laws'
references), on random states of the Table 4 scene's spheres: positions anywhere in the simulated pipe and past
its outlet (the outlet jet), random velocities and spins. Tolerance: 1e-12 relative to the largest force and
torque component (the two compile the same arithmetic; numba's fastmath sampling may reassociate).
"""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.engine


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("FIBERDESIGN_CACHE", str(tmp_path / "cache"))


def random_state(scene, n: int, rng):
    g = scene.geometry
    x = np.column_stack([rng.uniform(scene.domain_start, g.length + 0.01, n), np.zeros(n), np.zeros(n)])
    r, theta = g.pipe_diameter / 2 * np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    x[:, 1], x[:, 2] = r * np.cos(theta), r * np.sin(theta)
    return x, rng.normal(size=(n, 3)) * 0.5, rng.normal(size=(n, 3)) * 50.0


@pytest.mark.parametrize("every, zone", [(1, False), (7, False), (1, True), (5, True)])
def test_the_fix_gives_the_kernels_forces_and_torques(every, zone):
    from fiberdesign import Scene
    from fiberdesign import flowfield
    from fiberdesign.flocculation import FlocculationZone
    from fiberdesign.forces import one_way_step, one_way_step_with_pull
    from fiberdesign.plugin import FluidFix
    from fiberdesign.provider import forces_for
    from fiberdesign.runtime import lammps_module

    scene = Scene()
    flow = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate, resolution=0.5)
    provider = forces_for(scene, flow)
    n, rng = 400, np.random.default_rng(23)
    x, v, omega = random_state(scene, n, rng)
    a = scene.fiber.diameter / 2

    lmp = lammps_module().lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
    try:
        g = scene.geometry
        lmp.commands_list(["units si", "atom_style sphere", "atom_modify map array", "boundary f f f",
                           f"region box block {scene.domain_start - 0.02} {g.length + 0.05} -0.02 0.02 -0.02 0.02",
                           "create_box 1 box", f"create_atoms 1 random {n} 7 box", f"set group all diameter {2 * a}",
                           "pair_style zero 0.001", "pair_coeff * *"])
        fix = FluidFix(lmp, every=every)
        fix.set_field(provider.compiled_jet)
        fix.set_terms(provider.terms)
        pull = FlocculationZone.for_scene(scene, provider).pull if zone else None
        fix.set_zone(pull)
        order = np.argsort(lmp.numpy.extract_atom("id")[:n])
        lmp.numpy.extract_atom("x")[:n][order] = x
        lmp.numpy.extract_atom("v")[:n][order] = v
        lmp.numpy.extract_atom("omega")[:n][order] = omega
        lmp.command("run 0 post no")
        order = np.argsort(lmp.numpy.extract_atom("id")[:n])  # the set-up sorts the atoms
        assert np.array_equal(lmp.numpy.extract_atom("x")[:n][order], x)
        got_f = np.array(lmp.numpy.extract_atom("f")[:n][order])
        got_t = np.array(lmp.numpy.extract_atom("torque")[:n][order])
        got_b, got_inside = fix.largest_coefficient, fix.inside_zone
    finally:
        lmp.close()

    force, torque = np.zeros((n, 3)), np.zeros((n, 3))
    radius = np.full(n, a)
    arguments = ((x, v, omega, radius), provider.compiled_jet, provider.plain_terms, provider.work(n),
                 (force, torque, float(every)))
    if zone:
        want_b, want_inside = one_way_step_with_pull(*arguments, tuple(pull))
        assert want_inside >= 2 and got_inside == want_inside  # the pull acts on this state
        without = np.zeros((n, 3))
        one_way_step(*arguments[:4], (without, np.zeros((n, 3)), float(every)))
        assert np.abs(force - without).max() > 1e-6 * np.abs(force).max()  # and the test would see it wrong
    else:
        want_b = one_way_step(*arguments)
    assert np.abs(force).max() > 0 and np.abs(torque).max() > 0
    print(f"force: {np.abs(got_f - force).max() / np.abs(force).max():.2e}, torque: {np.abs(got_t - torque).max() / np.abs(torque).max():.2e}, b: {abs(got_b / want_b - 1):.2e}")
    assert np.abs(got_f - force).max() <= 1e-12 * np.abs(force).max()
    assert np.abs(got_t - torque).max() <= 1e-12 * np.abs(torque).max()
    assert got_b == pytest.approx(want_b, rel=1e-12)


JOB = Path(__file__).with_name("fluid_fix_job.py")


@pytest.mark.parametrize("ranks", [1, 2])
def test_on_one_and_two_ranks_the_fix_gives_the_kernels_forces_with_the_zones_pull(ranks, tmp_path):
    """The zone case on 1 and 2 MPI ranks (the pull's count and mean summed over ranks), against the kernel
    computed here on the whole state; 1e-12 relative as above."""
    from fiberdesign import Scene
    from fiberdesign.forces import one_way_step_with_pull
    from fiberdesign.runtime import mpiexec

    out = tmp_path / "job.json"
    command = [sys.executable, str(JOB), str(out), "5", "1"]
    if ranks > 1:
        command = [mpiexec(), "-n", str(ranks)] + command
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    got = json.loads(out.read_text())
    assert got["ranks"] == ranks and got["positions_kept"]

    spec = importlib.util.spec_from_file_location("fluid_fix_job", JOB)
    job = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(job)
    scene = Scene()
    provider, pull, (x, v, omega) = job.case(scene, 5, True)
    n = len(x)
    force, torque = np.zeros((n, 3)), np.zeros((n, 3))
    _, inside = one_way_step_with_pull((x, v, omega, np.full(n, scene.fiber.diameter / 2)), provider.compiled_jet,
                                       provider.plain_terms, provider.work(n), (force, torque, 5.0), tuple(pull))
    assert got["inside"] == inside >= 2
    assert np.abs(np.array(got["force"]) - force).max() <= 1e-12 * np.abs(force).max()
    assert np.abs(np.array(got["torque"]) - torque).max() <= 1e-12 * np.abs(torque).max()
