"""Least loading that bridges against the restriction diameter, at the Table 4 fluid and rate (issue 25).

Usage::

    python studies/geometry.py --base data/campaign/base.toml --out studies/results/geometry --runs RUNS \\
        [--diameters 0.2 0.3 0.4 0.5] [--loadings 7.5 15 30] [--seeds 8] [--workers 2]

The base is the shipped model's (the campaign's scene: Table 4's 60 cP fluid at 1 kg/s, fibers of 15 mm
and 3.7 MPa, in its own numerics: time-step safety 0.3, drag every 5 steps), so the study asks the model about
the geometry alone. Each restriction
diameter (``--diameters``, inches; the base's 0.25 in is left out, so no cell shares a design point with
the campaign's base runs) runs a loading ladder with ``--seeds`` seeds; a run bridges when it ends with a
permanent plug (the outcome's rule, as in :mod:`fig14`). Per diameter the least loading is read two ways
as in :mod:`fig14`: the lowest loading from which every higher one bridges in at least half its seeds, and
the loading at which half the runs bridge from a logistic fit in ln(loading) with its bootstrap 95 %
interval. Writes ``runs.csv``, ``cells.csv``, ``least_loading.csv``, ``geometry.png`` and ``study.json``.
Resumable: the run folders are named by scene. ``benchmarks/holdout.py --hold-out geometry`` trains the
model without these runs and compares.
"""

from __future__ import annotations

import argparse
import json

from bridging_statistics import logistic_half_point, proportion_error_bars
from fig14 import least_loading

INCH = 0.0254  # m


def main() -> None:
    from fiberdesign.batch import add_study_arguments, open_study, run_all, scene_key

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(parser, "out/geometry", seeds=8)
    parser.add_argument("--diameters", type=float, nargs="+", default=[0.2, 0.3, 0.4, 0.5], help="inches")
    parser.add_argument("--loadings", type=float, nargs="+", default=[7.5, 15, 30], help="g/L")
    args = parser.parse_args()
    import pandas as pd

    from fiberdesign import __version__
    from fiberdesign.provenance import script_command

    base, out, runs_dir = open_study(args)
    jobs, labels = [], []
    for diameter in args.diameters:
        for loading in args.loadings:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                scene = base.replace(seed=seed, geometry__restriction_diameter=diameter * INCH,
                                     operation__fiber_loading=loading)
                jobs.append((runs_dir / scene_key(scene), scene))
                labels.append({"restriction_diameter_in": diameter, "loading": loading})
    done = run_all(jobs, workers=args.workers, label="geometry ladders")
    runs = pd.DataFrame([{**label, **row} for label, row in zip(labels, done.to_dict("records"))])
    runs.to_csv(out / "runs.csv", index=False)
    ok = runs[runs.outcome != "failed"].assign(bridged=lambda r: r.outcome == "permanent")
    cells = (ok.groupby(["restriction_diameter_in", "loading"])
             .agg(bridged=("bridged", "sum"), runs=("bridged", "size"), fraction=("bridged", "mean")).reset_index())
    cells["bridges"] = cells.fraction >= 0.5
    cells.to_csv(out / "cells.csv", index=False)
    rows = []
    for diameter in args.diameters:
        at = ok[ok.restriction_diameter_in == diameter]
        fit = logistic_half_point(at.loading, at.bridged)
        rows.append({"restriction_diameter_in": diameter, "fiber_length_over_diameter": base.fiber.length /
                     (diameter * INCH), "least_loading": least_loading(cells, diameter, "restriction_diameter_in"),
                     "least_loading_logistic": fit["value"], "least_loading_logistic_95_low": fit["low"],
                     "least_loading_logistic_95_high": fit["high"], "logistic_slope": fit["slope"],
                     "plugs": int(at.bridged.sum()), "runs": len(at)})
    least = pd.DataFrame(rows)
    least.to_csv(out / "least_loading.csv", index=False)
    print(cells.pivot(index="loading", columns="restriction_diameter_in", values="fraction").to_string())
    print(least.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    failed = runs[runs.outcome == "failed"]
    if len(failed):
        print(f"{len(failed)} run(s) failed; reasons in runs.csv")
    plot(cells, least, out / "geometry.png")
    (out / "study.json").write_text(json.dumps({"command": script_command(), "fiberdesign_version": __version__,
                                                "base": base.to_dict(), "seeds": args.seeds,
                                                "first_seed": args.first_seed, "loadings": args.loadings,
                                                "diameters_in": args.diameters}, indent=2))


def plot(cells, least, path) -> None:
    """The share of seeds bridged against the loading at each diameter (exact 95 % bars), and the least
    loading from the logistic fit against the diameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    for diameter, at in cells.groupby("restriction_diameter_in"):
        low, high = proportion_error_bars(at.bridged, at.runs)
        ax.errorbar(at.loading, at.fraction, yerr=[low, high], fmt="o-", capsize=3, label=f"{diameter:g} in")
    ax.set_xscale("log")
    ax.set_xticks(sorted(cells.loading.unique()), [f"{v:g}" for v in sorted(cells.loading.unique())])
    ax.set_xticks([], minor=True)
    ax.set(xlabel="fiber loading, g/L", ylabel="share of seeds with a permanent plug", ylim=(-0.03, 1.03))
    ax.legend(title="restriction", fontsize=8)
    fitted = least.dropna(subset=["least_loading_logistic_95_low"])
    right.errorbar(fitted.restriction_diameter_in, fitted.least_loading_logistic,
                   yerr=[fitted.least_loading_logistic - fitted.least_loading_logistic_95_low,
                         fitted.least_loading_logistic_95_high - fitted.least_loading_logistic],
                   fmt="ks", capsize=4, label="half the runs bridge (logistic fit, 95 %)")
    right.set(xlabel="restriction diameter, in", ylabel="least loading, g/L", yscale="log")
    right.axhline(max(cells.loading), color="grey", ls=":", lw=1, label="largest loading run")
    right.legend(fontsize=8)
    fig.suptitle("Least loading against the restriction diameter (60 cP, 1 kg/s, 15 mm fibers)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
