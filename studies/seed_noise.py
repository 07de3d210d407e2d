"""How much of a run's outcome its seed decides: the shipped model's seed spread, over the box and at the boundary.

Usage::

    python studies/seed_noise.py [--model data/bridging_model.skops] [--plan data/campaign/plan.toml]
                                 [--out studies/results/seed_noise]

Reads the per-point seed spread the training wrote beside the model
(``<model>.seed_spread.csv``: every design point with >= 5 seeds, its counts and
the model's cross-validated P with the point held out) and splits the points
into those of the campaign's space-filling design (``--plan``: the Sobol
points, a fair sample of the box) and the rest (proposed by ``sample
--adaptive`` near p = 0.5). For each group and for all: the Brier floor of the
seeds, the model's Brier and excess over it, the chi² test of the counts
against the model's P, and the balanced accuracy of the other seeds' majority
(:func:`surrogate.training.spread_summary`). The box group's floor and seed
accuracy bound what any model of these inputs can score on single-seed runs
drawn over the box. Writes ``summary.csv`` and ``README.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="data/bridging_model.skops")
    parser.add_argument("--plan", default="data/campaign/plan.toml")
    parser.add_argument("--out", default="studies/results/seed_noise")
    args = parser.parse_args()
    import pandas as pd

    from surrogate.dataset import design_points
    from surrogate.plan import SamplingPlan
    from surrogate.training import spread_summary
    from surrogate.variables import VARIABLES

    stem = Path(args.model).with_suffix("")
    points = pd.read_csv(f"{stem}.seed_spread.csv")
    card = json.loads(Path(f"{stem}.card.json").read_text())
    plan = SamplingPlan.from_toml(args.plan)
    design = plan.design()
    design = design.assign(**{name: var.of(plan.base) for name, var in VARIABLES.items() if name not in design})
    in_design = points.design_point.isin(set(design_points(design))).to_numpy()
    groups = {"box (Sobol points of the plan)": points[in_design],
              "boundary (adaptive points, near p = 0.5)": points[~in_design], "all": points}
    rows = []
    for label, subset in groups.items():
        if len(subset) == 0:
            continue
        summary = spread_summary(subset)
        low, high = summary.pop("excess_brier_ci")
        rows.append({"group": label, **summary, "excess_brier_low": low, "excess_brier_high": high})
    table = pd.DataFrame(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "summary.csv", index=False)
    columns = ["group", "points", "runs", "noise_brier", "model_brier", "excess_brier", "excess_brier_low",
               "excess_brier_high", "calibration_p_value", "seed_balanced_accuracy", "own_majority_balanced_accuracy",
               "model_balanced_accuracy",
               "disagree_with_majority", "within_noise"]
    cells = [[f"{v:.3g}" if isinstance(v, float) else str(v) for v in row] for row in table[columns].to_numpy()]
    text = "\n".join("| " + " | ".join(r) + " |" for r in [columns, ["---"] * len(columns), *cells])
    (out / "README.md").write_text(
        f"# Seed noise of the shipped model ({card['candidate']}, {card['runs']} runs)\n\n"
        f"Made by `python studies/seed_noise.py --model {args.model} --plan {args.plan} --out {args.out}` from "
        f"`{stem}.seed_spread.csv` (training: {card['made_by']}, {card['trained_at']}).\n\n{text}\n\n"
        "noise_brier: the seeds' Brier floor, mean k(n-k)/(n(n-1)); model_brier: the model's, P cross-validated "
        "with the point held out; excess with its bootstrap 95 % interval over the points; calibration_p_value: "
        "chi² of the counts against P; seed_balanced_accuracy: each run predicted by the majority of the other "
        "seeds of its point (ties 1/2); own_majority_balanced_accuracy: by the majority of all its point's seeds, "
        "itself included.\n")
    print(text)
    print(f"wrote {out / 'summary.csv'} and {out / 'README.md'}")


if __name__ == "__main__":
    main()
