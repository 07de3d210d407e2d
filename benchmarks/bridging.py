"""Bridging-run benchmark: the paper's scene size, one-way, on this machine.

Usage::

    python benchmarks/bridging.py [--scene TOML] [--injection-time 1.0] [--np 1] [--no-early-stop] [--json FILE]

Runs the Table 4 scene (17 g/L at 1 kg/s, 60 cP: about 450 fibers over 1 s of
injection; or the scene given) with its numerics and prints the wall time, the simulated
time, the outcome, the atom-steps per second and the time step. The paper
needed about 2 h for this (one-way); the target here is <= 10 min.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--injection-time", type=float, default=1.0, help="s of fiber injection (default 1)")
    parser.add_argument("--scene", help="scene TOML (default: Table 4, data/table4.toml)")
    parser.add_argument("--np", type=int, default=1, help="MPI ranks")
    parser.add_argument("--no-early-stop", action="store_true", help="simulate to the end, decided or not")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from fiberdesign import Scene

    base = Scene.from_toml(args.scene) if args.scene else Scene()
    scene = base.replace(operation__injection_time=args.injection_time)
    with tempfile.TemporaryDirectory() as tmp:
        path = scene.to_toml(Path(tmp) / "scene.toml")
        out = Path(tmp) / "run"
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "fiberdesign", "run", str(path), "--out", str(out), "--np",
                        str(args.np), "--json", *(["--no-early-stop"] if args.no_early_stop else [])], check=True, stdout=subprocess.DEVNULL)
        wall = time.perf_counter() - start
        from fiberdesign.run import RunResult

        result = RunResult.load(out)
    m = result.metadata
    figures = {"ranks": args.np, "wall_time_s": wall, "run_wall_time_s": m["wall_time_s"],
               "simulated_time_s": m["simulated_time_s"], "fibers_injected": m["fibers_injected"],
               "fibers_passed": m["fibers_passed"], "outcome": result.outcome, "timestep_s": m["timestep_s"],
               "timestep_controlling_limit": m["timestep_controlling_limit"],
               "atom_steps_per_s": m["atom_steps_per_s"], "steps": round(m["simulated_time_s"] / m["timestep_s"])}
    name = args.scene or "Table 4 scene"
    print(f"{name}, E = {scene.fiber.youngs_modulus / 1e6:g} MPa, one-way, {args.np} rank(s): "
          f"{m['fibers_injected']} fibers injected over {args.injection_time:g} s, {m['fibers_passed']} passed, "
          f"outcome {result.outcome}")
    print(f"  simulated {m['simulated_time_s']:.3f} s in {wall:.1f} s wall ({m['wall_time_s']:.1f} s in the run; "
          f"paper: ~2 h; target <= 10 min)")
    print(f"  {figures['steps']} steps of {m['timestep_s']:.3g} s (set by {m['timestep_controlling_limit']}), "
          f"{m['atom_steps_per_s']:.3g} atom-steps/s")
    if args.json:
        Path(args.json).write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
