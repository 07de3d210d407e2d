"""Least loading that bridges against the restriction diameter or the fiber length, at the Table 4 fluid and rate
(issue 25).

Usage::

    python studies/geometry.py --base data/campaign/base.toml --out studies/results/geometry --runs RUNS \\
        [--diameters 0.2 0.3 0.4 0.5] [--lengths 15] [--loadings 7.5 15 30] [--seeds 8] [--workers 2]

The base is the shipped model's (the campaign's scene: Table 4's 60 cP fluid at 1 kg/s, fibers of 15 mm
and 3.7 MPa, in its own numerics: time-step safety 0.3, drag every 5 steps), so the study asks the model about
the geometry alone. Each restriction diameter (``--diameters``, inches) and fiber length (``--lengths``, mm;
the base's by default) runs a loading ladder with ``--seeds`` seeds; leave the base's own pair (0.25 in,
15 mm) out, so no cell shares a design point with the campaign's base runs. A fiber of another length keeps
the base chain's sphere spacing, as the geometry campaign's do (``Fiber.sphere_spacing``: a 6 mm fiber is 4
spheres, a 20 mm one 13). A run bridges when it ends with a permanent plug (the outcome's rule, as in
:mod:`fig14`). Per ladder the least loading is read two ways as in :mod:`fig14`: the lowest loading from
which every higher one bridges in at least half its seeds, and the loading at which half the runs bridge
from a logistic fit in ln(loading) with its bootstrap 95 % interval. Writes ``runs.csv``, ``cells.csv``,
``least_loading.csv``, ``geometry.png`` and ``study.json``. Resumable: the run folders are named by scene.
``benchmarks/holdout.py --hold-out NAME`` (NAME: the study's folder once exported to ``data/studies``)
trains the model without these runs and compares.
"""

from __future__ import annotations

import argparse
import json

from bridging_statistics import logistic_half_point, proportion_error_bars
from fig14 import least_loading

INCH = 0.0254  # m
MM = 1e-3  # m
LADDER = ["restriction_diameter_in", "fiber_length_mm"]  # the columns that name a cell's ladder


def geometry_changes(base, diameter_in: float, length_mm: float) -> dict:
    """``Scene.replace`` changes for a restriction diameter (in) and a fiber length (mm): a fiber of another
    length than the base's keeps the base chain's sphere spacing (the base's own fiber: no change, so the
    study's first ladders, all at 15 mm, keep their scenes)."""
    changes = {"geometry__restriction_diameter": diameter_in * INCH}
    if abs(length_mm * MM - base.fiber.length) > 1e-12:
        changes.update(fiber__length=length_mm * MM, fiber__sphere_spacing=base.fiber.bond_length)
    return changes


def moved(cells) -> str:
    """The ladder column a study's cells move: the fiber length when they hold more than one, else the diameter
    (a study moves one of the two)."""
    return "fiber_length_mm" if cells["fiber_length_mm"].nunique() > 1 else "restriction_diameter_in"


