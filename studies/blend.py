"""Fiber-particle blends: the fraction of runs that bridge against the particles' share of a fixed loading.

Usage::

    python studies/blend.py --base studies/zone_e220_base.toml --out studies/results/blend --runs out/runs \\
        [--shares 0 0.25 0.5 0.75 1] [--particle-diameter 2.1e-3] [--loading 15] [--seeds 12] [--workers 2]

At the calibrated Table 4 scene (the Fig. 14 study's base: 60 cP, 1 kg/s, the flocculation zone) and a fixed
total loading, one particle species of ``--particle-diameter`` (default a third of the 6.35 mm throat) and
the fiber's density takes ``share`` of the loading by mass, the fibers the rest (``Scene.particles``). Each
share runs ``--seeds`` seeds; a run bridges when it ends with a permanent plug (the outcome's rule, as in
:mod:`fig14`). Writes ``runs.csv`` (each run, its outcome and the plug's make-up), ``shares.csv`` (per share:
the runs, the fraction that bridge with its 95 % Clopper-Pearson interval, and the mean make-up of the
plugs that held), ``blend.png`` and ``study.json``. Resumable: the run folders are named by scene.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def make_up(folder: str) -> dict:
    """The plug's make-up of a run folder (``metadata.species``): bodies of each species held; a run of
    fibers alone records no species, and its plug is its ``fibers_in_plug``."""
    path = Path(folder) / "result.json"
    if not path.exists():
        return {}
    result = json.loads(path.read_text())
    species = result["metadata"].get("species")
    if not species:
        return {"in_plug_fiber": result.get("fibers_in_plug", 0)}
    return {f"in_plug_{name}": record["in_plug"] for name, record in species.items()}


def main() -> None:
    import pandas as pd
    from scipy import stats

    from fiberdesign import __version__
    from fiberdesign.batch import add_study_arguments, open_study, run_all, scene_key
    from fiberdesign.outcome import ends_plugged
    from fiberdesign.provenance import script_command
    from fiberdesign.scene import Particles

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_study_arguments(parser, "out/blend", seeds=12)
    parser.add_argument("--shares", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75, 1.0],
                        help="the particles' share of the loading, by mass")
    parser.add_argument("--particle-diameter", type=float, default=2.1e-3, help="m (default: a third of the throat)")
    parser.add_argument("--loading", type=float, default=15.0, help="total loading, g/L")
    args = parser.parse_args()
    base, out, runs_dir = open_study(args)
    base = base.replace(operation__fiber_loading=args.loading)
    jobs, labels = [], []
    for share in args.shares:
        particles = ((Particles(diameter=args.particle_diameter, density=base.fiber.density, share=share),)
                     if share else ())
        for seed in range(args.first_seed, args.first_seed + args.seeds):
            scene = base.replace(seed=seed, particles=particles)
            jobs.append((runs_dir / scene_key(scene), scene))
            labels.append({"share": share})
    done = run_all(jobs, workers=args.workers, label="blend study")
    runs = pd.DataFrame([{**label, **row, **make_up(row["folder"])}
                         for label, row in zip(labels, done.to_dict("records"))])
    runs.to_csv(out / "runs.csv", index=False)
    ok = runs[runs.outcome != "failed"].assign(bridged=lambda r: ends_plugged(r.outcome))
    rows = []
    for share, group in ok.groupby("share"):
        k, n = int(group.bridged.sum()), len(group)
        ci = stats.binomtest(k, n).proportion_ci(confidence_level=0.95, method="exact")
        held = group[group.bridged]
        row = {"share": share, "runs": n, "bridged": k, "fraction": k / n, "fraction_95_low": ci.low,
               "fraction_95_high": ci.high}
        for column in [c for c in runs.columns if c.startswith("in_plug_")]:
            row[f"mean_{column}"] = float(held[column].mean()) if len(held) and column in held else float("nan")
        rows.append(row)
    shares = pd.DataFrame(rows)
    shares.to_csv(out / "shares.csv", index=False)
    print(shares.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    failed = runs[runs.outcome == "failed"]
    if len(failed):
        print(f"{len(failed)} run(s) failed; reasons in runs.csv", file=sys.stderr)
    plot(shares, out / "blend.png", args)
    (out / "study.json").write_text(json.dumps({
        "command": script_command(), "fiberdesign_version": __version__,
        "base": base.to_dict(), "shares": args.shares, "particle_diameter_m": args.particle_diameter,
        "loading_g_per_L": args.loading, "seeds": args.seeds, "first_seed": args.first_seed}, indent=2))


def plot(shares, path: Path, args) -> None:
    from fiberdesign.figures import figure_and_axes, finish

    fig, ax = figure_and_axes(figsize=(7, 4.5))
    ax.errorbar(100 * shares.share, shares.fraction, yerr=[shares.fraction - shares.fraction_95_low,
                                                         shares.fraction_95_high - shares.fraction],
                fmt="ko-", capsize=4, label="fraction of runs with a permanent plug (95 %, Clopper-Pearson)")
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(f"particles' share of the {args.loading:g} g/L loading, % by mass "
                  f"({args.particle_diameter * 1e3:.2g} mm particles)")
    ax.set_ylabel("fraction that bridge")
    ax.set_title("Fiber-particle blends at the calibrated Table 4 scene")
    ax.legend(fontsize=8)
    finish(fig, path)


if __name__ == "__main__":
    main()
