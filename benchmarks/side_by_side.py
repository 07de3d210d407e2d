"""Two checkouts of fiberdesign timed side by side: the fluid-force hook, a cold flow solve, a flow evaluation.

Usage::

    python benchmarks/side_by_side.py --other ../main [--other-python PYTHON] [--rounds 3] [--out DIR]

Each round measures once in this checkout's interpreter and once in the other's, alternated, each in a fresh
process on the same machine, and the table gives each figure's best over the rounds and the ratio
this / other. Both must compute the same thing: the hook's force checksum and the flow's pressure drop are
compared to the last bit. It shows that a redesign (issue 22) leaves the speed alone.

Measured: one call of the Table 4 scene's one-way force provider (the engine's hook) for 30 and for 3000
spheres at random places in the pipe (best of 5 x 20 000 and 5 x 500 calls); a cold solve of the Table 4
flow on the default grid (no cache); velocity, pressure gradient and vorticity at 10^4 points (best of 50).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path


def provider_of(scene, flow):
    """The scene's one-way force provider, in this checkout's API (``provider.forces_for``, or the
    ``HydrodynamicForces`` of checkouts before issue 22, so that the two can be compared)."""
    try:
        from fiberdesign.provider import forces_for
    except ImportError:
        from fiberdesign.hydrodynamics import HydrodynamicForces, OutletJet

        g = scene.geometry
        return HydrodynamicForces.for_scene(scene, OutletJet(flow, g.length, g.restriction_diameter / 2),
                                            gravity=scene.operation.gravity_vector)
    return forces_for(scene, flow)


def measure() -> dict:
    """The figures of this interpreter's fiberdesign (run in a fresh process)."""
    import os
    import tempfile
    import warnings

    import numpy as np

    os.environ["FIBERDESIGN_CACHE"] = tempfile.mkdtemp(prefix="side-by-side-")
    warnings.simplefilter("ignore")
    try:
        from fiberdesign import flowfield
    except ImportError:  # a checkout before issue 22 (top-level flowfield)
        import flowfield
    from fiberdesign import Scene

    scene = Scene()
    start = time.perf_counter()
    flow = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate, cache=False)
    out = {"flow_solve_s": time.perf_counter() - start, "pressure_drop_Pa": flow.pressure_drop}
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(0, scene.geometry.length, 10**4), np.zeros(10**4),
                              rng.uniform(-2e-3, 2e-3, 10**4)])
    flow.evaluate(points)
    best = []
    for _ in range(50):
        mark = time.perf_counter()
        flow.evaluate(points)
        best.append(time.perf_counter() - mark)
    out["evaluate_1e4_points_s"] = min(best)
    provider = provider_of(scene, flow)
    for n, calls in ((30, 20_000), (3000, 500)):
        x = np.column_stack([rng.uniform(0.01, scene.geometry.length, n), rng.uniform(-1e-3, 1e-3, n),
                             rng.uniform(-1e-3, 1e-3, n)])
        v, omega = rng.normal(size=(n, 3)) * 0.1, rng.normal(size=(n, 3))
        radius, force, torque = np.full(n, scene.fiber.diameter / 2), np.zeros((n, 3)), np.zeros((n, 3))
        for _ in range(200):
            provider.apply(x, v, omega, radius, force, torque, 1.0)
        times = []
        for _ in range(5):
            mark = time.perf_counter()
            for _ in range(calls):
                provider.apply(x, v, omega, radius, force, torque, 1.0)
            times.append((time.perf_counter() - mark) / calls)
        out[f"hook_{n}_spheres_s"] = min(times)
        out[f"hook_{n}_checksum"] = float(np.abs(force).sum())
    return out


def run_in(python: str, cwd: Path) -> dict:
    done = subprocess.run([python, str(Path(__file__).resolve()), "--measure"], cwd=cwd, capture_output=True,
                          text=True, timeout=1800)
    if done.returncode != 0:
        sys.exit(f"side_by_side: the measurement failed in {cwd}:\n{done.stderr[-2000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def source_commit(folder: Path) -> str:
    done = subprocess.run(["git", "-C", str(folder), "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True)
    return done.stdout.strip() or "unknown"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--measure", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--other", type=Path, help="the other checkout (its folder)")
    parser.add_argument("--other-python", help="its interpreter (default: OTHER/.venv/bin/python)")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--out", type=Path, help="write result.json there")
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure()))
        return
    if args.other is None or not args.other.is_dir():
        parser.error(f"--other must be a checkout's folder; got {args.other}")
    if args.rounds < 1:
        parser.error(f"--rounds must be >= 1; got {args.rounds}")
    here = Path(__file__).resolve().parents[1]
    other_python = args.other_python or str(args.other / ".venv" / "bin" / "python")
    rounds = {"this": [], "other": []}
    for k in range(args.rounds):
        rounds["this"].append(run_in(sys.executable, here))
        rounds["other"].append(run_in(other_python, args.other))
        print(f"round {k + 1} of {args.rounds} done", file=sys.stderr)
    same = {key: len({r[key] for r in rounds["this"] + rounds["other"]}) == 1
            for key in ("pressure_drop_Pa", "hook_30_checksum", "hook_3000_checksum")}
    print(f"this {here} ({source_commit(here)}) against other {args.other} ({source_commit(args.other)}), "
          f"best of {args.rounds} rounds, alternated")
    print(f"{'figure':26s} {'this':>12s} {'other':>12s} {'this/other':>10s}")
    table = {}
    for key, unit, scale in (("hook_30_spheres_s", "us", 1e6), ("hook_3000_spheres_s", "us", 1e6),
                             ("flow_solve_s", "s", 1.0), ("evaluate_1e4_points_s", "ms", 1e3)):
        this, other = min(r[key] for r in rounds["this"]), min(r[key] for r in rounds["other"])
        table[key] = {"this": this, "other": other, "ratio": this / other}
        print(f"{key:26s} {this * scale:10.3f} {unit:2s}{other * scale:10.3f} {unit:2s}{this / other:10.3f}")
    print("same results (pressure drop, hook forces): " + ", ".join(f"{k} {v}" for k, v in same.items()))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        from fiberdesign.provenance import script_command  # this checkout's, not the other's

        record = {"command": script_command(),
                  "this": {"folder": str(here), "commit": source_commit(here)},
                  "other": {"folder": str(args.other), "commit": source_commit(args.other)},
                  "rounds": rounds, "best": table, "same_results": same}
        (args.out / "result.json").write_text(json.dumps(record, indent=2) + "\n")
        print(f"wrote {args.out / 'result.json'}")


if __name__ == "__main__":
    main()
