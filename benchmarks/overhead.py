"""Cost of a full bridging run per atom-step against bare LAMMPS with the same atoms, bonds and walls.

Usage::

    python benchmarks/overhead.py [--scene data/campaign/base.toml] [--presets accurate balanced fast]
        [--injection-time 1] [--loading 30] [--steps 4000] [--json FILE]

For each preset, one bridging run of the scene (fiberdesign.simulate, early stop as usual) is timed
in two ways, in this one process on this machine:

1. **Within the run**: the stepping loop's wall time is split into LAMMPS proper (inside ``run``
   commands, less the force provider), the force provider (the hook: drag, flow interpolation,
   flocculation zone), injection, observation (gathers, observers, the outcome) and the rest (sinks,
   stability guard). Overhead = (loop - LAMMPS proper) / LAMMPS proper: what the run pays per
   atom-step beyond LAMMPS.
2. **Side by side on one state**: the run's final state when a plug held 10 fibers or more,
   else the same scene run again to the time it had the most fibers in the pipe (there, timings of
   ``--steps`` / 20 steps, five times, as the fibers flow out); on its atoms, bonds and walls, ``--steps`` steps with the hook plugged, then the same number with
   ``fix external`` removed (bare LAMMPS), then with the hook again; hook cost = median hooked / bare
   - 1. This also counts what the Python timer in (1) cannot see: LAMMPS calling into Python for
   ``fix external``. The compiled ``fiberdesign/fluid`` fix (issue 23) is timed in the same rotation
   (hook, fix, bare, three times): fix cost = median fix / bare - 1.
3. **LAMMPS's own split** of bare steps on that state (Pair, Bond, Neigh, Comm, Modify, ...): where a
   cheaper bond model or contact model would save.

Targets: <= 20 % per atom-step over bare LAMMPS (issue "Run time against error"); <= 10 % for every
preset with the compiled fix (issue 23).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path


def timed_steps(engine, steps: int) -> dict:
    """One ``run`` of ``steps`` steps, after ten hook intervals that absorb any set-up: its wall seconds per
    atom-step (``s``), LAMMPS's own seconds per atom-step in its Modify and Neigh sections (``modify``: the
    fixes, the fluid forces' among them; ``neigh``), and its neighbour-list builds (``builds``: a plug that
    moves under the forces rebuilds more often than one at rest)."""
    warm = 10 * engine.system.hook_every
    engine.run(warm, chunk=warm)
    atoms = engine.natoms
    start = time.perf_counter()
    engine.command(f"run {steps} pre no post yes")  # the set-up was the warm steps'
    seconds = time.perf_counter() - start
    engine.flush_log()
    sections = parse_timing_table(Path(engine.log_path).read_text(errors="replace"), column=2)
    atom_steps = steps * max(1.0, (atoms + engine.natoms) / 2)
    return {"s": seconds / atom_steps, "modify": sections["modify"] / atom_steps,
            "neigh": sections["neigh"] / atom_steps, "builds": engine.neighbor_builds}


def parse_timing_table(text: str, column: int = 5) -> dict:
    """Section -> a column of the last "MPI task timing breakdown" of a LAMMPS log: %total (``column`` 5, the
    default) or the mean seconds over the ranks (2)."""
    out = {}
    for line in text.split("MPI task timing breakdown:")[-1].splitlines()[3:12]:
        cells = [c.strip() for c in line.split("|")]
        if len(cells) == 6 and cells[0]:
            out[cells[0].lower()] = float(cells[column])
    return out


def lammps_breakdown(engine, steps: int) -> dict:
    """LAMMPS's own split of ``steps`` steps (its timing table, ``post yes``): percent of the time in each
    section (Pair: contacts and cohesion; Bond: the bpm/rotational bonds; Neigh; Comm; Modify: the fixes,
    walls and integration; Output; Other)."""
    engine.command(f"run {steps} post yes")
    engine.flush_log()
    return parse_timing_table(Path(engine.log_path).read_text(errors="replace"))


def side_by_side(engine, steps: int, repeats: int = 3, paths=("hook", "fix")) -> dict:
    """Steps with the fluid forces from each of ``paths`` (the Python hook, the compiled fix) and bare
    (``fix external`` removed), alternated ``repeats`` times on the engine's state.

    ``{path}_cost`` is the whole difference per atom-step over bare; ``{path}_own_cost`` only the time LAMMPS
    spends in its Modify section beyond bare's (where the fluid forces are computed and added), over bare's
    whole time: the first also charges the forces for what they make the plug do (it moves and rebuilds its
    neighbour lists, ``{path}_builds_per_1000_steps``, where bare it rests). Each is the median over the
    rounds of the round's own figure (a path against the bare timing of its own round, minutes apart at most),
    so that a slow spell of the machine, which lasts longer than a round, cancels."""
    import statistics

    rotation = (*paths, "bare")
    timings, atoms = {path: [] for path in rotation}, engine.natoms
    for _ in range(repeats):
        for path in rotation:
            if path == "bare":
                with engine.bare():  # bare LAMMPS: the same atoms, bonds, contacts and walls
                    timings[path].append(timed_steps(engine, steps))
            else:
                engine.use_forces(path)
                timings[path].append(timed_steps(engine, steps))

    def median(path, key):
        return statistics.median(t[key] for t in timings[path])

    def paired(path, figure):  # the median over the rounds of figure(the path's timing, its round's bare timing)
        return statistics.median(figure(mine, bare) for mine, bare in zip(timings[path], timings["bare"]))

    with engine.bare():
        split = lammps_breakdown(engine, steps)  # bare LAMMPS's own sections
    out = {"lammps_percent": split, "atoms": atoms, "atoms_after": engine.natoms, "steps": steps,
           "bare_s_per_atom_step": median("bare", "s"),
           "bare_builds_per_1000_steps": 1000 * median("bare", "builds") / steps, "timings": timings}
    for path in paths:
        name = "hooked" if path == "hook" else path
        out[f"{name}_s_per_atom_step"] = median(path, "s")
        out[f"{path}_cost"] = paired(path, lambda mine, bare: mine["s"] / bare["s"] - 1)
        out[f"{path}_own_cost"] = paired(path, lambda mine, bare: (mine["modify"] - bare["modify"]) / bare["s"])
        out[f"{path}_builds_per_1000_steps"] = 1000 * median(path, "builds") / steps
    return out


class AtTheEnd:
    """A run reporter that times hooked and bare steps on the run's final state (:func:`side_by_side`) into
    ``side`` when ``wanted(engine)`` (a plug that held keeps its fibers: time on them)."""

    def __init__(self, side: dict, steps: int, wanted, state: str, repeats: int = 3):
        self.side, self.steps, self.wanted, self.state, self.repeats = side, steps, wanted, state, repeats

    def observed(self, t, row) -> None:
        pass

    def finished(self, engine) -> None:
        if self.wanted(engine):
            self.side.update(side_by_side(engine, self.steps, repeats=self.repeats), state=self.state)


def measure(scene, steps: int, repeats: int = 3) -> dict:
    """Run ``scene``; split its loop's time; then time hooked and bare steps on a state half-way through."""
    from fiberdesign.run import simulate

    side: dict = {}
    result = simulate(scene, plot=False, reporters=[AtTheEnd(side, steps, lambda engine: engine.natoms >= 10 *
                                                             scene.fiber.spheres, "the run's end", repeats)])
    if not side:  # no plug held: time on the state with the most fibers in the pipe instead, in short
        series = result.series  # timings, as its fibers keep flowing out
        busiest = float(series.time[series.fibers_present.idxmax()])
        short = max(100, steps // 20)
        simulate(scene, max_time=busiest, early_stop=False, plot=False,
                 reporters=[AtTheEnd(side, short, lambda engine: True, f"at {busiest:.3f} s, the most fibers "
                                     "present", repeats=5)])
    t = result.metadata["timings"]
    return {"preset": scene.numerics.preset, "outcome": result.outcome, "atom_steps": result.metadata["atom_steps"],
            "wall_time_s": result.metadata["wall_time_s"], **t, **side}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="data/campaign/base.toml")
    parser.add_argument("--presets", nargs="+", default=["accurate", "balanced", "fast"])
    parser.add_argument("--injection-time", type=float, default=1.0, help="s of injection (default 1)")
    parser.add_argument("--steps", type=int, default=4000, help="steps of each side-by-side timing")
    parser.add_argument("--repeats", type=int, default=3, help="rounds of the side-by-side rotation (default 3)")
    parser.add_argument("--loading", type=float, help="g/L of fiber instead of the scene's (a loading that plugs "
                        "leaves a held plug to time on, which does not drain while timed)")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from fiberdesign import Scene, __version__
    from fiberdesign.provenance import script_command

    base = Scene.from_toml(args.scene).replace(operation__injection_time=args.injection_time)
    if args.loading is not None:
        base = base.replace(operation__fiber_loading=args.loading)
    from fiberdesign.run import simulate

    simulate(base, max_time=0.02, early_stop=False, plot=False)  # compiles the kernels, so that no run times it
    rows = []
    for preset in args.presets:
        row = measure(base.replace(numerics=base.numerics.with_preset(preset)), args.steps, args.repeats)
        rows.append(row)
        print(f"{preset}: {row['outcome']}, {row['atom_steps']:.3g} atom-steps in {row['stepping_s']:.1f} s of "
              f"stepping: LAMMPS {row['lammps_s']:.1f} s, hook {row['hook_s']:.1f} s, injection "
              f"{row['injection_s']:.2f} s, observation {row['observation_s']:.2f} s, other {row['other_s']:.2f} s"
              f" -> overhead {row['overhead_per_atom_step']:+.1%} per atom-step over LAMMPS proper")
        print(f"  {row['state']}, {row['atoms']} atoms ({row['atoms_after']} after), {row['steps']} steps a timing: "
              f"hooked {row['hooked_s_per_atom_step'] * 1e9:.0f} ns, fix {row['fix_s_per_atom_step'] * 1e9:.0f} ns, "
              f"bare {row['bare_s_per_atom_step'] * 1e9:.0f} ns per atom-step -> hook {row['hook_cost']:+.1%}, "
              f"fix {row['fix_cost']:+.1%}; in LAMMPS's Modify section alone: hook {row['hook_own_cost']:+.1%}, fix "
              f"{row['fix_own_cost']:+.1%}; neighbour-list builds per 1000 steps: hooked "
              f"{row['hook_builds_per_1000_steps']:.3g}, fix {row['fix_builds_per_1000_steps']:.3g}, bare "
              f"{row['bare_builds_per_1000_steps']:.3g}")
        print("  bare LAMMPS's own split: " + ", ".join(f"{k} {v:.1f} %" for k, v in row["lammps_percent"].items()))
    if args.json:
        Path(args.json).write_text(json.dumps({"command": script_command(),
                                               "fiberdesign_version": __version__, "scene": args.scene,
                                               "loading_g_per_L": base.operation.fiber_loading,
                                               "injection_time_s": args.injection_time, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
