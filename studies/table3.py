"""The paper's Table 3 trends from one-way bridging runs: a sweep one factor at a time.

Usage::

    python studies/table3.py --base base.toml --out out/table3 [--seeds 4] [--workers 2]

From a base scene, each factor is moved down and up by the given ratios
(fiber loading, Young's modulus, cohesion, mass flow rate, viscosity) and each
scene runs with several seeds; the bridging tendency of a level is the
fraction of its seeds whose outcome is temporary or permanent; a tie is broken by
the plugs per 1000 injected fibers (bridged runs over the fibers injected until
each run bridged or ended). The flow
rate moves at a fixed pumped volume (the injection time scales as 1/rate), so
that every rate level receives the same fibers; the other factors keep the
injection time. The paper
(Table 3): bridging rises with loading, stiffness and cohesion and falls with
rate and viscosity. Writes ``runs.csv`` (one row per run), ``trends.csv`` (one
row per factor: fractions low / base / high, and whether the trend has the
paper's sign) and ``trends.png``. Resumable: a run whose folder holds a
result is not run again; a run that fails is recorded with its reason.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

# factor: (scene field, low multiplier, high multiplier, paper's sign of d(bridging)/d(factor))
FACTORS = {
    "fiber loading": ("operation__fiber_loading", 0.5, 2.0, +1),
    "fiber stiffness": ("fiber__youngs_modulus", 0.25, 2.0, +1),  # stiffer costs time: dt ~ E^(-1/2)
    "cohesion": ("fiber__cohesion", None, None, +1),  # off (base) against --cohesion J/m² (high)
    "flow rate": ("operation__mass_flow_rate", 0.5, 2.0, -1),
    "viscosity": ("fluid__viscosity", 0.2, 5.0, -1),
}


def trend_table(runs):
    """One row per factor from one row per run (columns factor, level, outcome, fibers_before_bridging):
    fraction of seeds that bridge and plugs per 1000 fibers at low / base / high, and the sign check."""
    import pandas as pd

    ok = runs[runs.outcome != "failed"]
    bridged = ok.assign(bridged=ok.outcome.isin(["temporary", "permanent"]))
    groups = bridged.groupby(["factor", "level"])
    fraction = groups.bridged.mean()
    # plugs per 1000 injected fibers: bridged runs over the fibers that had entered until each run
    # bridged or ended (maximum-likelihood rate of a constant per-fiber chance; uses the time to bridge)
    hazard = 1000 * groups.bridged.sum() / groups.fibers_before_bridging.sum()
    trends = []
    for factor, (_, low, high, sign) in FACTORS.items():
        def level(series, name):
            no_low = factor == "cohesion" and name == "low"  # off is the base
            key = ("base", "base") if name == "base" or no_low else (factor, name)
            return float(series.get(key, float("nan")))  # NaN: every run of the level failed

        lo, base_value, hi = level(fraction, "low"), level(fraction, "base"), level(fraction, "high")
        h_lo, h_base, h_hi = level(hazard, "low"), level(hazard, "base"), level(hazard, "high")
        slope = hi - lo if hi != lo else h_hi - h_lo  # the fraction decides; the hazard breaks a tie
        trends.append({"factor": factor, "low": lo, "base": base_value, "high": hi,
                       "plugs_per_1000_fibers_low": h_lo, "plugs_per_1000_fibers_base": h_base,
                       "plugs_per_1000_fibers_high": h_hi, "paper_sign": sign,
                       "agrees": bool(slope * sign > 0), "flat": bool(slope == 0)})
    return pd.DataFrame(trends)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", required=True, help="base scene TOML")
    parser.add_argument("--out", default="out/table3")
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cohesion", type=float, default=20.0, help="J/m², work of adhesion of the sticky level")
    parser.add_argument("--runs", help="folder of run folders, named by scene (default OUT/runs); studies that "
                        "share it share the runs they have in common")
    args = parser.parse_args()
    import pandas as pd

    from fiberdesign import Scene
    from fiberdesign.batch import run_all, scene_key

    base = Scene.from_toml(args.base)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs_dir = Path(args.runs) if args.runs else out / "runs"
    levels = [("base", "base", None, None)]
    for factor, (field, low, high, _) in FACTORS.items():
        part, name = field.split("__")
        current = getattr(getattr(base, part), name)
        if factor == "cohesion":
            levels.append((factor, "high", field, args.cohesion))
        else:
            levels += [(factor, "low", field, current * low), (factor, "high", field, current * high)]
    jobs, labels = [], []
    for factor, level, field, value in levels:
        changes = {field: value} if field else {}
        if field == "operation__mass_flow_rate":  # same pumped volume, hence the same fibers
            changes["operation__injection_time"] = (base.operation.injection_time
                                                    * base.operation.mass_flow_rate / value)
        for seed in range(1, args.seeds + 1):
            scene = base.replace(seed=seed, **changes)
            jobs.append((runs_dir / scene_key(scene), scene))
            labels.append({"factor": factor, "level": level, "field": field, "value": value})
    done = run_all(jobs, workers=args.workers, label="Table 3 sweep")
    rows = [{**label, **row} for label, row in zip(labels, done.to_dict("records"))]
    runs = pd.DataFrame(rows).sort_values(["factor", "level", "seed"])
    runs.to_csv(out / "runs.csv", index=False)
    table = trend_table(runs)
    table.to_csv(out / "trends.csv", index=False)
    print(table.to_string(index=False))
    failed = runs[runs.outcome == "failed"]
    if len(failed):
        print(f"{len(failed)} run(s) failed; reasons in runs.csv")
    _plot(table, out / "trends.png")
    from fiberdesign import __version__

    (out / "sweep.json").write_text(json.dumps({"command": " ".join(["python", *sys.argv]),
                                                "fiberdesign_version": __version__,
                                                "base": base.to_dict(), "seeds": args.seeds,
                                                "factors": {k: list(v) for k, v in FACTORS.items()},
                                                "cohesion_high": args.cohesion}, indent=2))


def _plot(table, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4))
    x = range(len(table))
    ax.bar([i - 0.2 for i in x], table["low"], width=0.2, label="low")
    ax.bar(list(x), table["base"], width=0.2, label="base")
    ax.bar([i + 0.2 for i in x], table["high"], width=0.2, label="high")
    ax.set_xticks(list(x), [f"{f}\n(paper: {'+' if s > 0 else '-'})" for f, s in zip(table.factor, table.paper_sign)])
    ax.set_ylabel("fraction of seeds that bridge")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
