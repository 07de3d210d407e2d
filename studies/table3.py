"""The paper's Table 3 trends from one-way bridging runs: a sweep one factor at a time.

Usage::

    python studies/table3.py --base base.toml --out out/table3 [--seeds 4] [--workers 2]

From a base scene, each factor is moved down and up by the given ratios
(fiber loading, Young's modulus, cohesion, mass flow rate, viscosity) and each
scene runs with several seeds; the bridging tendency of a level is the
fraction of its seeds that end with a permanent plug; a trend counts as shown
only when Fisher's exact test of low against high is significant
(:func:`trend_table`). The flow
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

# factor: (scene field, low multiplier, high multiplier, paper's sign of d(bridging)/d(factor))
FACTORS = {
    "fiber loading": ("operation__fiber_loading", 0.5, 2.0, +1),
    "fiber stiffness": ("fiber__youngs_modulus", 0.25, 2.0, +1),  # stiffer costs time: dt ~ E^(-1/2)
    "cohesion": ("fiber__cohesion", None, None, +1),  # off (base) against --cohesion J/m² (high)
    "flow rate": ("operation__mass_flow_rate", 0.5, 2.0, -1),
    "viscosity": ("fluid__viscosity", 0.2, 5.0, -1),
}


SIGNIFICANCE = 0.05  # two-sided test level for a trend to count as shown


def trend_table(runs):
    """One row per factor from one row per run (columns factor, level, outcome, fibers_before_bridging).

    The bridging tendency of a level is the fraction of its seeds that end with a permanent plug, the
    plug that holds while fibers keep arriving and so diverts the acid (the paper's "bridging" in
    Fig. 14). The test of low against high is Fisher's exact test (two-sided) on those runs, one rule
    for every factor. ``verdict``: "agrees" or "opposes" the paper's sign at p < SIGNIFICANCE, else
    "not resolved". Also given per level, for information: the fraction with any plug (temporary or
    permanent) and the plugs per 1000 fibers injected before the first plug.
    """
    import pandas as pd
    from scipy.stats import fisher_exact

    from fiberdesign.outcome import FORMED_PLUG

    ok = runs[runs.outcome != "failed"]
    flagged = ok.assign(plugged=ok.outcome.isin(FORMED_PLUG), permanent=ok.outcome == "permanent")
    groups = flagged.groupby(["factor", "level"])
    plugged, runs_n, exposure = groups.plugged.sum(), groups.plugged.size(), groups.fibers_before_bridging.sum()
    permanent = groups.permanent.sum()
    trends = []
    for factor, (_, low, high, sign) in FACTORS.items():
        if (factor, "high") not in runs_n.index:
            continue  # not swept

        def key(name):
            no_low = factor == "cohesion" and name == "low"  # off is the base
            return ("base", "base") if name == "base" or no_low else (factor, name)

        row = {"factor": factor, "paper_sign": sign}
        for name in ("low", "base", "high"):
            k = key(name)
            n = int(runs_n.get(k, 0))  # 0: every run of the level failed
            row[name] = permanent[k] / n if n else float("nan")
            row[f"runs_{name}"] = n
            row[f"permanent_runs_{name}"] = int(permanent[k]) if n else 0
            row[f"any_plug_{name}"] = plugged[k] / n if n else float("nan")
            row[f"plugs_per_1000_fibers_{name}"] = 1000 * plugged[k] / exposure[k] if n else float("nan")
        if row["runs_low"] and row["runs_high"]:
            hi, lo = (row["permanent_runs_high"], row["runs_high"]), (row["permanent_runs_low"], row["runs_low"])
            p_value = fisher_exact([[hi[0], hi[1] - hi[0]], [lo[0], lo[1] - lo[0]]]).pvalue
            slope = row["high"] - row["low"]
        else:
            slope, p_value = float("nan"), float("nan")
        row["p_value"] = p_value
        row["verdict"] = ("not resolved" if not p_value < SIGNIFICANCE
                          else "agrees" if slope * sign > 0 else "opposes")
        trends.append(row)
    return pd.DataFrame(trends)


def main() -> None:
    from fiberdesign.batch import add_study_arguments, open_study, run_all, scene_key

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(parser, "out/table3", seeds=4)
    parser.add_argument("--factors", nargs="+", choices=list(FACTORS), default=list(FACTORS),
                        help="factors to move (default: all five)")
    parser.add_argument("--cohesion", type=float, default=20.0, help="J/m², work of adhesion of the sticky level")
    args = parser.parse_args()
    import pandas as pd

    base, out, runs_dir = open_study(args)
    levels = [("base", "base", None, None)]
    for factor in args.factors:
        field, low, high, _ = FACTORS[factor]
        part, name = field.split("__")
        current = getattr(getattr(base, part), name)
        if factor == "cohesion":
            levels.append((factor, "high", field, args.cohesion))
        else:
            levels += [(factor, "low", field, current * low), (factor, "high", field, current * high)]
    jobs, labels = [], []
    for seed in range(args.first_seed, args.first_seed + args.seeds):  # seed by seed: a sweep stopped
        for factor, level, field, value in levels:                     # early has every level alike
            changes = {field: value} if field else {}
            if field == "operation__mass_flow_rate":  # same pumped volume, hence the same fibers
                changes["operation__injection_time"] = (base.operation.injection_time
                                                        * base.operation.mass_flow_rate / value)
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
    from fiberdesign.provenance import script_command

    (out / "sweep.json").write_text(json.dumps({"command": script_command(),
                                                "fiberdesign_version": __version__,
                                                "base": base.to_dict(), "seeds": args.seeds,
                                                "first_seed": args.first_seed,
                                                "factors": {k: list(v) for k, v in FACTORS.items()},
                                                "cohesion_high": args.cohesion}, indent=2))


def _plot(table, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from bridging_statistics import proportion_error_bars

    fig, ax = plt.subplots(figsize=(10.5, 4.5))
    x = range(len(table))
    for shift, name in ((-0.2, "low"), (0.0, "base"), (0.2, "high")):
        k, n = table[f"permanent_runs_{name}"], table[f"runs_{name}"]
        ax.bar([i + shift for i in x], table[name], width=0.2, yerr=proportion_error_bars(k, n), capsize=3,
               label=name)
    ax.set_xticks(list(x), [f"{f}\n(paper: {'+' if s > 0 else '-'})\n{v}, p = {p:.2g}"
                            for f, s, v, p in zip(table.factor, table.paper_sign, table.verdict, table.p_value)])
    ax.set_ylabel("fraction of seeds with a permanent plug\n(95 % Clopper-Pearson)")
    ax.set_ylim(0, 1.05)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
