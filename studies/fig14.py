"""The paper's Fig. 14: least fiber loading that bridges, against the flow rate, at Table 4 conditions.

Usage::

    python studies/fig14.py --base studies/fig14_base.toml --out out/fig14 \\
        [--loadings 5 10 15 20 30] [--rates 0.5 1 2] [--seeds 3] [--workers 2]

Every (rate, loading) cell runs with several seeds; a cell bridges when at
least half of its seeds end with a ``permanent`` plug (the plug that holds and
diverts; plugs that clear do not count, as in :mod:`table3`). The least loading
that bridges at a rate is the lowest loading of that rate from which every
higher loading bridges too. A second estimate pools all runs of a rate: the
per-fiber bridging hazard (permanent plugs over fibers injected until each
run's plug formed or the run ended) and the loading at which the pumped fibers have an even chance to
bridge (:func:`half_chance_loading`), with its 95 % interval from the exact
Poisson interval of the plug count (:func:`hazard_interval`). A third, which
does not assume a constant chance per fiber: the loading at which half the
runs bridge from a logistic fit in ln(loading) (:func:`logistic_half_point`,
bootstrap interval). The flow rate moves at a fixed pumped volume (the
injection time scales as 1/rate, so every rate sees the same fibers for a
given loading). Reference (paper, Fig. 14 and text): at 1 kg/s the least
loading is 15 g/L in the flow-loop experiment and 17 g/L in the paper's
simulations, and it rises with the rate. Writes ``runs.csv``, ``cells.csv``,
``least_loading.csv``, ``fig14.png`` and ``study.json``. Resumable.
"""

from __future__ import annotations

import argparse
import json
import math

from bridging_statistics import half_chance_loading, hazard_interval, logistic_half_point

EXPERIMENT_LEAST_LOADING = 15.0  # g/L at 1 kg/s (paper, Fig. 14, dashed line)
PAPER_SIMULATION_LEAST_LOADING = 17.0  # g/L at 1 kg/s (paper, Table 4)


def least_loading(cells, rate: float, column: str = "rate") -> float:
    """Lowest loading at ``rate`` (or at this value of another ``column``) from which every higher loading
    bridges (NaN if none does)."""
    at_rate = cells[cells[column] == rate].sort_values("loading")
    least = float("nan")
    for loading, bridges in zip(at_rate.loading[::-1], at_rate.bridges[::-1]):
        if not bridges:
            break
        least = loading
    return least