def main() -> None:
    from fiberdesign.batch import add_study_arguments, open_study, run_all, scene_key

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(parser, "out/geometry", seeds=8)
    parser.add_argument("--diameters", type=float, nargs="+", default=[0.2, 0.3, 0.4, 0.5], help="inches")
    parser.add_argument("--lengths", type=float, nargs="+", help="fiber lengths, mm (default: the base's)")
    parser.add_argument("--loadings", type=float, nargs="+", default=[7.5, 15, 30], help="g/L")
    args = parser.parse_args()
    import pandas as pd

    from fiberdesign import __version__
    from fiberdesign.provenance import script_command

    base, out, runs_dir = open_study(args)
    lengths = args.lengths or [base.fiber.length / MM]
    jobs, labels = [], []
    for diameter in args.diameters:
        for length in lengths:
            for loading in args.loadings:
                for seed in range(args.first_seed, args.first_seed + args.seeds):
                    scene = base.replace(seed=seed, operation__fiber_loading=loading,
                                         **geometry_changes(base, diameter, length))
                    jobs.append((runs_dir / scene_key(scene), scene))
                    labels.append({"restriction_diameter_in": diameter, "fiber_length_mm": length, "loading": loading})
    done = run_all(jobs, workers=args.workers, label="geometry ladders")
    runs = pd.DataFrame([{**label, **row} for label, row in zip(labels, done.to_dict("records"))])
    runs.to_csv(out / "runs.csv", index=False)
    ok = runs[runs.outcome != "failed"].assign(bridged=lambda r: r.outcome == "permanent")
    cells, least = ladder_tables(ok)
    cells.to_csv(out / "cells.csv", index=False)
    least.to_csv(out / "least_loading.csv", index=False)
    along = moved(cells)
    print(cells.pivot(index="loading", columns=along, values="fraction").to_string())
    print(least.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    failed = runs[runs.outcome == "failed"]
    if len(failed):
        print(f"{len(failed)} run(s) failed; reasons in runs.csv")
    plot(cells, least, out / "geometry.png")
    (out / "study.json").write_text(json.dumps({"command": script_command(), "fiberdesign_version": __version__,
                                                "base": base.to_dict(), "seeds": args.seeds,
                                                "first_seed": args.first_seed, "loadings": args.loadings,
                                                "diameters_in": args.diameters, "lengths_mm": lengths}, indent=2))


def ladder_tables(ok):
    """(cells: seeds bridged per diameter, length and loading; least: the least loading per ladder) from the
    finished runs ``ok`` (a column ``bridged``)."""
    import pandas as pd

    cells = (ok.groupby([*LADDER, "loading"])
             .agg(bridged=("bridged", "sum"), runs=("bridged", "size"), fraction=("bridged", "mean")).reset_index())
    cells["bridges"] = cells.fraction >= 0.5
    rows = []
    for (diameter, length), at in ok.groupby(LADDER):
        ladder = cells[(cells.restriction_diameter_in == diameter) & (cells.fiber_length_mm == length)]
        fit = logistic_half_point(at.loading, at.bridged)
        rows.append({"restriction_diameter_in": diameter, "fiber_length_mm": length,
                     "fiber_length_over_diameter": length * MM / (diameter * INCH),
                     "least_loading": least_loading(ladder, diameter, "restriction_diameter_in"),
                     "least_loading_logistic": fit["value"], "least_loading_logistic_95_low": fit["low"],
                     "least_loading_logistic_95_high": fit["high"], "logistic_slope": fit["slope"],
                     "plugs": int(at.bridged.sum()), "runs": len(at)})
    return cells, pd.DataFrame(rows)


def plot(cells, least, path) -> None:
    """The share of seeds bridged against the loading at each diameter (exact 95 % bars), and the least
    loading from the logistic fit against the diameter."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    along = moved(cells)
    unit = "mm" if along == "fiber_length_mm" else "in"
    fig, (ax, right) = plt.subplots(1, 2, figsize=(11, 4.5))
    for value, at in cells.groupby(along):
        low, high = proportion_error_bars(at.bridged, at.runs)
        ax.errorbar(at.loading, at.fraction, yerr=[low, high], fmt="o-", capsize=3, label=f"{value:g} {unit}")
    ax.set_xscale("log")
    ax.set_xticks(sorted(cells.loading.unique()), [f"{v:g}" for v in sorted(cells.loading.unique())])
    ax.set_xticks([], minor=True)
    ax.set(xlabel="fiber loading, g/L", ylabel="share of seeds with a permanent plug", ylim=(-0.03, 1.03))
    ax.legend(title="fiber length" if unit == "mm" else "restriction", fontsize=8)
    fitted = least.dropna(subset=["least_loading_logistic_95_low"])
    right.errorbar(fitted[along], fitted.least_loading_logistic,
                   yerr=[fitted.least_loading_logistic - fitted.least_loading_logistic_95_low,
                         fitted.least_loading_logistic_95_high - fitted.least_loading_logistic],
                   fmt="ks", capsize=4, label="half the runs bridge (logistic fit, 95 %)")
    right.set(xlabel="fiber length, mm" if unit == "mm" else "restriction diameter, in",
              ylabel="least loading, g/L", yscale="log")
    right.axhline(max(cells.loading), color="grey", ls=":", lw=1, label="largest loading run")
    for row in least[~least.index.isin(fitted.index)].itertuples():  # no half point inside the loadings run
        right.annotate(f"{row.plugs}/{row.runs} bridged", (getattr(row, along), max(cells.loading)),
                       textcoords="offset points", xytext=(0, -14), ha="center", fontsize=8)
    span = (least[along].max() - least[along].min()) or 1.0
    right.set_xlim(least[along].min() - 0.1 * span, least[along].max() + 0.1 * span)
    right.legend(fontsize=8)
    fixed = (f"{cells.restriction_diameter_in.iloc[0]:g} in restriction" if unit == "mm"
             else f"{cells.fiber_length_mm.iloc[0]:g} mm fibers")
    what = "the fiber length" if unit == "mm" else "the restriction diameter"
    fig.suptitle(f"Least loading against {what} (60 cP, 1 kg/s, {fixed})", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
