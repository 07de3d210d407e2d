"""The compiled fiberdesign/fluid fix against the Python hook and bare LAMMPS, side by side on one state.

Usage::

    python benchmarks/fix_overhead.py [--scene data/campaign/base.toml] [--preset P] [--loading 100] [--steps 2000] [--repeats 3]

Runs the scene until its outcome is decided (the calibrated zone scene forms a plug that holds its fibers, so
the state does not drain while it is timed), then on that state times, alternated
``--repeats`` times: steps with today's hook (fix external + the numba kernel), with the compiled fix, and bare
LAMMPS (no fluid forces), each per atom-step, and prints the overheads over bare. Work in progress for issue 23:
the state drains while it is timed (fibers leave through the outlet; a plug loses some), so the three paths
are timed on different atom counts; a state that keeps its atoms (a snapshot restored before each timing) is
the next step before these figures count.
"""

from __future__ import annotations

import argparse
import statistics
import time

from fiberdesign import Scene


def per_atom_step(engine, steps: int) -> float:
    engine.run(10 * engine.system.hook_every, chunk=10 * engine.system.hook_every)  # absorb the set-up
    atoms, start = engine.natoms, time.perf_counter()
    engine.run(steps, chunk=steps)
    return (time.perf_counter() - start) / (steps * max(1.0, (atoms + engine.natoms) / 2))


class Compare:
    """A run reporter that, at the run's end, times the three force paths on the final state."""

    def __init__(self, steps: int, repeats: int):
        self.steps, self.repeats, self.result = steps, repeats, {}

    def observed(self, t, row) -> None:
        pass

    def finished(self, engine) -> None:
        from fiberdesign.plugin import FluidFix

        provider = engine._provider  # noqa: SLF001 (an experiment: the engine gets an accessor when the fix lands)
        provider = getattr(provider, "provider", provider)  # the zone's wrapped one-way forces (no pull in the fix yet)
        engine.set_force_provider(provider)
        times = {"hook": [], "fix": [], "bare": []}
        fix = None
        self.atoms_before = engine.natoms
        for _ in range(self.repeats):
            times["hook"].append(per_atom_step(engine, self.steps))
            with engine.bare():
                times["bare"].append(per_atom_step(engine, self.steps))
                if fix is None:
                    fix = FluidFix(engine._lmp, fix_id="fluid", every=engine.system.hook_every)  # noqa: SLF001
                    fix.set_field(provider.compiled_jet)
                    fix.set_terms(provider.terms)
                else:
                    engine.command(f"fix fluid all fiberdesign/fluid every {engine.system.hook_every}")
                    fix.set_field(provider.compiled_jet)
                    fix.set_terms(provider.terms)
                times["fix"].append(per_atom_step(engine, self.steps))
                engine.command("unfix fluid")
        self.result = {k: statistics.median(v) for k, v in times.items()}
        self.result["atoms"] = (self.atoms_before, engine.natoms)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="data/campaign/base.toml", help="scene TOML")
    parser.add_argument("--preset", choices=["accurate", "balanced", "fast"], help="numerics preset")
    parser.add_argument("--loading", type=float, default=100.0, help="g/L: many fibers in the pipe at once")
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from fiberdesign.run import simulate

    scene = Scene.from_toml(args.scene).replace(operation__fiber_loading=args.loading)
    if args.preset:
        scene = scene.replace(numerics=scene.numerics.with_preset(args.preset))
    print(f"preset {scene.numerics.preset}: the fluid forces every {scene.numerics.drag_interval} steps")
    compare = Compare(args.steps, args.repeats)
    result = simulate(scene, plot=False, reporters=[compare])
    print(f"run: {result.summary()}")
    if compare.result["atoms"][0] < 10 * scene.fiber.spheres:  # no plug held: time at the busiest moment instead
        series = result.series
        busiest = float(series.time[series.fibers_present.idxmax()])
        compare = Compare(max(100, args.steps // 10), args.repeats)
        simulate(scene, plot=False, max_time=busiest, early_stop=False, reporters=[compare])
        print(f"no plug held: timed at {busiest:.3f} s, the most fibers present, in {compare.steps}-step runs")
    r = compare.result
    print(f"{r['atoms'][0]} -> {r['atoms'][1]} atoms while timed, {compare.steps} steps x {args.repeats}, medians per "
          "atom-step:")
    for key in ("bare", "hook", "fix"):
        print(f"  {key:5s} {r[key] * 1e9:8.1f} ns   over bare: {r[key] / r['bare'] - 1:+.1%}")


if __name__ == "__main__":
    main()
