"""Cost of the surrogate's answers against one simulation, measured side by side in one run.

Usage::

    python benchmarks/answer_speed.py [--model data/bridging_model.skops] [--repeats 5]

Each command runs as a user runs it, in a fresh process (interpreter start-up,
imports, model load, answer, files): ``fiberdesign check`` (target 0.5 s) and
``fiberdesign envelope`` on a 100 x 100 grid with its PNG and CSV (target
3 s), each from the model's fast table (the default) and with ``--exact``
(the scikit-learn model). Prints medians, the table's measured error against
the model, and the ratio of each answer to the median wall time of one
simulation of the model's training runs (from the dataset beside the model).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


# As a user's shell runs them: Python writes and reuses its bytecode caches (a sandbox's
# PYTHONDONTWRITEBYTECODE=1 would recompile the project's modules in every process).
USER_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _walls(command: list[str], repeats: int) -> tuple[float, float]:
    """(first run's wall time, median of the next ``repeats``): the first fills the caches (files, bytecode,
    pint's definitions and fiberdesign's unit factors) as a user's first call does."""
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, env=USER_ENV)
    first = time.perf_counter() - start
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(command, check=True, capture_output=True, env=USER_ENV)
        times.append(time.perf_counter() - start)
    return first, statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="model file (default: the shipped one)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    import numpy as np

    from fiberdesign.surrogate.model import default_model_path
    from fiberdesign.surrogate.table import load_table, table_path

    model_path = Path(args.model) if args.model else default_model_path()
    table = load_table(table_path(model_path))
    fiberdesign = [sys.executable, "-m", "fiberdesign"]
    check = fiberdesign + ["check", "--loading", "12g/L", "--rate", "0.8kg/s", "--viscosity", "60cP",
                           "--model", str(model_path)]
    # the floor under any answer, timed in the same run: the interpreter alone, and with numpy imported
    floors = [("python (start-up only)", [sys.executable, "-c", "pass"]),
              ("python -c 'import numpy'", [sys.executable, "-c", "import numpy"])]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        env = fiberdesign + ["envelope", "--x", "loading", "--y", "rate", "--fix", "viscosity=60cP", "--n", "100",
                             "--model", str(model_path), "--out", tmp, "--overwrite"]
        for label, command, target in (("check", check, 0.5), ("check --exact", check + ["--exact"], 0.5),
                                       ("envelope 100x100", env, 3.0), ("envelope 100x100 --exact",
                                                                        env + ["--exact"], 3.0)):
            rows.append((label, *_walls(command, args.repeats), target))
        floor_rows = [(label, *_walls(command, args.repeats)) for label, command in floors]
    dataset = model_path.with_name(model_path.stem + ".dataset.csv")
    simulation = float("nan")
    if dataset.exists():
        import pandas as pd

        simulation = float(pd.read_csv(dataset).wall_time_s.dropna().median())
    print(f"model {model_path} ({table.card.get('candidate')}, {table.card.get('runs')} runs); fast table "
          f"{table.error['nodes_per_axis']} nodes per axis, largest |dP| from the model {table.error['max_abs']:.3g} "
          f"(rms {table.error['rms']:.2g}, same verdict at p = 0.5 on {100 * table.error['verdict_agreement']:.1f} % "
          f"of {table.error['probes']} points)")
    print(f"{'command (fresh process)':28s} {'first s':>8s} {'median s':>9s} {'target s':>9s} {'vs one run':>11s}")
    for label, first, seconds, target in rows:
        print(f"{label:28s} {first:8.3f} {seconds:9.3f} {target:9.1f} {simulation / seconds:10.3g}x")
    for label, first, seconds in floor_rows:
        print(f"{label:28s} {first:8.3f} {seconds:9.3f} {'(floor)':>9s}")
    print(f"one simulation (median wall time of the {table.card.get('runs')} training runs): {simulation:.1f} s")
    print(json.dumps({"check_s": rows[0][2], "check_exact_s": rows[1][2], "envelope_s": rows[2][2],
                      "envelope_exact_s": rows[3][2], "first_call_s": {row[0]: row[1] for row in rows},
                      "floor_s": {row[0]: row[2] for row in floor_rows},
                      "simulation_s": simulation,
                      "table_max_abs_error": table.error["max_abs"], "repeats": args.repeats,
                      "model": str(model_path), "numpy": np.__version__}))


if __name__ == "__main__":
    main()
