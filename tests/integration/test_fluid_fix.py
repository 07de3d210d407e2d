"""The compiled fiberdesign/fluid fix against the numba kernels and the two-way exchange it replaces (issue 23).

Reference: ``fiberdesign.forces.one_way_step`` (the Python/numba path, itself tested against the laws'
references), on random states of the Table 4 scene's spheres: positions anywhere in the simulated pipe and past
its outlet (the outlet jet), random velocities and spins. Tolerance: 1e-12 relative to the largest force and
torque component (the two compile the same arithmetic; numba's fastmath sampling may reassociate, and the
fix's vector power, libmvec's, is within 4 ulp), with the fix built with vector math and without it.

Two-way: ``fiberdesign.coupling`` (kernel_weights, deposit, deposit_drag, gather_velocity; tested against
the bed's Ergun law and exact deposition sums) and ``TwoWayForces.evaluate`` on a dense cloud of spheres in
the taper. The deposits and the exchange's forces on a given field: 1e-12 relative. A whole exchange includes
the FiPy re-solve, which turns a change of 1e-15 in beta into 6.6e-10 in u and 4.3e-10 in p (measured: it
stops at a 1e-2 velocity change, SOLVE_TOLERANCE): 1e-8 relative there. Momentum, the drag on the spheres
against what the fluid received, balances to 1e-12 at the exchange, on 1 and 2 ranks.
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.engine


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    if os.environ.get("FIBERDESIGN_TEST_OWN_CACHE") != "1":  # (a child process given a private cache keeps it)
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


def test_the_fix_takes_the_powers_four_at_once_where_it_can():
    """Four at once (libmvec) where the build links libmvec and the CPU has AVX2 and FMA, unless
    FIBERDESIGN_VECTOR_MATH=off; one at a time otherwise."""
    import fiberdesign.lammps_plugin.build as plugin_build
    from fiberdesign.plugin import powers_four_at_once

    flags = Path("/proc/cpuinfo").read_text().split() if Path("/proc/cpuinfo").exists() else []
    expected = bool(plugin_build.vector_math()) and "avx2" in flags and "fma" in flags
    assert powers_four_at_once() == expected


def test_built_without_vector_math_the_fix_gives_the_kernels_forces_too(tmp_path):
    """The plain build (FIBERDESIGN_VECTOR_MATH=off, as on a machine without libmvec or AVX2), in a process of
    its own (two builds of the plugin in one process could share their inline functions): the same 1e-12."""
    env = {**os.environ, "FIBERDESIGN_VECTOR_MATH": "off", "FIBERDESIGN_CACHE": str(tmp_path / "cache"),
           "FIBERDESIGN_TEST_OWN_CACHE": "1"}
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-W", "ignore",
                           f"{__file__}::test_the_fix_gives_the_kernels_forces_and_torques",
                           f"{__file__}::test_the_fix_takes_the_powers_four_at_once_where_it_can"],
                          env=env, capture_output=True, text=True, cwd=tmp_path)
    assert done.returncode == 0 and "5 passed" in done.stdout, done.stdout[-2000:] + done.stderr[-2000:]


JOB = Path(__file__).with_name("fluid_fix_job.py")


@pytest.mark.parametrize("ranks", [1, 2])
def test_on_one_and_two_ranks_the_fix_gives_the_kernels_forces_with_the_zones_pull(ranks, tmp_path):
    """The zone case on 1 and 2 MPI ranks (the pull's count and mean summed over ranks), against the kernel
    computed here on the whole state; 1e-12 relative as above."""
    from fiberdesign import Scene
    from fiberdesign.forces import one_way_step_with_pull

    got = run_job(tmp_path, ranks, "one-way", every=5, zone=True)
    scene = Scene()
    provider, pull, (x, v, omega) = job_module().case(scene, 5, True)
    n = len(x)
    force, torque = np.zeros((n, 3)), np.zeros((n, 3))
    _, inside = one_way_step_with_pull((x, v, omega, np.full(n, scene.fiber.diameter / 2)), provider.compiled_jet,
                                       provider.plain_terms, provider.work(n), (force, torque, 5.0), tuple(pull))
    assert got["inside"] == inside >= 2
    assert np.abs(np.array(got["force"]) - force).max() <= 1e-12 * np.abs(force).max()
    assert np.abs(np.array(got["torque"]) - torque).max() <= 1e-12 * np.abs(torque).max()


def run_job(tmp_path, ranks: int, mode: str, every: int = 1, zone: bool = False) -> dict:
    """The job's JSON (fluid_fix_job.py in ``mode`` on ``ranks`` ranks), its ranks and positions checked."""
    from fiberdesign.runtime import mpiexec

    out = tmp_path / f"{mode}-{ranks}.json"
    command = [sys.executable, str(JOB), str(out), str(every), "1" if zone else "0", mode]
    if ranks > 1:
        command = [mpiexec(), "-n", str(ranks)] + command
    done = subprocess.run(command, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    got = json.loads(out.read_text())
    assert got["ranks"] == ranks and got["positions_kept"]
    return got


def job_module():
    spec = importlib.util.spec_from_file_location("fluid_fix_job", JOB)
    job = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(job)
    return job


def relative(got, want) -> float:
    return float(np.abs(np.asarray(got) - want).max() / np.abs(want).max())


@pytest.mark.parametrize("ranks", [1, 2])
def test_the_fix_deposits_and_gathers_with_the_coupling_kernel_on_one_and_two_ranks(ranks, tmp_path):
    """phi, beta, the explicit part and the exchange's forces from the fix (each rank its own spheres, summed
    over ranks) against fiberdesign.coupling on the whole state, on the clean flow; 1e-12 relative."""
    from fiberdesign import Scene
    from fiberdesign.coupling import axial_radial, deposit, deposit_drag, drag_coefficients, gather, gather_velocity
    from fiberdesign.coupling import kernel_weights

    got = run_job(tmp_path, ranks, "deposits")
    scene = Scene()
    coupled, (x, v, omega) = job_module().two_way_case(scene)
    field, n = coupled.coupled_clean, len(x)
    weights = kernel_weights(coupled.grid, x, coupled.kernel_width, coupled.diameter)
    phi, _ = deposit(coupled.grid, weights, x, np.full(n, coupled.volume), np.zeros_like(x))
    assert 0.05 < phi.max() < 0.6  # a dense cloud: hindered drag, no capped cell
    eps = 1.0 - np.minimum(phi, 0.6)
    b = drag_coefficients(gather_velocity(weights, x, field.ur, field.uz) - v, gather(weights, eps),
                          coupled.diameter, coupled.mu, coupled.rho)
    beta, explicit = deposit_drag(coupled.grid, weights, x, b, v)
    drag = b[:, None] * (gather_velocity(weights, x, field.ur, field.uz) - v)
    # the exchange's force: its drag, the pressure gradient and weight where the sphere is (the clean flow)
    _, grad_p, _ = field.evaluate(x)
    terms = coupled.forces.terms
    force = drag - terms.pressure.volume * grad_p + terms.weight.buoyant_density * terms.weight.volume * np.asarray(
        terms.weight.gravity)
    _, torque = coupled.forces.evaluate(x, v, omega, np.full(n, scene.fiber.diameter / 2))
    errors = {"phi": relative(got["phi"], phi), "beta": relative(got["beta"], beta),
              "explicit": relative(got["explicit"], explicit), "force": relative(got["force"], force),
              "torque": relative(got["torque"], torque), "largest b": abs(got["largest"] / b.max() - 1),
              "drag sum": relative(got["on_spheres"], axial_radial(x, drag).sum(axis=0))}
    print(", ".join(f"{k} {e:.1e}" for k, e in errors.items()))
    assert max(errors.values()) <= 1e-12


@pytest.mark.parametrize("ranks", [1, 2])
def test_a_whole_exchange_in_the_fix_balances_momentum_and_gives_the_python_exchange(ranks, tmp_path):
    """One exchange (deposit, FiPy re-solve, field handed back, the kernel's drag) in the fix on 1 and 2
    ranks: the drag on the spheres equals minus what the fluid received to 1e-12; forces, torques, pressure
    drop and drag as TwoWayForces.evaluate gives them on the whole state, to 1e-8 (the re-solve's own
    sensitivity, module docstring)."""
    from fiberdesign import Scene

    got = run_job(tmp_path, ranks, "two-way")
    scene = Scene()
    coupled, (x, v, omega) = job_module().two_way_case(scene)
    force, torque = coupled.evaluate(x, v, omega, np.full(len(x), scene.fiber.diameter / 2))
    (mine,), (want,) = got["exchanges"], coupled.exchanges
    for e in (mine, want):
        assert abs(e["drag_axial_N"] + e["fluid_received_axial_N"]) <= 1e-12 * abs(e["drag_axial_N"])
        assert abs(e["drag_radial_N"] + e["fluid_received_radial_N"]) <= 1e-12 * abs(e["drag_axial_N"])
    assert mine["pressure_drop_Pa"] > 1.003 * coupled.baseline  # the cloud raised it (by 0.64 %; the throat holds most)
    for key in ("pressure_drop_Pa", "drag_axial_N", "max_solid_fraction"):
        assert mine[key] == pytest.approx(want[key], rel=1e-8)
    assert relative(got["force"], force) <= 1e-8 and relative(got["torque"], torque) <= 1e-8


@pytest.mark.parametrize("inertia", [1.0, 4.0])
def test_a_scaled_rotational_inertia_slows_the_spin_up_by_its_factor(inertia):
    """``inertia S``: a sphere at rest in a fluid of uniform vorticity Omega spins up as
    omega(t) = Omega / 2 (1 - exp(-t / tau)), tau = S (2/5) m a² / (8 pi mu a³) (the rotational drag
    T = 8 pi mu a³ (Omega / 2 - omega), Stokes). Reference: that solution, at t = tau and 3 tau; tolerance 1e-3
    relative (velocity Verlet with dt = tau / 5000 lags it by O(dt / tau))."""
    from fiberdesign import Scene
    from fiberdesign import flowfield
    from fiberdesign.forces import FluidTerms, fluid_terms
    from fiberdesign.plugin import FluidFix
    from fiberdesign.provider import forces_for
    from fiberdesign.runtime import lammps_module

    scene = Scene()
    flow = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate, resolution=0.5)
    tables, outlet_x, outlet_radius = forces_for(scene, flow).compiled_jet
    nodes = np.array(tables[0])
    vorticity = 40.0  # 1/s
    nodes[..., :4], nodes[..., 4] = 0.0, vorticity  # no flow, no pressure gradient: Omega alone
    jet = ((nodes, *tables[1:]), outlet_x, outlet_radius)
    terms = fluid_terms(scene)
    terms = FluidTerms(terms.drag, terms.pressure, terms.weight._replace(buoyant_density=0.0), terms.rotation)
    a, mu, rho = scene.fiber.diameter / 2, scene.fluid.viscosity, 1500.0
    mass = rho * 4 / 3 * np.pi * a**3
    tau = inertia * 0.4 * mass * a * a / (8 * np.pi * mu * a**3)
    dt = tau / 5000
    lmp = lammps_module().lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
    try:
        lmp.commands_list(["units si", "atom_style sphere", "atom_modify map array", "boundary f f f",
                           "region box block -0.1 0.2 -0.02 0.02 -0.02 0.02", "create_box 1 box",
                           f"create_atoms 1 single 0.01 {0.3 * scene.geometry.pipe_diameter / 2} 0.0",
                           f"set group all diameter {2 * a}", f"set group all density {rho}",
                           "pair_style zero 0.001", "pair_coeff * *", "fix move all nve/sphere",
                           f"timestep {dt!r}"])
        fix = FluidFix(lmp, every=1, inertia=inertia)
        fix.set_field(jet)
        fix.set_terms(terms)
        fix.set_zone(None)
        spins = []
        for steps in (5000, 10000):
            lmp.command(f"run {steps}")
            spins.append(float(lmp.numpy.extract_atom("omega")[0, 2]))
        speed = np.linalg.norm(lmp.numpy.extract_atom("v")[0])
    finally:
        lmp.close()
    want = [vorticity / 2 * (1 - np.exp(-t)) for t in (1.0, 3.0)]
    assert speed == 0.0  # no force acts: the sphere stays where Omega is what the field holds
    assert spins == pytest.approx(want, rel=1e-3)


def test_forces_no_needs_an_inertia_and_leaves_the_forces_alone():
    """``forces no``: only the torque scaling; without an inertia S > 1 it has nothing to do and is refused."""
    from fiberdesign.plugin import FluidFix
    from fiberdesign.runtime import lammps_module

    lmp = lammps_module().lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
    try:
        lmp.commands_list(["units si", "atom_style sphere", "atom_modify map array", "boundary f f f",
                           "region box block -1 1 -1 1 -1 1", "create_box 1 box", "create_atoms 1 single 0 0 0",
                           "set group all diameter 0.001", "pair_style zero 0.01", "pair_coeff * *",
                           "fix push all addforce 1e-6 0 0", "fix move all nve/sphere", "timestep 1e-4"])
        with pytest.raises(Exception, match="forces no leaves nothing to do"):
            FluidFix(lmp, fix_id="bad", every=1, forces=False)
        FluidFix(lmp, fix_id="inertia", every=1, inertia=2.0, forces=False)  # no field, no terms: allowed
        lmp.command("run 10")
        assert lmp.numpy.extract_atom("f")[0, 0] == pytest.approx(1e-6)  # the force as addforce set it
    finally:
        lmp.close()


def test_a_libmvec_that_does_not_link_gives_the_plain_build(tmp_path, monkeypatch):
    """Where the vector math flags fail (no libmvec to link), the build is made again without them: the fix
    still builds, takes its powers one at a time and needs no libmvec."""
    import shutil

    import fiberdesign.lammps_plugin.build as plugin_build

    if shutil.which("readelf") is None:
        pytest.skip("readelf (binutils) reads the library's needed libraries")
    monkeypatch.setattr(plugin_build, "vector_math", lambda: ["-DFIBERDESIGN_LIBMVEC", "-lno_such_library_here"])
    built = plugin_build.compile_plugin(tmp_path / plugin_build.LIBRARY)
    needed = subprocess.run(["readelf", "-d", str(built)], capture_output=True, text=True).stdout
    assert plugin_build.matches(built) and "NEEDED" in needed and "libmvec" not in needed
    symbols = subprocess.run(["readelf", "-Ws", str(built)], capture_output=True, text=True).stdout
    assert "_ZGVdN4vv_pow" not in symbols
