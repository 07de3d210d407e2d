"""Cost of a full bridging run per atom-step against bare LAMMPS with the same atoms, bonds and walls.

Usage::

    python benchmarks/overhead.py [--scene data/campaign/base.toml] [--presets balanced accurate]
        [--injection-time 0.3] [--steps 4000] [--json FILE]

For each preset, one bridging run of the scene (fiberdesign.simulate, early stop as usual) is timed
in two ways, in this one process on this machine:

1. **Within the run**: the stepping loop's wall time is split into LAMMPS proper (inside ``run``
   commands, less the force provider), the force provider (the hook: drag, flow interpolation,
   flocculation zone), injection, observation (gathers, observers, the outcome) and the rest (sinks,
   stability guard). Overhead = (loop - LAMMPS proper) / LAMMPS proper: what the run pays per
   atom-step beyond LAMMPS.
2. **Side by side at the final state**: on the run's last atoms, bonds and walls, ``--steps``
   steps with the hook plugged, then the same number with ``fix external`` removed (bare LAMMPS),
   then with the hook again; hook cost = mean hooked / bare - 1. This also counts what the Python
   timer in (1) cannot see: LAMMPS calling into Python for ``fix external``.

Target (issue "Run time against error"): <= 20 % per atom-step over bare LAMMPS.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path


def timed_steps(engine, steps: int) -> float:
    """Wall seconds per atom-step over ``steps`` steps."""
    start = time.perf_counter()
    engine.run(steps, chunk=steps)
    return (time.perf_counter() - start) / (steps * max(1, engine.natoms))


def measure(scene, steps: int) -> dict:
    """Run ``scene``; split its loop's time; then time hooked and bare steps on its final state."""
    from fiberdesign.run import simulate

    side: dict = {}

    def at_end(engine):
        side["atoms"] = engine.natoms
        engine.run(engine.system.hook_every * 10, chunk=engine.system.hook_every * 10)  # warm
        hooked = [timed_steps(engine, steps)]
        provider, every = engine._provider, engine.system.hook_every
        engine.command("unfix hook")  # bare LAMMPS: the same atoms, bonds, contacts and walls
        engine._needs_setup = True
        bare = timed_steps(engine, steps)
        engine.command(f"fix hook all external pf/callback {every} 1")
        engine.set_force_provider(provider)
        engine._needs_setup = True
        hooked.append(timed_steps(engine, steps))
        side.update(hooked_s_per_atom_step=sum(hooked) / 2, bare_s_per_atom_step=bare,
                    hook_cost=sum(hooked) / 2 / bare - 1)

    result = simulate(scene, on_finish=at_end, plot=False)
    t = result.metadata["timings"]
    return {"preset": scene.numerics.preset, "outcome": result.outcome, "atom_steps": result.metadata["atom_steps"],
            "wall_time_s": result.metadata["wall_time_s"], **t, **side}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="data/campaign/base.toml")
    parser.add_argument("--presets", nargs="+", default=["balanced", "accurate"])
    parser.add_argument("--injection-time", type=float, default=0.3, help="s of injection (default 0.3)")
    parser.add_argument("--steps", type=int, default=4000, help="steps of each side-by-side timing")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from fiberdesign import Scene, __version__

    base = Scene.from_toml(args.scene).replace(operation__injection_time=args.injection_time)
    rows = []
    for preset in args.presets:
        row = measure(base.replace(numerics=base.numerics.with_preset(preset)), args.steps)
        rows.append(row)
        print(f"{preset}: {row['outcome']}, {row['atom_steps']:.3g} atom-steps in {row['stepping_s']:.1f} s of "
              f"stepping: LAMMPS {row['lammps_s']:.1f} s, hook {row['hook_s']:.1f} s, injection "
              f"{row['injection_s']:.2f} s, observation {row['observation_s']:.2f} s, other {row['other_s']:.2f} s"
              f" -> overhead {row['overhead_per_atom_step']:+.1%} per atom-step over LAMMPS proper")
        print(f"  final state, {row['atoms']} atoms: hooked {row['hooked_s_per_atom_step'] * 1e9:.0f} ns, bare "
              f"{row['bare_s_per_atom_step'] * 1e9:.0f} ns per atom-step -> hook {row['hook_cost']:+.1%}")
    if args.json:
        Path(args.json).write_text(json.dumps({"fiberdesign_version": __version__, "scene": args.scene,
                                               "injection_time_s": args.injection_time, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
