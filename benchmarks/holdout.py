"""Leave one study out: train without a study's runs, predict each of its cells, compare with what ran.

Usage::

    python benchmarks/holdout.py [--runs data/campaign data/campaign_* data/studies/*]
                                 [--hold-out fig14_zone ...] [--out benchmarks/results/holdout]
                                 [--draws 200] [--repeats 3] [--with-trials]

The runs are gathered as ``fiberdesign train`` gathers them
(:func:`fiberdesign.surrogate.dataset.gather`, the first folder's base scene; by default
the shipped model's, :func:`fiberdesign.surrogate.dataset.shipped_run_roots`). For each
study (``--hold-out``, by default every folder of ``data/studies``; campaign
batches are training data only), the model is trained, by the same
selection and bootstrap as ``train`` (:func:`fiberdesign.surrogate.training.train`, the
shipped families only), on every run **not at a design point of that study**
(a point that another study shares is held out too, so the model has seen no
seed of any held-out cell). Each held-out cell (design point) then gets:

* the observed k bridged of n seeds;
* the model's P and the 95 % interval of P over its bootstrap refits;
* the 95 % predictive interval of k: the central interval of the mixture over
  the refits b of Binomial(n, P_b) (the model's uncertainty and the seeds'
  chance together), and whether k lies inside it;
* the two-sided binomial p-value of k under Binomial(n, P)
  (:func:`scipy.stats.binomtest`);
* whether the cell lies inside the training box (every design variable within
  the training runs' range);
* per study, the held-out runs' mean log loss and Brier score
  (:func:`held_out_scores`), to compare one model with another on the same runs;
* the P of the same candidate fitted on every run, the held-out cells included
  (``fitted_with_cell_p``): far from k/n, the form cannot fit the cell even
  when it sees it, and more runs of the same kind will not help.

For the Fig. 14 study also the least loading at 1 and 2 kg/s (P = 0.5, with
the refits' 95 % interval) against the direct study's logistic estimate, fitted
on the held-out runs' labels as they are now (the fit of ``studies/fig14.py``);
for the geometry study (``studies/geometry.py``) the same at each restriction
diameter. Prints a table per study and one summary line; writes ``cells.csv``,
``summary.csv``, ``least_loading.csv``, ``holdout.json``, ``fig14.png`` and
``geometry.png``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

FIG14 = "fig14_zone"
GEOMETRY = "geometry"
GEOMETRY_LENGTH = "geometry_length"  # studies/geometry.py --lengths: a fiber-length ladder, exported by that name
# study -> the variable its ladders move
LEAST_LOADING_ALONG = {FIG14: "rate", GEOMETRY: "restriction_diameter", GEOMETRY_LENGTH: "fiber_length"}
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "studies"))
from bridging_statistics import held_out_scores, logistic_half_point, predictive_interval  # noqa: E402


def least_loading(model, point: dict, low: float = 0.5, high: float = 200.0, which=None) -> float:
    """Loading (SI, kg/m³ = g/L) at which P = 0.5 at ``point`` (bisection in ln loading); NaN if outside."""
    def p(loading):
        values = {k: [v] for k, v in point.items()} | {"loading": [loading]}
        return float((which or model.classifier).predict_proba(model.feature_table(values))[0, 1])

    if p(low) >= 0.5 or p(high) < 0.5:
        return float("nan")
    for _ in range(50):
        mid = math.sqrt(low * high)
        low, high = (mid, high) if p(mid) < 0.5 else (low, mid)
    return math.sqrt(low * high)


def least_loading_row(model, at: dict, held, study: str, along: str) -> dict:
    """The model's least loading at ``at`` (P = 0.5; its refits' 95 % interval) beside the held-out runs'
    logistic estimate there (``held``: the study's runs, ``along``: the variable its ladders move)."""
    from fiberdesign.surrogate.variables import VARIABLES

    var = VARIABLES[along]
    refits = np.array([least_loading(model, at, which=m) for m in model.members])
    finite = refits[np.isfinite(refits)]
    ladder = held[np.isclose(held[along], at[along])]
    direct = logistic_half_point(ladder.loading, ladder.bridged) if ladder.bridged.any() else None
    p30 = float(model.probability({**{k: [v] for k, v in at.items()}, "loading": [30.0]})[0])
    return {"study": study, var.field_column: var.in_unit(at[along]),
            "model_least_loading_g_per_L": least_loading(model, at),
            "model_95_low": float(np.percentile(finite, 2.5)) if len(finite) else float("nan"),
            "model_95_high": float(np.percentile(finite, 97.5)) if len(finite) else float("nan"),
            "refits_above_200_g_per_L": int((~np.isfinite(refits)).sum()), "model_p_at_30_g_per_L": p30,
            "direct_bridged": int(ladder.bridged.sum()), "direct_runs": len(ladder),
            "direct_least_loading_g_per_L": direct["value"] if direct else None,
            "direct_95_low": direct["low"] if direct else None,
            "direct_95_high": direct["high"] if direct else None}


def main() -> None:
    import pandas as pd
    from scipy.stats import binomtest
    from threadpoolctl import threadpool_limits

    from fiberdesign import InputError, __version__
    from fiberdesign.provenance import script_command
    from fiberdesign.surrogate.dataset import gather, shipped_run_roots
    from fiberdesign.surrogate.model import Surrogate
    from fiberdesign.surrogate.training import (CANDIDATES, FORM_TRIALS, SHIPPED_FAMILIES, candidates_for,
                                                feature_table, make_classifier, train)
    from fiberdesign.surrogate.variables import VARIABLES

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", nargs="+", default=[str(p) for p in shipped_run_roots()])
    parser.add_argument("--hold-out", nargs="+", default=[p.name for p in sorted(Path("data/studies").glob("*"))],
                        help="studies held out in turn (default: every folder of data/studies)")
    parser.add_argument("--out", default="benchmarks/results/holdout")
    parser.add_argument("--draws", type=int, default=200, help="bootstrap refits per held-out model")
    parser.add_argument("--repeats", type=int, default=3, help="repeats of the selection's 5-fold CV")
    parser.add_argument("--with-trials", action="store_true",
                        help="add the forms tried but not yet in the selection (fiberdesign.surrogate.training.FORM_TRIALS)")
    parser.add_argument("--leave-out-other-rules", action="store_true",
                        help="leave out (and name) runs labelled by another outcome rule, as `make model` does")
    args = parser.parse_args()
    start = time.perf_counter()
    gathered = gather(args.runs, leave_out_other_rules=args.leave_out_other_rules)
    for line in gathered.left_out:
        print(f"note: {line}", file=sys.stderr)
    table = gathered.table[gathered.table.outcome != "failed"].reset_index(drop=True)
    shipped = {k: v for k, v in {**CANDIDATES, **(FORM_TRIALS if args.with_trials else {})}.items()
               if v["family"] in SHIPPED_FAMILIES}
    names = [v for v in VARIABLES if v in table]  # a fiber dataset carries no particle_share column
    found = set(s for entry in table.studies for s in entry.split(";"))
    missing = [s for s in args.hold_out if s not in found]
    if missing:
        raise SystemExit(f"--hold-out: no runs of {', '.join(missing)} among --runs")
    studies = list(args.hold_out)
    cells_out, summary, least_rows, least_models = [], [], [], {}
    for study in studies:
        in_study = table.studies.str.split(";").apply(lambda s: study in s)
        held_points = set(table.design_point[in_study])
        held = table[table.design_point.isin(held_points)]
        training = table[~table.design_point.isin(held_points)].reset_index(drop=True)
        fit_start = time.perf_counter()
        try:
            with threadpool_limits(limits=1):
                model, _, _ = train(training, gathered.base, candidates=shipped, repeats=args.repeats,
                                    noise_draws=0, bootstrap_draws=args.draws, command=f"holdout without {study}")
        except InputError as err:  # too few runs left without it: the study is reported unchecked, not dropped
            summary.append({"study": study, "cells": held.design_point.nunique(), "runs": len(held),
                            "training_runs": len(training), "unchecked": str(err)})
            print(f"\n{study}: NOT CHECKED: {err}")
            continue
        fit_s = time.perf_counter() - fit_start
        box = {v: (training[v].min(), training[v].max()) for v in names}
        cells = held.groupby("design_point").agg(k=("bridged", "sum"), n=("bridged", "size"),
                                                 **{v: (v, "first") for v in names}).reset_index()
        values = {v: cells[v].to_numpy(float) for v in names}
        p = model.probability(values)
        draws = model.member_probabilities(values)
        # the same candidate fitted on every run, the cell's own included: can the form fit the cell at all?
        spec = candidates_for(shipped, training)[model.card["candidate"]]  # the forms train compared there
        with_cells = Surrogate(make_classifier(spec).fit(feature_table(table, spec["features"]),
                                                         table.bridged.astype(int)), spec["features"], gathered.base)
        p_with = with_cells.probability(values)
        for i, cell in enumerate(cells.itertuples()):
            low_k, high_k = predictive_interval(int(cell.n), draws[:, i])
            inside_box = all(box[v][0] * (1 - 1e-9) <= getattr(cell, v) <= box[v][1] * (1 + 1e-9) for v in names)
            cells_out.append({
                "study": study, "design_point": cell.design_point,
                **{VARIABLES[v].field_column: VARIABLES[v].in_unit(getattr(cell, v)) for v in names},
                "bridged": int(cell.k), "runs": int(cell.n), "observed": cell.k / cell.n, "model_p": p[i],
                "model_p_95_low": float(np.percentile(draws[:, i], 2.5)),
                "model_p_95_high": float(np.percentile(draws[:, i], 97.5)),
                "fitted_with_cell_p": float(p_with[i]),
                "predictive_k_low": low_k, "predictive_k_high": high_k,
                "inside_predictive": bool(low_k <= cell.k <= high_k),
                "binomial_p_value": float(binomtest(int(cell.k), int(cell.n), float(np.clip(p[i], 1e-12, 1 - 1e-12))).pvalue),
                "inside_training_box": bool(inside_box)})
        mine = pd.DataFrame([c for c in cells_out if c["study"] == study])
        boxed = mine[mine.inside_training_box]
        summary.append({"study": study, "cells": len(mine), "runs": int(mine.runs.sum()),
                        "inside_predictive": int(mine.inside_predictive.sum()),
                        "cells_in_box": len(boxed), "in_box_inside_predictive": int(boxed.inside_predictive.sum()),
                        "share_in_box_inside": float(boxed.inside_predictive.mean()) if len(boxed) else float("nan"),
                        "training_runs": len(training), "chosen": model.card["candidate"], "fit_s": fit_s,
                        **held_out_scores(mine.bridged, mine.runs, mine.model_p)})
        if study in LEAST_LOADING_ALONG:
            along = LEAST_LOADING_ALONG[study]
            point = {v: float(cells[v].iloc[0]) for v in names}
            for value in sorted(cells[along].unique()):
                least_rows.append(least_loading_row(model, {**point, along: float(value)}, held, study, along))
            least_models[study] = (model, point)
        line = summary[-1]
        print(f"\n{study}: trained on {line['training_runs']} runs ({line['chosen']}, {fit_s:.0f} s); "
              f"{line['inside_predictive']}/{line['cells']} cells inside the 95 % predictive interval "
              f"({line['in_box_inside_predictive']}/{line['cells_in_box']} of those inside the training box)")
        shown = ["loading_g_per_L", "stiffness_MPa", "rate_kg_per_s", "viscosity_cP", "cohesion_J_per_m2",
                 "fiber_length_mm", "restriction_diameter_in"]
        show = mine[[c for c in shown if mine[c].nunique() > 1 or c == "loading_g_per_L"] + [
                     "bridged", "runs", "model_p", "model_p_95_low", "model_p_95_high", "fitted_with_cell_p",
                     "predictive_k_low",
                     "predictive_k_high", "binomial_p_value", "inside_training_box"]]
        print(show.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    cells_table, summary_table = pd.DataFrame(cells_out), pd.DataFrame(summary)
    cells_table.to_csv(out / "cells.csv", index=False)
    summary_table.to_csv(out / "summary.csv", index=False)
    least = pd.DataFrame(least_rows)
    least.to_csv(out / "least_loading.csv", index=False)
    total = int(cells_table.inside_predictive.sum()) if len(cells_table) else 0
    unchecked = [row["study"] for row in summary if row.get("unchecked")]
    print("\n" + summary_table.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    if len(least):
        print("\n" + least.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"\nsummary: {total}/{len(cells_table)} held-out cells inside their 95 % predictive interval over "
          f"{len(studies)} studies ({int(cells_table.runs.sum()) if len(cells_table) else 0} runs); "
          f"{(cells_table.binomial_p_value < 0.05).sum() if len(cells_table) else 0} cells with binomial p < 0.05"
          f"{'; NOT CHECKED (too few training runs without them): ' + ', '.join(unchecked) if unchecked else ''}; "
          f"{time.perf_counter() - start:.0f} s")
    (out / "holdout.json").write_text(json.dumps({
        "command": script_command(), "fiberdesign_version": __version__,
        "runs": args.runs, "draws": args.draws, "repeats": args.repeats, "left_out": gathered.left_out,
        "cells": len(cells_table), "inside_predictive": total, "unchecked": unchecked,
        "wall_s": time.perf_counter() - start}, indent=2))
    if FIG14 in least_models:
        _plot_fig14(cells_table[cells_table.study == FIG14], *least_models[FIG14],
                    [r for r in least_rows if r["study"] == FIG14], out / "fig14.png")
    for study in (GEOMETRY, GEOMETRY_LENGTH):
        if study in least_models:
            _plot_geometry(*least_models[study], [r for r in least_rows if r["study"] == study],
                           out / f"{study}.png", LEAST_LOADING_ALONG[study])


def _plot_fig14(cells, model, point, least_rows, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.stats import binomtest

    fig, ax = plt.subplots(figsize=(7, 4.5))
    loadings = np.geomspace(2, 40, 80)
    for rate, color in zip(sorted(cells.rate_kg_per_s.unique()), ("tab:blue", "tab:red")):
        values = {k: np.full(len(loadings), v) for k, v in point.items()} | {"loading": loadings,
                                                                            "rate": np.full(len(loadings), rate)}
        low, high = model.band(values)
        ax.fill_between(loadings, low, high, color=color, alpha=0.2, lw=0)
        ax.plot(loadings, model.probability(values), color=color, label=f"model (held out), {rate:g} kg/s")
        at = cells[cells.rate_kg_per_s == rate]
        ci = [binomtest(int(k), int(n)).proportion_ci(0.95, method="wilson") for k, n in zip(at.bridged, at.runs)]
        lo, hi = np.array([c.low for c in ci]), np.array([c.high for c in ci])
        ax.errorbar(at.loading_g_per_L, at.observed, yerr=[at.observed - lo, hi - at.observed], fmt="o",
                    color=color, capsize=3, label=f"direct runs, {rate:g} kg/s (Wilson 95 %)")
    for row in least_rows:
        if row["direct_least_loading_g_per_L"] is not None and np.isfinite(row["direct_95_low"]):
            ax.axvspan(row["direct_95_low"], row["direct_95_high"], color="grey", alpha=0.15,
                       label=f"direct least loading at {row['rate_kg_per_s']:g} kg/s, 95 % (logistic fit)")
    ax.axvline(15, color="k", ls="--", lw=1, label="experiment, 1 kg/s (paper Fig. 14)")
    ax.set_xscale("log")
    ticks = [2, 5, 10, 20, 40]
    ax.set_xticks(ticks, [str(t) for t in ticks])  # plain numbers, not 2x10^0
    ax.set_xticks([], minor=True)
    ax.set_xlabel("fiber loading (g/L)")
    ax.set_ylabel("P(permanent plug)")
    ax.set_ylim(-0.03, 1.03)
    ax.set_title("Fig. 14 study held out: model trained without it, band = bootstrap 95 %", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_geometry(model, point, least_rows, path, along: str = "restriction_diameter") -> None:
    """The held-out model's least loading along the restriction diameter or the fiber length (``along``; a
    line; its refits' 95 % at the study's values) beside the direct runs' logistic estimate (95 % bootstrap)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fiberdesign.surrogate.variables import VARIABLES

    var = VARIABLES[along]
    column, unit, per_si = var.field_column, var.unit, var.in_unit(1.0)
    rows = sorted(least_rows, key=lambda r: r[column])
    at = np.array([r[column] for r in rows])
    span = (0.2, 0.6) if along == "restriction_diameter" else (6.0, 20.0)  # the geometry campaign's box
    nudge = 0.01 * (span[1] - span[0])
    fig, ax = plt.subplots(figsize=(7, 4.5))
    dense = np.linspace(min(at.min(), span[0]), max(at.max(), span[1]), 25)
    line = [least_loading(model, {**point, along: v / per_si}) for v in dense]
    ax.plot(dense, line, color="tab:blue", label="model trained without the study (P = 0.5)")
    model_mid = np.array([r["model_least_loading_g_per_L"] for r in rows], float)
    ax.errorbar(at - nudge, model_mid, yerr=[np.maximum(0, model_mid - [r["model_95_low"] for r in rows]),
                                             np.maximum(0, np.array([r["model_95_high"] for r in rows]) - model_mid)],
                fmt="o", mfc="none", color="tab:blue", capsize=3, label="its bootstrap refits, 95 %")
    for r in rows:
        if r["direct_least_loading_g_per_L"] is not None and np.isfinite(r["direct_95_low"]):
            mid = r["direct_least_loading_g_per_L"]
            bars = np.maximum(0, [[mid - r["direct_95_low"]], [r["direct_95_high"] - mid]])  # a pinned fit: 0
            ax.errorbar([r[column] + nudge], [mid], yerr=bars, fmt="ks", capsize=4)
        else:
            ax.annotate(f"{r['direct_bridged']}/{r['direct_runs']} bridged", (r[column], 30), ha="center", fontsize=7)
    ax.plot([], [], "ks", label="direct runs: half bridge (logistic fit, 95 %)")
    ax.axhline(30, color="grey", ls=":", lw=1, label="largest loading run (30 g/L)")
    if along == "restriction_diameter":
        ax.plot([0.25], [15], "*", color="tab:orange", mec="k", ms=14, label="flow-loop experiment, 0.25 in (Fig. 14)")
    ax.set_yscale("log")
    ax.set(xlabel=f"{var.label}, {unit}", ylabel="least loading, g/L")
    other = "fiber_length" if along == "restriction_diameter" else "restriction_diameter"  # the one held fixed
    fixed = f"{VARIABLES[other].in_unit(point[other]):g} {VARIABLES[other].unit} {VARIABLES[other].label}"
    ax.set_title(f"Geometry study held out (60 cP, 1 kg/s, {fixed})", fontsize=9)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)

if __name__ == "__main__":
    main()
