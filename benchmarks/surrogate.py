"""Cost of the surrogate's answers against one simulation, measured side by side.

Usage::

    python benchmarks/surrogate.py [--model data/bridging_model.skops] [--repeats 5]

Prints the wall time of ``fiberdesign check`` as a user runs it (a fresh
process: interpreter start-up, imports, model load, answer; targets 0.5 s),
of a 100 x 100 envelope in a warm process (target 3 s, including its PNG),
and the ratio of each to the median wall time of one simulation of the
model's training runs (from its card's dataset).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", help="model file (default: the shipped one)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    import pandas as pd

    from surrogate.envelope import envelope, plot_envelope
    from surrogate.model import default_model_path, resolve_model

    model_path = Path(args.model) if args.model else default_model_path()
    model = resolve_model(model_path)
    check = [sys.executable, "-m", "fiberdesign", "check", "--loading", "12g/L", "--rate", "0.8kg/s",
             "--viscosity", "60cP", "--model", str(model_path)]
    subprocess.run(check, check=True, capture_output=True)  # warm the file cache once
    check_times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        subprocess.run(check, check=True, capture_output=True)
        check_times.append(time.perf_counter() - start)
    envelope_times = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeats):
            start = time.perf_counter()
            env = envelope(model, "loading", "rate", {"viscosity": 0.06, "stiffness": 3.7e6}, n=100)
            plot_envelope(env, Path(tmp) / "envelope.png", runs=model.runs_table)
            envelope_times.append(time.perf_counter() - start)
    dataset = model_path.with_suffix("").with_name(model_path.stem + ".dataset.csv")
    simulation = float("nan")
    if dataset.exists():
        runs = pd.read_csv(dataset)
        simulation = float(runs.wall_time_s.dropna().median())
    c, e = statistics.median(check_times), statistics.median(envelope_times)
    print(f"model {model_path} ({model.card.get('candidate')}, {model.card.get('runs')} runs)")
    print(f"fiberdesign check, fresh process: median {c:.3f} s over {args.repeats} (target 0.5 s)")
    print(f"100 x 100 envelope with its PNG, warm: median {e:.3f} s over {args.repeats} (target 3 s)")
    print(f"one simulation (median of the training runs): {simulation:.1f} s -> check is {simulation / c:.0f}x "
          f"faster, an envelope of 10^4 points {simulation / e:.0f}x faster than one run")


if __name__ == "__main__":
    main()
