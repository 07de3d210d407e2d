"""What the fluid forces cost a sphere, computed by the compiled fix, by the Python hook and by the numba kernel.

Usage::

    python benchmarks/fix_call_cost.py [--spheres 50 200 2000] [--steps 2000]

On one fixed state (a seeded random state of the Table 4 scene's spheres over the pipe and past its outlet,
``tests/integration/fluid_fix_job.py``; no pair forces, no bonds, a time step of 1e-12 s, so that nothing moves
and every timing sees the same state) the forces are computed at every step, in this one process:

* **bare**: LAMMPS stepping with no fluid forces;
* **fix**: the ``fiberdesign/fluid`` fix;
* **hook**: ``fix external`` calling the numba kernel through the lammps module's callback (the generic one,
  slower by a few microseconds a call than the engine's own, :meth:`fiberdesign.engine.Engine.set_force_provider`);
* **kernel**: the numba kernel alone, called from Python (no LAMMPS): the hook's lower bound.

Each figure is the best of three, in ns per sphere per step (bare subtracted from fix and hook). It separates
the per-sphere physics (sampling, the drag law's sqrt and pow) from what the hook pays per call.
"""

from __future__ import annotations

import argparse
import ctypes
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "integration"))


def measure(n: int, steps: int) -> dict:
    import fluid_fix_job as job

    from fiberdesign import Scene
    from fiberdesign.forces import one_way_step
    from fiberdesign.plugin import FluidFix
    from fiberdesign.runtime import lammps_module

    scene = Scene()
    g = scene.geometry
    provider, _, (x, v, omega) = job.case(scene, 1, False, n=n)
    lmp = lammps_module().lammps(cmdargs=["-nocite", "-log", "none", "-screen", "none"])
    lmp.commands_list(["units si", "atom_style sphere", "atom_modify map array", "boundary f f f",
                       f"region box block {scene.domain_start - 0.02} {g.length + 0.05} -0.02 0.02 -0.02 0.02",
                       "create_box 1 box", f"create_atoms 1 random {n} 7 box",
                       f"set group all diameter {scene.fiber.diameter}", "pair_style zero 0.001", "pair_coeff * *",
                       "neigh_modify once yes", "timestep 1e-12"])
    for name, values in (("x", x), ("v", v), ("omega", omega)):
        lmp.scatter_atoms(name, 1, 3, np.ascontiguousarray(values).ctypes.data_as(ctypes.POINTER(ctypes.c_double)))
    lmp.command("run 0")

    def per_sphere_step() -> float:
        lmp.command("run 10 pre no post no")
        start = time.perf_counter()
        lmp.command(f"run {steps} pre no post no")
        return (time.perf_counter() - start) / steps / n * 1e9

    bare = min(per_sphere_step() for _ in range(3))
    fix = FluidFix(lmp, every=1)
    fix.set_field(provider.compiled_jet)
    fix.set_terms(provider.terms)
    fix.set_zone(None)
    lmp.command("run 0")
    with_fix = min(per_sphere_step() for _ in range(3))
    lmp.command("unfix fluid")
    radius = np.full(n, scene.fiber.diameter / 2)
    lmp.command("fix hook all external pf/callback 1 1")

    def callback(caller, step, nlocal, ids, positions, fext):
        arrays = lmp.numpy
        provider.apply(np.asarray(positions)[:nlocal], arrays.extract_atom("v")[:nlocal],
                       arrays.extract_atom("omega")[:nlocal], radius[:nlocal], np.asarray(fext)[:nlocal],
                       arrays.extract_atom("torque")[:nlocal], 1.0)

    lmp.set_fix_external_callback("hook", callback, None)
    lmp.command("run 0")
    with_hook = min(per_sphere_step() for _ in range(3))
    lmp.close()
    force, torque = np.zeros((n, 3)), np.zeros((n, 3))
    arguments = ((x, v, omega, radius), provider.compiled_jet, provider.plain_terms, provider.work(n),
                 (force, torque, 1.0))
    one_way_step(*arguments)
    kernel = []
    for _ in range(3):
        start = time.perf_counter()
        for _ in range(steps):
            one_way_step(*arguments)
        kernel.append((time.perf_counter() - start) / steps / n * 1e9)
    return {"spheres": n, "bare_ns": bare, "fix_ns": with_fix - bare, "hook_ns": with_hook - bare,
            "kernel_ns": min(kernel)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--spheres", type=int, nargs="+", default=[50, 200, 2000])
    parser.add_argument("--steps", type=int, default=2000)
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    print("spheres | bare LAMMPS | fix | hook | numba kernel alone   (ns per sphere per step; bare subtracted)")
    for n in args.spheres:
        r = measure(n, args.steps)
        print(f"{n:7d} | {r['bare_ns']:11.1f} | {r['fix_ns']:5.1f} | {r['hook_ns']:6.1f} | {r['kernel_ns']:6.1f}")


if __name__ == "__main__":
    main()
