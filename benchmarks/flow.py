"""Flow-field benchmark: solve, warm re-solve, cached load, evaluation against a LAMMPS step.

Usage::

    python benchmarks/flow.py [--json FILE]

Prints, for the Table 4 scene on the default grid (measured side by side in
this run, on this machine):

* the cold solve time (no cache; target <= 30 s);
* a warm-started re-solve after a 1 % change of viscosity (target <= 1 s):
  from a stored field (it must factorise once), and from a field of a
  coupled run, which keeps its LU factorisation to precondition GMRES;
* a cached load;
* the cost of velocity + pressure gradient + vorticity at 10⁴ points against
  one LAMMPS step of 400 fibers x 25 spheres (target <= 10 %).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    os.environ["FIBERDESIGN_CACHE"] = tempfile.mkdtemp(prefix="fiberdesign-flow-bench-")
    from fiberdesign import flowfield
    from fiberdesign import Scene

    scene = Scene()
    g, fluid, rate = scene.geometry, scene.fluid, scene.operation.mass_flow_rate
    start = time.perf_counter()
    cold = flowfield.solve(g, fluid, rate, cache=False)  # the cache (and the shipped field) would answer
    cold_s = time.perf_counter() - start
    start = time.perf_counter()
    warm = flowfield.solve(g, replace(fluid, viscosity=fluid.viscosity * 1.01), rate, initial=cold, cache=False)
    warm_s = time.perf_counter() - start
    start = time.perf_counter()  # the next exchange of a coupled run: warm.factorization is kept
    again = flowfield.solve(g, replace(fluid, viscosity=fluid.viscosity * 1.01**2), rate, initial=warm, cache=False)
    again_s = time.perf_counter() - start
    flowfield.solve(g, fluid, rate)  # fills the cache (from the shipped field)
    start = time.perf_counter()
    cached = flowfield.solve(g, fluid, rate)
    cached_s = time.perf_counter() - start
    assert cached.metadata["cache"]["hit"]

    rng = np.random.default_rng(0)
    n = 10_000
    x = rng.uniform(0.0, g.length, n)
    radius = np.array([g.radius_at(v) for v in x]) * np.sqrt(rng.uniform(0, 1, n))
    theta = rng.uniform(0, 2 * np.pi, n)
    points = np.column_stack([x, radius * np.cos(theta), radius * np.sin(theta)])
    cold.evaluate(points)
    repeats = 200
    start = time.perf_counter()
    for _ in range(repeats):
        cold.evaluate(points)
    eval_ms = (time.perf_counter() - start) / repeats * 1e3

    from throughput import launch

    class Args:
        fibers, spheres, steps = 400, 25, 1000

    step = launch("bare", 1, Args)
    step_ms = step["wall_s"] / step["steps"] * 1e3

    figures = {
        "cells": cold.metadata["cells"], "cold_solve_s": cold_s, "cold_iterations": cold.metadata["iterations"],
        "warm_resolve_s": warm_s, "warm_iterations": warm.metadata["iterations"],
        "warm_lu_factorizations": warm.metadata["lu_factorizations"],
        "warm_kept_lu_resolve_s": again_s, "warm_kept_lu_iterations": again.metadata["iterations"],
        "warm_kept_lu_factorizations": again.metadata["lu_factorizations"], "cached_load_s": cached_s,
        "pressure_drop_kPa": cold.pressure_drop / 1e3, "warm_pressure_drop_kPa": warm.pressure_drop / 1e3,
        "evaluate_1e4_points_ms": eval_ms, "lammps_step_400x25_ms": step_ms, "evaluate_over_step": eval_ms / step_ms,
    }
    print(f"Table 4 scene, default grid ({figures['cells']} cells)")
    print(f"  cold solve          {cold_s:8.2f} s  ({figures['cold_iterations']} iterations, "
          f"{cold.metadata['lu_factorizations']} LU factorisations; target <= 30 s)")
    print(f"  warm re-solve (+1 % viscosity) from a stored field {warm_s:5.2f} s  ({figures['warm_iterations']} "
          f"iterations, {figures['warm_lu_factorizations']} LU factorisation(s))")
    print(f"  warm re-solve (+1 % viscosity) in a coupled run   {again_s:5.2f} s  "
          f"({figures['warm_kept_lu_iterations']} iterations, {figures['warm_kept_lu_factorizations']} LU "
          "factorisations: GMRES with the kept LU; target <= 1 s)")
    print(f"  cached load         {cached_s * 1e3:8.1f} ms")
    print(f"  pressure drop       {figures['pressure_drop_kPa']:8.1f} kPa (warm: {figures['warm_pressure_drop_kPa']:.1f})")
    print(f"  evaluate u, grad p, vorticity at 1e4 points {eval_ms:.3f} ms; one LAMMPS step of 400 x 25 spheres "
          f"{step_ms:.3f} ms; ratio {100 * eval_ms / step_ms:.1f} % (target <= 10 %)")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
