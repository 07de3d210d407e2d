"""Throughput of the fiber engine: atom-steps per second, bare and with the hook.

400 fibers x 25 spheres (10 000 spheres) lie aligned in the pipe of the Table 4
scene, with contacts and walls. Each configuration runs in its own process
(under ``mpiexec -n N`` for N ranks), side by side in one invocation:

* bare: LAMMPS with the same atoms, bonds, contacts and walls, no hook;
* hook: the same plus ``fix external`` calling a numpy force provider every
  step (Stokes drag and rotational drag in Hagen-Poiseuille flow).

Both start with every sphere moving with the flow (velocity u, spin Omega/2),
so both do the same neighbour-list rebuilds and quaternion updates.

Usage::

    python benchmarks/throughput.py [--fibers 400] [--spheres 25] [--steps 2000]
                                    [--ranks 1 2] [--repeats 2] [--json FILE]

It prints atom-steps per second for each configuration, the hook's cost
(hook time / bare time - 1, target <= 15 %) and the two-rank speed-up.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def poiseuille_flow(scene, x):
    """Fluid velocity u (m/s) and half the vorticity Omega/2 (rad/s) at points x (m)."""
    R = scene.geometry.pipe_diameter / 2
    U = scene.volumetric_flow_rate / (math.pi * R * R)
    u, half_vorticity = np.zeros_like(x), np.zeros_like(x)
    u[:, 0] = 2 * U * np.maximum(1 - (x[:, 1] ** 2 + x[:, 2] ** 2) / (R * R), 0.0)
    half_vorticity[:, 1] = -2 * U * x[:, 2] / (R * R)
    half_vorticity[:, 2] = 2 * U * x[:, 1] / (R * R)
    return u, half_vorticity


def poiseuille_drag(scene):
    """A numpy force provider: Stokes drag and rotational drag in pipe flow.

    u_x = 2 U (1 - r²/R²), vorticity Omega = (0, -4 U z/R², 4 U y/R²);
    F = 3 pi mu d (u - v), T = 8 pi mu a³ (Omega/2 - omega). Work arrays are
    kept between calls (no temporaries in the hot path).
    """
    mu = scene.fluid.viscosity
    R = scene.geometry.pipe_diameter / 2
    U = scene.volumetric_flow_rate / (math.pi * R * R)
    buffers: dict[str, np.ndarray] = {}

    def work(name, shape):
        a = buffers.get(name)
        if a is None or a.shape != shape:
            a = buffers[name] = np.empty(shape)
        return a

    def provider(x, v, omega, radius):
        n = len(x)
        drag, spin, s = work("drag", (n,)), work("spin", (n,)), work("s", (n,))
        force, torque = work("force", (n, 3)), work("torque", (n, 3))
        np.multiply(radius, 6 * math.pi * mu, out=drag)  # 3 pi mu d, N s/m
        np.multiply(radius, radius, out=spin)
        np.multiply(spin, radius, out=spin)
        np.multiply(spin, -8 * math.pi * mu, out=spin)  # -8 pi mu a³, N m s
        np.multiply(v, drag[:, None], out=force)
        np.negative(force, out=force)
        y, z = x[:, 1], x[:, 2]
        np.multiply(y, y, out=s)
        s += z * z
        np.multiply(s, -1 / (R * R), out=s)
        s += 1.0
        np.maximum(s, 0.0, out=s)
        s *= drag
        force[:, 0] += s * (2 * U)
        np.multiply(omega, spin[:, None], out=torque)
        np.multiply(spin, 2 * U / (R * R), out=s)  # = -8 pi mu a³ * Omega-scale / 2
        torque[:, 1] += s * z
        torque[:, 2] -= s * y
        return force, torque

    return provider


def worker(variant: str, fibers: int, spheres: int, steps: int, out: str) -> None:
    """Build the system, run ``steps`` steps, write timing from rank 0."""
    from fiberdesign import Scene
    from fiberdesign.engine import Engine, ForceFunction, build_fiber_system
    from fiberdesign.fibers import aligned_lattice

    scene = Scene().replace(fiber__spheres=spheres)
    geometry, fiber = scene.geometry, scene.fiber
    with tempfile.TemporaryDirectory(prefix="fiberdesign-bench-") as tmp:
        with Engine(tmp) as engine:
            system = build_fiber_system(engine, scene, hook=(variant == "hook"))
            centres = aligned_lattice(fiber, fibers, radius=geometry.pipe_diameter / 2,
                                      x_range=(0.002, geometry.taper_start))
            engine.add_fibers(centres, np.tile([[1.0, 0.0, 0.0]], (fibers, 1)))
            # Both variants start moving with the flow (velocity u, spin Omega/2), so that they
            # rebuild neighbour lists and turn quaternions alike: only the hook differs.
            u, half_vorticity = poiseuille_flow(scene, engine.positions())
            engine.velocities()[:] = u
            engine.angular_velocities()[:] = half_vorticity
            engine.balance()
            if variant == "hook":
                engine.set_force_provider(ForceFunction(poiseuille_drag(scene)))
            engine.run(200, chunk=200)  # set-up, neighbour lists, first allocation
            start = time.perf_counter()
            engine.run(steps, chunk=steps)
            wall = time.perf_counter() - start
            if engine.rank == 0:
                Path(out).write_text(json.dumps({
                    "variant": variant, "ranks": engine.nranks, "atoms": engine.natoms, "steps": steps,
                    "wall_s": wall, "atom_steps_per_s": engine.natoms * steps / wall,
                    "timestep_s": system.timestep}))


def launch(variant, ranks, args) -> dict:
    from fiberdesign.runtime import mpiexec

    with tempfile.NamedTemporaryFile(suffix=".json", delete=False) as fh:
        out = fh.name
    cmd = [sys.executable, __file__, "--worker", variant, "--fibers", str(args.fibers), "--spheres",
           str(args.spheres), "--steps", str(args.steps), "--out", out]
    if ranks > 1:
        cmd = [mpiexec(), "-n", str(ranks)] + cmd
    done = subprocess.run(cmd, capture_output=True, text=True)
    if done.returncode != 0:
        raise SystemExit(f"benchmark worker failed ({' '.join(cmd)}):\n{done.stderr[-3000:]}")
    result = json.loads(Path(out).read_text())
    Path(out).unlink()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fibers", type=int, default=400)
    parser.add_argument("--spheres", type=int, default=25)
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--ranks", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeats", type=int, default=2, help="alternating repeats; the best of each is kept")
    parser.add_argument("--json", help="also write the results to this file")
    parser.add_argument("--worker", choices=["bare", "hook"], help=argparse.SUPPRESS)
    parser.add_argument("--out", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        worker(args.worker, args.fibers, args.spheres, args.steps, args.out)
        return

    print(f"throughput: {args.fibers} fibers x {args.spheres} spheres, {args.steps} timed steps, "
          f"best of {args.repeats}", flush=True)
    best: dict[tuple[int, str], dict] = {}
    for repeat in range(args.repeats):
        for ranks in args.ranks:
            for variant in ("bare", "hook"):  # alternate so drifts in machine load hit both
                r = launch(variant, ranks, args)
                key = (ranks, variant)
                if key not in best or r["wall_s"] < best[key]["wall_s"]:
                    best[key] = r
                print(f"  run {repeat + 1}: {ranks} rank(s) {variant:4s} {r['wall_s']:7.2f} s "
                      f"{r['atom_steps_per_s']:12.4g} atom-steps/s", flush=True)
    print(f"\n{'ranks':>5} {'variant':>8} {'atoms':>7} {'wall (s)':>9} {'atom-steps/s':>13} {'ms/step':>8}")
    for (ranks, variant), r in sorted(best.items()):
        print(f"{ranks:>5} {variant:>8} {r['atoms']:>7} {r['wall_s']:>9.2f} {r['atom_steps_per_s']:>13.4g} "
              f"{1e3 * r['wall_s'] / r['steps']:>8.3f}")
    summary = {"results": list(best.values())}
    for ranks in args.ranks:
        overhead = best[(ranks, "hook")]["wall_s"] / best[(ranks, "bare")]["wall_s"] - 1
        summary[f"hook_overhead_{ranks}_ranks"] = overhead
        print(f"hook cost on {ranks} rank(s): {100 * overhead:+.1f} % (target <= 15 %)")
    if 1 in args.ranks:
        for ranks in args.ranks:
            if ranks > 1:
                for variant in ("bare", "hook"):
                    speedup = best[(1, variant)]["wall_s"] / best[(ranks, variant)]["wall_s"]
                    summary[f"speedup_{ranks}_ranks_{variant}"] = speedup
                    print(f"speed-up of {ranks} ranks over 1, {variant}: {speedup:.2f}x")
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
