"""A campaign's size, cost and outcome shares, beside the cost its plan was sized with before it ran.

Usage::

    python studies/campaign_summary.py CAMPAIGN --plan PLAN --out FOLDER [--by VAR [VAR ...]] [--bins 3]

CAMPAIGN is a ``fiberdesign sample`` folder, PLAN the sampling plan it ran. Writes ``summary.json`` (runs,
failures, measured core-hours = the sum of each run's wall time x its ranks, the plan's estimate
(:func:`fiberdesign.cost.run_cost`: every run passing / every run held from the start), the outcome counts and
shares, the share bridged (the model's label rule, ``bridged`` in the training table) in equal-count bins of
each ``--by`` variable with its exact binomial 95 % interval (scipy.stats.binomtest)), ``runs.csv`` (one row a
run: the plan's variables in display units, outcome, bridged, wall time, estimate) and ``campaign.png`` (the
runs in the plane of the first two ``--by`` variables by outcome; measured wall time against the estimate).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

OUTCOME_COLOURS = {"permanent": "tab:red", "temporary": "tab:orange", "none": "tab:blue"}


def run_rows(campaign: Path, plan):
    """The campaign's finished runs joined with their plan scene's estimated cost (by the scene key, the run's
    folder), the failed ones as "run: reason" lines, and the number of scenes the plan holds."""
    from fiberdesign.batch import scene_key
    from fiberdesign.cost import run_cost
    from fiberdesign.surrogate.dataset import gather

    gathered = gather([campaign]).table  # a failed run is a row too, its outcome "failed" with its reason
    failed = [f"{row.run}: {row.reason}" for row in gathered[gathered.outcome == "failed"].itertuples()]
    table = gathered[gathered.outcome != "failed"].copy()
    estimates = {scene_key(scene): run_cost(scene) for _, _, scene in plan.scenes()}
    passing, held = zip(*(estimates.get(run, (float("nan"), float("nan"))) for run in table.run))
    table["estimate_passing_s"], table["estimate_held_s"] = passing, held
    # the ranks each run used are in its result.json only (the training table has no column for them)
    table["ranks"] = [int(json.loads((Path(folder) / "result.json").read_text())["metadata"].get("ranks", 1))
                      for folder in table.folder]
    table["core_s"] = table.wall_time_s * table.ranks
    return table, failed, len(estimates)


def bridged_by_bins(table, name: str, bins: int) -> list[dict]:
    """Share bridged in ``bins`` equal-count bins of ``name``, each with its exact binomial 95 % interval."""
    import pandas as pd
    from scipy.stats import binomtest

    from fiberdesign.surrogate.variables import VARIABLES

    column = VARIABLES[name].field_column
    groups = pd.qcut(table[column], bins)
    rows = []
    for interval, part in table.groupby(groups, observed=True):
        k, n = int(part.bridged.sum()), len(part)
        ci = binomtest(k, n).proportion_ci(0.95, method="exact")
        rows.append({"variable": column, "low": float(interval.left), "high": float(interval.right),
                     "bridged": k, "runs": n, "share": k / n, "share_low": ci.low, "share_high": ci.high})
    return rows


def summary(table, failed: list[str], planned: int, by: list[str], bins: int) -> dict:
    outcomes = table.outcome.value_counts().to_dict()
    core_h = float(table.core_s.sum()) / 3600
    return {
        "planned_runs": planned, "runs": len(table), "failed": len(failed), "failures": failed[:10],
        "core_hours_measured": core_h,
        "core_hours_estimated_passing": float(table.estimate_passing_s.sum()) / 3600,
        "core_hours_estimated_held": float(table.estimate_held_s.sum()) / 3600,
        "core_minutes_per_run": {"mean": float(table.core_s.mean()) / 60,
                                 "median": float(table.core_s.median()) / 60,
                                 "max": float(table.core_s.max()) / 60},
        "core_minutes_per_run_by_outcome": {o: float(part.core_s.mean()) / 60
                                            for o, part in table.groupby("outcome")},
        "outcomes": {o: int(n) for o, n in outcomes.items()},
        "outcome_shares": {o: n / len(table) for o, n in outcomes.items()},
        "bridged": int(table.bridged.sum()), "bridged_share": float(table.bridged.mean()),
        "bridged_by_bins": [row for name in by for row in bridged_by_bins(table, name, bins)],
    }


def plot(table, by: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fiberdesign.surrogate.variables import VARIABLES

    columns = [VARIABLES[n].field_column for n in by[:2]]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    if len(columns) == 2:
        for outcome, colour in OUTCOME_COLOURS.items():
            part = table[table.outcome == outcome]
            axes[0].scatter(part[columns[0]], part[columns[1]], c=colour, s=28, label=f"{outcome} ({len(part)})")
        axes[0].set_xlabel(columns[0])
        axes[0].set_ylabel(columns[1])
        axes[0].legend(title="outcome")
        axes[0].set_title("runs by outcome")
    else:
        axes[0].set_axis_off()
    for outcome, colour in OUTCOME_COLOURS.items():
        part = table[table.outcome == outcome]
        axes[1].scatter(part.estimate_passing_s / 60, part.core_s / 60, c=colour, s=20, label=outcome)
    top = max(table.core_s.max(), table.estimate_passing_s.max()) / 60
    axes[1].plot([0, top], [0, top], "k--", lw=0.8, label="measured = estimate")
    axes[1].set_xlabel("estimated core-minutes (every run passing, fiberdesign.cost)")
    axes[1].set_ylabel("measured core-minutes")
    axes[1].legend()
    axes[1].set_title("run cost: measured against the plan's estimate")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("campaign", type=Path)
    parser.add_argument("--plan", required=True, type=Path)
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--by", nargs="*", default=[], help="variables to bin the share bridged by")
    parser.add_argument("--bins", type=int, default=3)
    args = parser.parse_args()
    from fiberdesign.outputs import write_atomic
    from fiberdesign.surrogate.plan import SamplingPlan
    from fiberdesign.surrogate.variables import VARIABLES

    plan = SamplingPlan.from_toml(args.plan)
    table, failed, planned = run_rows(args.campaign, plan)
    result = summary(table, failed, planned, args.by, args.bins)
    args.out.mkdir(parents=True, exist_ok=True)
    write_atomic(args.out / "summary.json", json.dumps(result, indent=2) + "\n")
    keep = ["run", "outcome", "bridged", "wall_time_s", "ranks", "estimate_passing_s", "estimate_held_s",
            *[VARIABLES[n].field_column for n in plan.names]]
    write_atomic(args.out / "runs.csv", table[keep].to_csv(index=False))
    plot(table, args.by, args.out / "campaign.png")
    print(json.dumps({k: v for k, v in result.items() if k != "bridged_by_bins"}, indent=2))


if __name__ == "__main__":
    main()
