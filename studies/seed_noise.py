"""How much of a run's outcome its seed decides: the shipped model's seed spread, over the box and at the boundary.

Usage::

    python studies/seed_noise.py [--model data/bridging_model.skops] [--plan data/campaign/plan.toml]
                                 [--draws 1000] [--out studies/results/seed_noise] [--candidate NAME]

Reads the runs the model was trained on (``<model>.dataset.csv``) and the
model's family (its card), finds every design point with >= 5 seeds, and
splits them into those of the campaign's space-filling design (``--plan``:
the Sobol points, a fair sample of the box), the campaign's other points
(proposed by ``sample --adaptive`` near p = 0.5) and the studies' cells
(runs from ``data/studies``). For each group and for all: the Brier
floor of the seeds, the model's held-out Brier and its excess over the floor,
the chi² of the counts against the model's P and the balanced accuracy of the
other seeds' majority (:func:`fiberdesign.surrogate.training.spread_summary`), and the
parametric bootstrap (:func:`fiberdesign.surrogate.training.noise_bootstrap`, ``--draws``
draws): outcomes drawn from the model fitted on all runs, the same held-out
prediction repeated, so that the p-values say whether the observed excess and
chi² are larger than the seed noise makes them for a model of the right form.
The box group's floor and seed accuracy bound what any model of these inputs
can score on single-seed runs drawn over the box. Writes ``summary.csv`` and
``README.md`` into ``--out``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", default="data/bridging_model.skops")
    parser.add_argument("--plan", default="data/campaign/plan.toml")
    parser.add_argument("--draws", type=int, default=1000, help="parametric-bootstrap draws")
    parser.add_argument("--out", default="studies/results/seed_noise")
    parser.add_argument("--candidate", help="score this form (surrogate.training CANDIDATES or FORM_TRIALS) on the "
                        "model's runs instead of the model's own")
    args = parser.parse_args()
    import pandas as pd

    from threadpoolctl import threadpool_limits

    from fiberdesign.surrogate.dataset import design_points, training_rows
    from fiberdesign.surrogate.features import MODEL_FEATURES
    from fiberdesign.surrogate.plan import SamplingPlan
    from fiberdesign.surrogate.training import (CANDIDATES, FORM_TRIALS, bootstrap_verdict, candidates_for,
                                                noise_bootstrap, seed_spread, spread_summary)
    from fiberdesign.surrogate.variables import VARIABLES

    stem = Path(args.model).with_suffix("")
    card = json.loads(Path(f"{stem}.card.json").read_text())
    data = training_rows(pd.read_csv(f"{stem}.dataset.csv"))
    forms = candidates_for({**CANDIDATES, **FORM_TRIALS}, data)  # the forms train compares on these runs
    name = args.candidate or card["candidate"]
    if name not in forms:
        raise SystemExit(f"--candidate must be one of {', '.join(forms)}; got {name!r}")
    spec = forms[name]
    missing = [f for f in MODEL_FEATURES[spec["features"]] if f not in data]
    if missing:
        raise SystemExit(f"--candidate {name}: {stem}.dataset.csv has no column {', '.join(missing)} (written by a "
                         "version before that input); train the model again (`make model`) and rerun")
    start = time.perf_counter()
    with threadpool_limits(limits=1):  # small problems: one thread each is fastest
        points, _ = seed_spread(data, spec)
        null = noise_bootstrap(data, spec, points.design_point, draws=args.draws)
    seconds = time.perf_counter() - start
    plan = SamplingPlan.from_toml(args.plan)
    design = plan.design()
    design = design.assign(**{name: var.of(plan.base) for name, var in VARIABLES.items()  # as the dataset has
                              if name not in design and name in data})  # them (a blend's share only for a blend)
    in_design = points.design_point.isin(set(design_points(design))).to_numpy()
    # a point any of whose runs came from a study folder (data/studies), not from a campaign batch
    campaign_only = data.groupby("design_point").studies.apply(
        lambda entries: all(s.startswith("campaign") for entry in entries for s in str(entry).split(";")))
    in_study = ~points.design_point.map(campaign_only).fillna(True).astype(bool).to_numpy()
    groups = {"box (Sobol points of the plan)": points[in_design],
              "boundary (adaptive points, near p = 0.5)": points[~in_design & ~in_study],
              "study cells (Fig. 14, Table 3, calibration)": points[in_study & ~in_design], "all": points}
    rows = []
    for label, subset in groups.items():
        if len(subset) == 0:
            continue
        summary = spread_summary(subset)
        summary |= bootstrap_verdict(summary, null, subset=set(subset.design_point))
        low, high = summary.pop("excess_brier_ci")
        rows.append({"group": label, **summary, "excess_brier_low": low, "excess_brier_high": high})
    table = pd.DataFrame(rows)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "summary.csv", index=False)
    columns = ["group", "points", "runs", "noise_brier", "model_brier", "excess_brier", "excess_brier_low",
               "excess_brier_high", "calibration_p_value", "within_floor", "bootstrap_excess_brier_mean",
               "bootstrap_excess_p_value", "bootstrap_chi2_mean", "bootstrap_chi2_p_value", "within_noise",
               "seed_balanced_accuracy", "own_majority_balanced_accuracy", "model_balanced_accuracy",
               "disagree_with_majority"]
    cells = [[f"{v:.3g}" if isinstance(v, float) else str(v) for v in row] for row in table[columns].to_numpy()]
    text = "\n".join("| " + " | ".join(r) + " |" for r in [columns, ["---"] * len(columns), *cells])
    (out / "README.md").write_text(
        f"# Seed noise of {'the shipped model' if name == card['candidate'] else 'the form'} ({name}, "
        f"{card['runs']} runs)\n\n"
        f"Made by `python studies/seed_noise.py --model {args.model} --plan {args.plan} --draws {args.draws} "
        f"--out {args.out}{' --candidate ' + name if args.candidate else ''}` from `{stem}.dataset.csv` (training: {card['made_by']}, {card['trained_at']}); "
        f"{len(null)} bootstrap draws in {seconds:.0f} s.\n\n{text}\n\n"
        "noise_brier: the seeds' Brier floor, mean k(n-k)/(n(n-1)); model_brier: the model's, P cross-validated "
        "with the point held out; excess with its bootstrap 95 % interval over the points; calibration_p_value: "
        "chi² of the counts against P, against chi²(points); within_floor: the excess interval reaches 0 and that "
        "p >= 0.05 (the model as good as each point's true p). bootstrap_*: the parametric bootstrap, outcomes of "
        "all runs drawn from the model fitted on all of them and the held-out prediction repeated: the null's mean "
        "excess and chi², and the share of draws at least as far as observed; within_noise: both p-values >= 0.05 "
        "(the model's error no larger than the seed noise makes it for a model of the right form). "
        "seed_balanced_accuracy: each run predicted by the majority of the other "
        "seeds of its point (ties 1/2); own_majority_balanced_accuracy: by the majority of all its point's seeds, "
        "itself included.\n")
    print(text)
    print(f"wrote {out / 'summary.csv'} and {out / 'README.md'}")


if __name__ == "__main__":
    main()
