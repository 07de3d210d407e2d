"""When does a fluid force held for several steps pump the fibers' fastest mode? (fiberdesign.timestep)

Usage::

    python benchmarks/held_drag.py [--out benchmarks/results/held_drag]
        [--scene data/campaign/runs/1e9023292632/scene.toml] [--no-runs]

The fluid forces are evaluated every ``Numerics.drag_interval`` = N steps and held in between. A drag
-b v held for T = N dt lags the motion by a phase omega T on a mode of angular frequency omega; on the
fastest mode of the step's limit (omega_max = 2 / dt_crit) that phase is
:func:`fiberdesign.timestep.held_force_phase` = 2 N dt / dt_crit.

1. **The mechanism, on a model.** A harmonic oscillator x'' = -omega² x - b v(t_k), integrated by velocity
   Verlet (LAMMPS's) with the drag sampled every N steps and held (``fix external pf/callback N 1``), for
   several b / omega: its energy growth rate against the phase. A growth above zero means the held drag
   pumps the mode. The smallest phase where it does, over the drags tried, is the onset that
   :data:`fiberdesign.timestep.HELD_FORCE_RESONANCE` records.
2. **A real run.** The campaign scene whose rerun tore a fiber in the relabel (``--scene``: 62 J/m²
   cohesion, 0.96 kg/s, 31 cP, the ``balanced`` numerics: safety 0.3, drag every 5 steps, phase 3.0) is
   run to the end of its injection at other numerics, one run after the other in this process: the drag
   every 3 and every step, and safety 0.15 and 0.45 with the drag every 5 steps. Printed per setting: the
   phase, the outcome or the failure with its step, and the CPU time.

Writes ``results.csv`` (the runs), ``oscillator.csv`` (the growth rates), ``held_drag.png`` and
``summary.json`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

PHASES = np.round(np.arange(0.2, 5.01, 0.1), 2)
DRAGS = (0.01, 0.05, 0.2)  # b / omega: the drag's damping rate per radian of the mode
SETTINGS = ((0.3, 5), (0.3, 3), (0.3, 1), (0.15, 5), (0.45, 5))  # (timestep_safety, drag_interval)


def oscillator_growth(phase: float, every: int = 5, drag: float = 0.05, periods: int = 400) -> float:
    """Energy growth rate over omega of x'' = -omega² x - b v(t_k) under velocity Verlet, the drag
    b = ``drag`` x omega sampled every ``every`` steps and held, ``phase`` = omega x every x dt (rad);
    negative: damped, positive: the held drag pumps the mode."""
    omega, step = 1.0, phase / every
    x, v = 1.0, 0.0
    held = 0.0
    acceleration = -omega**2 * x
    steps = int(periods * 2 * np.pi / step)
    for i in range(steps):
        if i % every == 0:
            held = -drag * omega * v
        v_half = v + 0.5 * step * acceleration
        x += step * v_half
        acceleration = -omega**2 * x + held
        v = v_half + 0.5 * step * acceleration
    energy = 0.5 * (v * v + omega**2 * x * x)
    return float(np.log(energy / 0.5) / (steps * step))


def onset(table) -> float:
    """The smallest phase at which any drag's energy grows."""
    growing = table[table.growth_rate > 0]
    return float(growing.phase.min()) if len(growing) else float("nan")


def scene_run(scene, safety: float, every: int) -> dict:
    """The scene to the end of its injection at ``safety`` and drag every ``every`` steps."""
    from fiberdesign.errors import SimulationUnstable
    from fiberdesign.run import simulate
    from fiberdesign.timestep import held_force_phase, limits_for_scene

    scene = scene.replace(numerics__timestep_safety=safety, numerics__drag_interval=every)
    phase = held_force_phase(safety, 1.0, every)  # dt / dt_crit is the safety
    row = {"timestep_safety": safety, "drag_interval": every, "held_force_phase_rad": phase,
           "critical_step_s": limits_for_scene(scene).critical}
    start = time.process_time()
    with tempfile.TemporaryDirectory() as folder, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            result = simulate(scene, Path(folder) / "run", early_stop=False, plot=False,
                              max_time=scene.operation.injection_time)
            row.update(outcome=result.outcome, simulated_s=result.metadata["simulated_time_s"], failed="")
        except SimulationUnstable as err:
            row.update(outcome="failed", simulated_s=float("nan"), failed=f"step {err.step}: {err.cause}")
    row["cpu_s"] = time.process_time() - start
    return row


def plot(oscillator, runs, path: Path, resonance: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for drag, group in oscillator.groupby("drag"):
        ax.plot(group.phase, group.growth_rate / drag, label=f"oscillator, b/ω = {drag:g}")
    ax.axhline(0, color="k", lw=0.8)
    ax.axvline(resonance, color="0.4", ls=":", label=f"onset {resonance:g} rad (HELD_FORCE_RESONANCE)")
    if runs is not None:
        for failed, marker, label in ((False, "o", "scene ran to the end"), (True, "X", "scene tore a fiber")):
            sel = (runs.outcome == "failed") == failed
            ax.scatter(runs.held_force_phase_rad[sel], np.full(sel.sum(), -0.9), marker=marker, s=70,
                       c="k", label=label, zorder=5)
    ax.set_xlabel("phase of the held drag on the fastest mode, ω_max N dt (rad)")
    ax.set_ylabel("energy growth rate / b (the held drag's own rate)")
    ax.set_title("A drag held for N steps: damping below the onset, pumping above", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    import pandas as pd

    from fiberdesign import __version__
    from fiberdesign.provenance import script_command
    from fiberdesign.scene import Scene
    from fiberdesign.timestep import HELD_FORCE_RESONANCE

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results/held_drag")
    parser.add_argument("--scene", default="data/campaign/runs/1e9023292632/scene.toml")
    parser.add_argument("--no-runs", action="store_true", help="the oscillator only")
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    oscillator = pd.DataFrame([{"phase": phase, "drag": drag, "growth_rate": oscillator_growth(phase, drag=drag)}
                               for drag in DRAGS for phase in PHASES])
    oscillator.to_csv(out / "oscillator.csv", index=False)
    found = onset(oscillator)
    print(f"oscillator (drag every 5 steps, b/ω {', '.join(map(str, DRAGS))}): the energy grows from "
          f"{found:g} rad (HELD_FORCE_RESONANCE = {HELD_FORCE_RESONANCE:g})")
    runs = None
    if not args.no_runs:
        scene = Scene.from_toml(args.scene)
        rows = []
        for safety, every in SETTINGS:
            rows.append(scene_run(scene, safety, every))
            r = rows[-1]
            print(f"safety {safety:g}, drag every {every}: phase {r['held_force_phase_rad']:.2g} rad: "
                  f"{r['outcome']}{' (' + r['failed'][:90] + ')' if r['failed'] else ''}, {r['cpu_s']:.0f} s CPU",
                  flush=True)
        runs = pd.DataFrame(rows)
        runs.to_csv(out / "results.csv", index=False)
    plot(oscillator, runs, out / "held_drag.png", HELD_FORCE_RESONANCE)
    (out / "summary.json").write_text(json.dumps({
        "command": script_command(),
        "fiberdesign_version": __version__, "scene": args.scene, "oscillator_onset_rad": found,
        "held_force_resonance_rad": HELD_FORCE_RESONANCE, "drags": DRAGS,
        "runs": None if runs is None else runs.to_dict("records")}, indent=2))


if __name__ == "__main__":
    main()
