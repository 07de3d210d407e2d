"""The fiberdesign/fluid fix on a random state, run serially or under mpiexec by test_fluid_fix.py.

Usage: python fluid_fix_job.py OUT.json EVERY ZONE(0|1) [deposits|two-way]. Every rank builds the same state (a seeded
random state of the Table 4 scene's spheres, set by atom ID), the set-up moves each atom to its rank, the fix
computes the forces on each rank's own atoms; rank 0 writes them gathered in ID order. With ``deposits`` or
``two-way`` the state is a dense cloud in the taper (:func:`two_way_case`): ``deposits`` asks the fix at its
first call for the deposits (phi, beta and the explicit part from the clean flow) and gives the spheres the
exchange's drag on the clean flow, no re-solve; ``two-way`` does a whole exchange at its first call
(:meth:`fiberdesign.two_way.TwoWayForces.attach`), and writes its record.
"""

import json
import sys

import numpy as np


def random_state(scene, n: int, seed: int = 23):
    rng = np.random.default_rng(seed)
    g = scene.geometry
    x = np.column_stack([rng.uniform(scene.domain_start, g.length + 0.01, n), np.zeros(n), np.zeros(n)])
    r, theta = g.pipe_diameter / 2 * np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    x[:, 1], x[:, 2] = r * np.cos(theta), r * np.sin(theta)
    return x, rng.normal(size=(n, 3)) * 0.5, rng.normal(size=(n, 3)) * 50.0


def case(scene, every: int, zone: bool, n: int = 400):
    """(the provider, the zone's pull or None, the state): what the job and the test both build."""
    from fiberdesign import flowfield
    from fiberdesign.flocculation import FlocculationZone
    from fiberdesign.provider import forces_for

    flow = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate, resolution=0.5)
    provider = forces_for(scene, flow)
    pull = FlocculationZone.for_scene(scene, provider).pull if zone else None
    return provider, pull, random_state(scene, n)


def two_way_case(scene, n: int = 150, seed: int = 24):
    """(the two-way provider, exchanging at every call, never skipping; a dense cloud of spheres in the taper)."""
    from fiberdesign import flowfield
    from fiberdesign.two_way import TwoWayForces

    flow = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate, resolution=0.5)
    coupled = TwoWayForces(scene, flow, exchange_every=1, tolerance=0.0)
    rng, g = np.random.default_rng(seed), scene.geometry
    x = np.column_stack([rng.uniform(g.taper_start - 0.015, g.taper_start + 0.005, n), np.zeros(n), np.zeros(n)])
    r, theta = 0.7 * g.pipe_diameter / 2 * np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    x[:, 1], x[:, 2] = r * np.cos(theta), r * np.sin(theta)
    return coupled, (x, rng.normal(size=(n, 3)) * 0.05, rng.normal(size=(n, 3)) * 50.0)


def deposits_of(fix, field, kept: dict):
    """The ``deposits`` mode's exchange callback: what the fix deposits from ``field`` into ``kept``."""
    def callback(step):
        kept["phi"] = fix.deposit_volume()
        kept["eps"] = 1.0 - np.minimum(kept["phi"], 0.6)
        kept["beta"], kept["explicit"], kept["largest"] = fix.deposit_drag(field.ur, field.uz, kept["eps"])
        kept["on_spheres"] = fix.exchange_drag(field.ur, field.uz)
    return callback


def main(out: str, every: int, zone: bool, mode: str = "one-way") -> None:
    import warnings

    from fiberdesign import Scene
    from fiberdesign.plugin import FluidFix
    from fiberdesign.runtime import lammps_module

    warnings.simplefilter("ignore")
    scene = Scene()
    two_way, kept = mode != "one-way", {}
    if two_way:
        provider, (x, v, omega) = two_way_case(scene)
        pull = None
    else:
        provider, pull, (x, v, omega) = case(scene, every, zone)
    n, g = len(x), scene.geometry
    lmp = lammps_module().lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
    lmp.commands_list(["units si", "atom_style sphere", "atom_modify map array", "boundary f f f",
                       f"region box block {scene.domain_start - 0.02} {g.length + 0.05} -0.02 0.02 -0.02 0.02",
                       "create_box 1 box", f"create_atoms 1 random {n} 7 box",
                       f"set group all diameter {scene.fiber.diameter}", "pair_style zero 0.001", "pair_coeff * *"])
    fix = FluidFix(lmp, every=every)
    if two_way:
        provider.attach(fix, timestep=1e-6)
        if mode == "deposits":
            fix.set_exchange(deposits_of(fix, provider.coupled_clean, kept), 1)
    else:
        fix.set_field(provider.compiled_jet)
        fix.set_terms(provider.terms)
    fix.set_zone(pull)
    for name, values in (("x", x), ("v", v), ("omega", omega)):
        lmp.scatter_atoms(name, 1, 3, np.ascontiguousarray(values).ctypes.data_as(__import__("ctypes").POINTER(
            __import__("ctypes").c_double)))
    lmp.command("run 0 post no")
    force = np.ctypeslib.as_array(lmp.gather_atoms("f", 1, 3), shape=(n * 3,)).reshape(n, 3)
    torque = np.ctypeslib.as_array(lmp.gather_atoms("torque", 1, 3), shape=(n * 3,)).reshape(n, 3)
    positions = np.ctypeslib.as_array(lmp.gather_atoms("x", 1, 3), shape=(n * 3,)).reshape(n, 3)
    inside = fix.inside_zone
    ranks = lmp.extract_setting("world_size")
    if two_way and provider.unstable is not None:
        raise provider.unstable
    if lmp.extract_setting("world_rank") == 0:
        with open(out, "w") as fh:
            json.dump({"ranks": ranks, "force": force.tolist(), "torque": torque.tolist(), "inside": inside,
                       "positions_kept": bool(np.array_equal(positions, x)),
                       "exchanges": provider.exchanges if two_way else [],
                       **{k: np.asarray(value).tolist() for k, value in kept.items()}}, fh)
    lmp.close()


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), sys.argv[3] == "1", *sys.argv[4:5])
