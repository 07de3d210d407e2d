"""The pressure signal of fully coupled runs, as the paper's Figs. 15 and 16 read it.

Usage::

    python studies/two_way_pressure.py [--base studies/two_way_base.toml] [--rates 1 0.5] [--seeds 1 2 3]
                                       [--out out/two_way_pressure] [--workers 2]

Runs the two-way base scene at each rate (the same pumped volume: the injection
time scales as 1/rate, as in the Table 3 sweep) for each seed (a run stops
once its outcome is decided, as every run does), and plots the inlet-outlet pressure drop against time for every run
with two readings of its outcome: the fibers' (``OutcomeTracker``: held in the
plug zone) and the pressure's (``outcome.pressure_outcome``: rise then
plateau = permanent, rise, peak and fall = temporary). The paper: at 1 kg/s
the pressure rises as the fibers plug the restriction, peaks and falls as
they pass (Fig. 15a); at a lower rate it rises and stays up, a permanent
bridge (Fig. 16). Writes ``runs.csv``, ``pressure.png`` and ``study.json``;
resumable (finished run folders are not run again).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    from fiberdesign import Scene, __version__
    from fiberdesign.batch import run_all, scene_key
    from fiberdesign.provenance import script_command

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="studies/two_way_base.toml")
    parser.add_argument("--rates", type=float, nargs="+", default=[1.0, 0.5], help="kg/s")
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--out", default="out/two_way_pressure")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    import pandas as pd

    base = Scene.from_toml(args.base)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs, labels = [], []
    for rate in args.rates:
        for seed in args.seeds:
            scene = base.replace(seed=seed, operation__mass_flow_rate=rate, operation__injection_time=(
                base.operation.injection_time * base.operation.mass_flow_rate / rate))
            jobs.append((out / "runs" / scene_key(scene), scene))
            labels.append({"rate": rate})
    done = run_all(jobs, workers=args.workers, label="two-way pressure")
    rows = []
    for label, row, (folder, _) in zip(labels, done.to_dict("records"), jobs):
        record = json.loads((folder / "result.json").read_text()) if (folder / "result.json").exists() else {}
        signal = record.get("metadata", {}).get("two_way", {}).get("pressure_signal", {})
        rows.append({**label, **row, "pressure_outcome": signal.get("outcome"), "rose_at_s": signal.get("rose_at_s"),
                     "peak_kPa": (signal.get("peak_Pa") or float("nan")) / 1e3, "folder_name": folder.name})
    table = pd.DataFrame(rows)
    table.to_csv(out / "runs.csv", index=False)
    print(table[["rate", "seed", "outcome", "pressure_outcome", "time_to_bridge_s", "rose_at_s", "peak_kPa",
                 "wall_time_s"]].to_string(index=False))
    _plot(table, out, out / "pressure.png")
    (out / "study.json").write_text(json.dumps({"command": script_command(),
                                                "fiberdesign_version": __version__, "base": base.to_dict(),
                                                "rates": args.rates, "seeds": args.seeds}, indent=2))


def _plot(table, out, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    rates = sorted(table.rate.unique(), reverse=True)
    fig, axes = plt.subplots(1, len(rates), figsize=(5.5 * len(rates), 4), squeeze=False)
    for ax, rate in zip(axes[0], rates):
        for _, r in table[table.rate == rate].iterrows():
            series = out / "runs" / r.folder_name / "series.csv"
            if not series.exists():
                continue
            s = pd.read_csv(series)
            ax.plot(s.time, s.pressure_drop_Pa / 1e3, lw=1.0,
                    label=f"seed {r.seed}: fibers {r.outcome}, pressure {r.pressure_outcome}")
        ax.set_title(f"{rate:g} kg/s, two-way", fontsize=10)
        ax.set_xlabel("time from the start of injection, s")
        ax.set_ylabel("inlet - outlet pressure drop, kPa")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
