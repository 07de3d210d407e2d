"""Cost of removing the fibers that left every 10 steps against every 100 (fiberdesign.run.SINK_EVERY).

Usage::

    python benchmarks/sink_interval.py [--scene data/campaign/runs/8d0cec50fbc6/scene.toml] [--time 0.3]
        [--repeats 2] [--json FILE]

Every removal (LAMMPS ``fix evaporate``) forces a neighbor-list rebuild, whether a fiber left or not. The
same scene is run for ``--time`` simulated seconds with each interval, alternately (A B A B ...) in this one
process, so that a machine busy with other work slows both alike; LAMMPS's own timers (``run ... post
yes``) give the neighbor-list builds and the time in Neigh. Prints, per interval, the median stepping time,
the LAMMPS time, the time in Neigh, the builds, and the ratio of the stepping times; the fibers injected and
passed show that the run is the same job.
"""

from __future__ import annotations

import argparse
import json
import re
import tempfile
import time
import warnings
from pathlib import Path

INTERVALS = (10, 100)


def timed_run(scene, seconds: float, interval: int) -> dict:
    """One run of ``scene`` for ``seconds`` with fibers removed every ``interval`` steps, with LAMMPS's split."""
    import fiberdesign.run as run_module
    from fiberdesign import engine as engine_module

    command = engine_module.Engine.command

    def with_timers(self, text, *args, **kwargs):  # LAMMPS prints its split only with "post yes"
        return command(self, text.replace("post no", "post yes") if text.startswith("run ") else text,
                       *args, **kwargs)

    saved = run_module.SINK_EVERY
    run_module.SINK_EVERY, engine_module.Engine.command = interval, with_timers
    try:
        with tempfile.TemporaryDirectory() as folder, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            start = time.perf_counter()
            result = run_module.simulate(scene, Path(folder) / "run", max_time=seconds, plot=False,
                                         early_stop=False)
            wall = time.perf_counter() - start
            log = (Path(folder) / "run" / "log.lammps").read_text()
    finally:
        run_module.SINK_EVERY, engine_module.Engine.command = saved, command
    neigh = sum(float(m) for m in re.findall(r"^Neigh\s*\|[^|]*\|\s*([\d.e+-]+)", log, re.M))
    builds = re.findall(r"Neighbor list builds = (\d+)", log)  # cumulative over the run's run commands
    timings = result.metadata["timings"]
    return {"interval": interval, "wall_s": wall, "stepping_s": timings["stepping_s"],
            "lammps_s": timings["lammps_s"], "neigh_s": neigh, "builds": int(builds[-1]) if builds else 0,
            "fibers_injected": result.metadata["fibers_injected"], "fibers_passed": result.metadata["fibers_passed"]}


def main() -> None:
    import numpy as np

    from fiberdesign import Scene, __version__
    from fiberdesign.provenance import script_command

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="data/campaign/runs/8d0cec50fbc6/scene.toml",
                        help="a scene (default: a shipped campaign run, 3.3 g/L at 0.18 kg/s: an open pipe)")
    parser.add_argument("--time", type=float, default=0.3, help="simulated seconds per run (default 0.3)")
    parser.add_argument("--repeats", type=int, default=2, help="runs per interval, alternated (default 2)")
    parser.add_argument("--json", help="write the rows and the ratio here")
    args = parser.parse_args()
    scene = Scene.from_toml(args.scene)
    rows = [timed_run(scene, args.time, interval) for _ in range(args.repeats) for interval in INTERVALS]
    print(f"{args.scene}: {args.time:g} s simulated per run, {args.repeats} runs per interval, alternated")
    print(f"{'every':>6} {'stepping s':>11} {'LAMMPS s':>9} {'Neigh s':>8} {'builds':>7} {'injected':>9} {'passed':>7}")
    for row in rows:
        print(f"{row['interval']:>6} {row['stepping_s']:>11.2f} {row['lammps_s']:>9.2f} {row['neigh_s']:>8.2f} "
              f"{row['builds']:>7} {row['fibers_injected']:>9} {row['fibers_passed']:>7}")
    median = {k: float(np.median([r["stepping_s"] for r in rows if r["interval"] == k])) for k in INTERVALS}
    ratio = median[INTERVALS[0]] / median[INTERVALS[1]]
    print(f"median stepping time, every {INTERVALS[0]} / every {INTERVALS[1]} steps: {ratio:.2f}x")
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps({
            "command": script_command(),
            "fiberdesign_version": __version__, "scene": args.scene, "time_s": args.time, "rows": rows,
            "stepping_ratio": ratio}, indent=2))


if __name__ == "__main__":
    main()