def main() -> None:
    from fiberdesign.batch import add_study_arguments, open_study, run_all, scene_key

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(parser, "out/fig14", seeds=3)
    parser.add_argument("--loadings", type=float, nargs="+", default=[5, 10, 15, 20, 30], help="g/L")
    parser.add_argument("--rates", type=float, nargs="+", default=[0.5, 1.0, 2.0], help="kg/s")
    args = parser.parse_args()
    import pandas as pd

    from fiberdesign import __version__
    from fiberdesign.provenance import script_command

    base, out, runs_dir = open_study(args)
    jobs, labels = [], []
    volume_time = base.operation.injection_time * base.operation.mass_flow_rate  # kg pumped
    for rate in args.rates:
        for loading in args.loadings:
            for seed in range(args.first_seed, args.first_seed + args.seeds):
                scene = base.replace(seed=seed, operation__mass_flow_rate=rate, operation__fiber_loading=loading,
                                     operation__injection_time=volume_time / rate)
                jobs.append((runs_dir / scene_key(scene), scene))
                labels.append({"rate": rate, "loading": loading})
    done = run_all(jobs, workers=args.workers, label="Fig. 14 grid")
    runs = pd.DataFrame([{**label, **row} for label, row in zip(labels, done.to_dict("records"))])
    runs.to_csv(out / "runs.csv", index=False)
    ok = runs[runs.outcome != "failed"].assign(bridged=lambda r: r.outcome == "permanent")
    cells = (ok.groupby(["rate", "loading"]).agg(fraction=("bridged", "mean"), runs=("bridged", "size"))
             .reset_index())
    cells["bridges"] = cells.fraction >= 0.5
    cells.to_csv(out / "cells.csv", index=False)
    rows = []
    for rate in args.rates:
        at = ok[ok.rate == rate]
        one = base.replace(operation__mass_flow_rate=rate, operation__fiber_loading=1.0,
                           operation__injection_time=volume_time / rate)
        per_loading = one.fiber_injection_rate * one.operation.injection_time  # fibers pumped per g/L
        plugs, exposure = int(at.bridged.sum()), float(at.fibers_before_permanent.sum())
        hazard, even_chance = half_chance_loading(plugs, exposure, per_loading)
        low, high = hazard_interval(plugs, exposure)
        logistic = logistic_half_point(at.loading, at.bridged)
        rows.append({"rate": rate, "least_loading": least_loading(cells, rate), "plugs": plugs,
                     "least_loading_logistic": logistic["value"], "least_loading_logistic_95_low": logistic["low"],
                     "least_loading_logistic_95_high": logistic["high"], "logistic_slope": logistic["slope"],
                     "fibers_exposed": exposure, "plugs_per_1000_fibers": 1000 * hazard,
                     "least_loading_hazard": even_chance,
                     "least_loading_hazard_95_low": math.log(2) / (high * per_loading),
                     "least_loading_hazard_95_high": math.log(2) / (low * per_loading) if low else math.inf})
    least = pd.DataFrame(rows)
    least.to_csv(out / "least_loading.csv", index=False)
    print(cells.pivot(index="loading", columns="rate", values="fraction").to_string())
    print(least.to_string(index=False))
    failed = runs[runs.outcome == "failed"]
    if len(failed):
        print(f"{len(failed)} run(s) failed; reasons in runs.csv")
    _plot(cells, least, out / "fig14.png")
    (out / "study.json").write_text(json.dumps({"command": script_command(),
                                                "fiberdesign_version": __version__, "base": base.to_dict(),
                                                "seeds": args.seeds, "first_seed": args.first_seed,
                                                "loadings": args.loadings,
                                                "rates": args.rates}, indent=2))


def _plot(cells, least, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5))
    points = ax.scatter(cells.rate, cells.loading, c=cells.fraction, cmap="RdYlGn", vmin=0, vmax=1, s=120,
                        edgecolors="k", zorder=3)
    fig.colorbar(points, ax=ax, label="fraction of seeds with a permanent plug")
    finite = least.dropna(subset=["least_loading"])
    ax.plot(finite.rate, finite.least_loading, "ks-", mfc="none", ms=14, label="least loading, >= half the seeds")
    shift = 0.03 * (cells.rate.max() - cells.rate.min() or 1)
    fitted = least.dropna(subset=["least_loading_logistic"])
    ax.errorbar(fitted.rate + shift, fitted.least_loading_logistic,
                yerr=[fitted.least_loading_logistic - fitted.least_loading_logistic_95_low,
                      fitted.least_loading_logistic_95_high - fitted.least_loading_logistic],
                fmt="ko", capsize=4, label="half the runs bridge, logistic fit (95 %)")
    top = cells.loading.max() * 1.1
    for row in least[least.plugs == 0].itertuples():  # nothing bridged: only a lower bound
        ax.annotate(f"none bridged:\n> {row.least_loading_hazard_95_low:.0f} g/L (95 %)",
                    (row.rate, top), xytext=(row.rate - shift, top * 0.8), ha="right", fontsize=8,
                    arrowprops={"arrowstyle": "->"})
    ax.axhline(EXPERIMENT_LEAST_LOADING, color="k", ls="--", lw=1, label="experiment at 1 kg/s (15 g/L)")
    ax.plot([1.0 - shift], [PAPER_SIMULATION_LEAST_LOADING], "bD", label="paper's simulation (17 g/L)")
    ax.set_ylim(0, top * 1.05)
    ax.set_xlabel("mass flow rate, kg/s")
    ax.set_ylabel("fiber loading, g/L")
    ax.set_title("Bridging against flow rate (paper Fig. 14)")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
