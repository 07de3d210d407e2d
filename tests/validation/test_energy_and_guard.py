"""Energy conservation of a free fiber at the automatic step, and the stability guard.

Reference: a conservative system integrated by velocity Verlet keeps its
total energy (kinetic + rotational + bond) bounded; tolerance 1 % over 1e5
steps (the foundation issue's bound). With the step forced to 10x the
automatic one the run must stop with SimulationUnstable naming its cause.
"""

import numpy as np
import pytest

from fiberdesign import Scene, SimulationUnstable
from fiberdesign.engine import Engine, ForceFunction, build_fiber_system
from fiberdesign.mechanics import BondStiffness, bond_energy
from fiberdesign.stability import StabilityGuard

pytestmark = pytest.mark.engine


def _free_fiber(engine, scene, seed, multiplier=1.0):
    """A fiber mid-pipe with random sphere velocities and spins (zero mean velocity)."""
    build_fiber_system(engine, scene, viscosity=None, max_speed=0.0, timestep_multiplier=multiplier)
    engine.add_fibers([[0.06, 0, 0]], [[1.0, 0.3, 0.2]])
    rng = np.random.default_rng(seed)
    v = engine.velocities()
    v[:] = rng.normal(0, 0.02, v.shape)
    v -= v.mean(axis=0)
    engine.angular_velocities()[:] = rng.normal(0, 20, v.shape)
    x0 = engine.positions()[np.argsort(engine.ids())].copy()
    r0 = x0[:-1] - x0[1:]
    k = BondStiffness.for_fiber(scene.fiber)

    def total_energy():
        order = np.argsort(engine.ids())  # LAMMPS re-sorts atoms in memory
        x, q = engine.positions()[order], engine.quaternions()[order]
        v, w = engine.velocities()[order], engine.angular_velocities()[order]
        m, a = engine.masses()[order], engine.radii()[order]
        pairs = np.column_stack([np.arange(len(x) - 1), np.arange(1, len(x))])
        kinetic = 0.5 * np.sum(m * np.sum(v * v, axis=1))
        rotational = 0.5 * np.sum(0.4 * m * a * a * np.sum(w * w, axis=1))
        return kinetic + rotational + bond_energy(x, q, pairs, r0, k)

    return total_energy


@pytest.mark.parametrize("spheres", [10, 25])
def test_energy_is_conserved_at_the_automatic_step(tmp_path, spheres):
    scene = Scene().replace(fiber__spheres=spheres, numerics__bond_damping=0.0)  # conservative bonds
    with Engine(tmp_path) as engine:
        energy = _free_fiber(engine, scene, seed=spheres)
        e0 = energy()
        history = []
        guard = StabilityGuard(max_speed=1.0, energy_ceiling=1.5 * e0)

        def record(eng):
            guard(eng)
            history.append(energy())

        engine.run(100_000, chunk=1000, check=record)
    drift = np.abs(np.array(history) / e0 - 1)
    assert len(history) == 100
    assert drift.max() <= 0.01, f"max |E/E0 - 1| = {drift.max():.4f}"


def test_ten_times_the_step_is_stopped_and_named(tmp_path):
    scene = Scene()
    with Engine(tmp_path) as engine:
        energy = _free_fiber(engine, scene, seed=1, multiplier=10.0)
        guard = StabilityGuard(max_speed=1.0, energy_ceiling=1.5 * energy())
        with pytest.raises(SimulationUnstable) as info:
            engine.run(100_000, chunk=1000, check=guard)
    err = info.value
    assert err.step < 100_000
    assert err.cause and "time step" in err.remedy and "critical" in err.remedy
    assert "log.lammps" in str(err)


def test_a_torn_fiber_is_reported_as_a_broken_bond(tmp_path):
    """Ends pulled with 60 N stretch bonds far past the 50 % limit (reached at 19 N): named, not returned."""
    scene = Scene()
    with Engine(tmp_path) as engine:
        build_fiber_system(engine, scene, viscosity=None, max_speed=0.0)
        engine.add_fibers([[0.06, 0, 0]], [[1, 0, 0]])
        last = scene.fiber.spheres

        def pull(x, v, w, r):
            f = np.zeros_like(x)
            ids = engine.ids()
            f[ids == 1, 0], f[ids == last, 0] = -60.0, 60.0
            return f, None

        engine.set_force_provider(ForceFunction(pull))
        with pytest.raises(SimulationUnstable, match=r"bond\(s\) strained beyond Numerics.bond_strain_limit"):
            engine.run(20_000, chunk=1000, check=StabilityGuard(max_speed=1e3))
