"""Calibrate the fiber Young's modulus of the flocculation-zone scene for the paper's Fig. 14.

Usage::

    python studies/calibrate_zone.py --base studies/zone_base.toml --out out/calibrate_zone \\
        [--moduli 150 220 300] [--seeds 20] [--target-loading 15] [--workers 2]

Runs the base scene at its rate (1 kg/s) and at ``--target-loading`` (the
experiment's least bridging loading at 1 kg/s, 15 g/L; paper Fig. 14) for each
Young's modulus (MPa) with several seeds, fits P(permanent plug) against
ln(E) with a logistic curve, and reports the modulus at which half the runs
bridge (95 % bootstrap interval): the calibrated E, with which the least
loading that bridges at 1 kg/s is the experiment's. Writes ``runs.csv``,
``calibration.json`` and ``calibration.png``. Resumable; shares runs with the
other studies through ``--runs``.
"""

from __future__ import annotations

import argparse
import json

from bridging_statistics import logistic_half_point, proportion_error_bars
from fig14 import EXPERIMENT_LEAST_LOADING


def main() -> None:
    from fiberdesign import __version__
    from fiberdesign.batch import add_study_arguments, open_study, run_all, scene_key
    from fiberdesign.provenance import script_command

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(parser, "out/calibrate_zone", seeds=20)
    parser.add_argument("--moduli", type=float, nargs="+", default=[150, 220, 300], help="MPa")
    parser.add_argument("--target-loading", type=float, default=EXPERIMENT_LEAST_LOADING, help="g/L")
    args = parser.parse_args()
    import pandas as pd

    base, out, runs_dir = open_study(args)
    jobs, labels = [], []
    for seed in range(args.first_seed, args.first_seed + args.seeds):
        for modulus in args.moduli:
            scene = base.replace(seed=seed, fiber__youngs_modulus=modulus * 1e6,
                                 operation__fiber_loading=args.target_loading)
            jobs.append((runs_dir / scene_key(scene), scene))
            labels.append({"youngs_modulus_MPa": modulus})
    done = run_all(jobs, workers=args.workers, label="E calibration")
    runs = pd.DataFrame([{**label, **row} for label, row in zip(labels, done.to_dict("records"))])
    runs = runs.sort_values(["youngs_modulus_MPa", "seed"])
    runs.to_csv(out / "runs.csv", index=False)
    ok = runs[runs.outcome != "failed"].assign(bridged=lambda r: r.outcome == "permanent")
    levels = ok.groupby("youngs_modulus_MPa").bridged.agg(["sum", "size"]).reset_index()
    fit = logistic_half_point(ok.youngs_modulus_MPa, ok.bridged)  # the same fit as Fig. 14, in ln(E)
    print(levels.to_string(index=False))
    print(f"half the runs bridge at {args.target_loading:g} g/L for E = {fit['value']:.0f} MPa "
          f"(95 %: {fit['low']:.0f}-{fit['high']:.0f}; slope d logit / d ln E = {fit['slope']:.2f})")
    (out / "calibration.json").write_text(json.dumps({
        "command": script_command(), "fiberdesign_version": __version__, "base": base.to_dict(),
        "target_loading_g_per_L": args.target_loading, "seeds": args.seeds, "first_seed": args.first_seed,
        "levels": levels.to_dict("records"), "youngs_modulus_MPa": fit["value"],
        "youngs_modulus_95_MPa": [fit["low"], fit["high"]], "logit_slope_per_ln_E": fit["slope"],
        "failed": int((runs.outcome == "failed").sum())}, indent=2, default=float))
    _plot(levels, fit, args.target_loading, out / "calibration.png")


def _plot(levels, fit, loading, path):
    import math

    import matplotlib
    import numpy as np

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.5, 4.5))
    frac = levels["sum"] / levels["size"]
    ax.errorbar(levels.youngs_modulus_MPa, frac, yerr=proportion_error_bars(levels["sum"], levels["size"]),
                fmt="ko", capsize=4, label="runs with a permanent plug (95 %)")
    if math.isfinite(fit["value"]):
        e = np.geomspace(levels.youngs_modulus_MPa.min() * 0.7, levels.youngs_modulus_MPa.max() * 1.3, 100)
        ax.plot(e, 1 / (1 + (fit["value"] / e) ** fit["slope"]), "b-", label="logistic fit in ln E")
        ax.axvspan(fit["low"], fit["high"], color="b", alpha=0.1, label="E at half chance (95 %)")
    ax.axhline(0.5, color="k", lw=0.8, ls=":")
    ax.set_xscale("log")
    ax.set_xlabel("fiber Young's modulus, MPa")
    ax.set_ylabel("fraction of seeds")
    ax.set_title(f"Calibration at {loading:g} g/L, 1 kg/s (flocculation zone)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
