"""Two-way coupling cost: the same scene one-way, auto and two-way, side by side, on this machine.

Usage::

    python benchmarks/coupling_cost.py [--scene TOML] [--seed 1] [--injection-time S] [--reference]
                                       [--out out/coupling_cost]

Runs the scene (default: the calibrated Table 4 scene with the flocculation zone,
``studies/two_way_base.toml``, seed 1, whose one-way run bridges) one-way, then
``auto`` and ``two-way`` with the scene's coupling numerics, all on the same flow
field, and with ``--reference`` two-way again re-solving the flow at every check
(``coupling_tolerance = 0``): the accuracy reference for the skipped re-solves.
Prints for each: wall time, its ratio to the one-way run, checks and re-solves
and the time in re-solves, the outcome and time to bridge, the pressure drop's
peak and last value over the clean flow's, the outcome read from the pressure
and the momentum balance. Writes ``runs.csv`` and ``pressure.png`` (the pressure
drop against time of every run) to ``--out``. The issue's target is two-way
<= 2 x one-way (the paper: about 6 x).
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", default="studies/two_way_base.toml", help="scene TOML")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--injection-time", type=float, help="s of fiber injection (default: the scene's)")
    parser.add_argument("--reference", action="store_true",
                        help="also two-way with a re-solve at every check (coupling_tolerance 0)")
    parser.add_argument("--out", default="out/coupling_cost", help="folder for runs.csv, pressure.png, run folders")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import pandas as pd

    from fiberdesign import flowfield
    from fiberdesign import Scene
    from fiberdesign.run import simulate

    base = Scene.from_toml(args.scene).replace(seed=args.seed)
    if args.injection_time:
        base = base.replace(operation__injection_time=args.injection_time)
    flow = flowfield.solve(base.geometry, base.fluid, base.operation.mass_flow_rate)
    out = Path(args.out)
    runs = [("one-way", {}), ("auto", {}), ("two-way", {})]
    if args.reference:
        runs.append(("two-way, tolerance 0", {"numerics__coupling_tolerance": 0.0}))
    rows, series = [], {}
    for name, extra in runs:
        scene = base.replace(numerics__coupling=name.split(",")[0], **extra)
        start = time.perf_counter()
        result = simulate(scene, out / name.replace(", ", "_").replace(" ", "_"), flow=flow)
        wall = time.perf_counter() - start
        s = result.metadata.get("two_way") or {}
        signal = s.get("pressure_signal") or {}
        rows.append({"run": name, "wall_s": wall, "outcome": result.outcome, "time_to_bridge_s": result.time_to_bridge,
                     "simulated_s": result.metadata["simulated_time_s"], "checks": s.get("checks", 0),
                     "resolves": s.get("exchanges", 0), "resolve_time_s": s.get("resolve_time_s", 0.0),
                     "switched_on_s": s.get("switched_on_at_s"), "tolerance": s.get("tolerance"),
                     "peak_dp_ratio": (s.get("pressure_drop_max_Pa") or flow.pressure_drop) / flow.pressure_drop,
                     "last_dp_ratio": float(result.series.pressure_drop_Pa.iloc[-1]) / flow.pressure_drop,
                     "pressure_outcome": signal.get("outcome", "-"),
                     "momentum_residual": s.get("momentum_residual_relative")})
        series[name] = result.series[["time", "pressure_drop_Pa"]]
    one = rows[0]["wall_s"]
    for r in rows:
        r["ratio"] = r["wall_s"] / one
    table = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "runs.csv", index=False)
    print(f"scene {args.scene}, seed {args.seed}: {base.operation.fiber_loading:g} g/L, "
          f"{base.operation.mass_flow_rate:g} kg/s, {base.fluid.viscosity * 1e3:g} cP, E "
          f"{base.fiber.youngs_modulus / 1e6:g} MPa, {base.operation.injection_time:g} s of injection; flow grid "
          f"{flow.metadata['cells']} cells, clean pressure drop {flow.pressure_drop / 1e3:.1f} kPa; check every "
          f"{base.numerics.coupling_interval} steps, tolerance {base.numerics.coupling_tolerance:g}")
    print(f"{'run':<22}{'wall s':>8}{'x one':>7}{'checks':>8}{'solves':>8}{'solve s':>8}{'on at s':>8}"
          f"{'bridged s':>10}{'peak dp':>8}{'last dp':>8}  outcome / from pressure   momentum")
    for r in rows:
        on = "-" if r["switched_on_s"] is None or r["run"] == "one-way" else f"{r['switched_on_s']:.3f}"
        ttb = "-" if r["time_to_bridge_s"] is None else f"{r['time_to_bridge_s']:.3f}"
        residual = "-" if r["momentum_residual"] is None else f"{r['momentum_residual']:.1e}"
        print(f"{r['run']:<22}{r['wall_s']:>8.1f}{r['ratio']:>7.2f}{r['checks']:>8}{r['resolves']:>8}"
              f"{r['resolve_time_s']:>8.1f}{on:>8}{ttb:>10}{r['peak_dp_ratio']:>8.2f}{r['last_dp_ratio']:>8.2f}"
              f"  {r['outcome']} / {r['pressure_outcome']}   {residual}")
    _plot(series, flow.pressure_drop, out / "pressure.png", f"{args.scene}, seed {args.seed}")
    (out / "benchmark.json").write_text(json.dumps({"scene": args.scene, "seed": args.seed, "rows": rows},
                                                   indent=1, default=str))
    print(f"wrote {out / 'runs.csv'}, {out / 'pressure.png'}")


def _plot(series, clean, path, title):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for name, s in series.items():
        ax.plot(s.time, s.pressure_drop_Pa / 1e3, label=name, lw=1.2)
    ax.axhline(clean / 1e3, color="0.6", ls=":", lw=1, label="clean flow")
    ax.set_xlabel("time from the start of injection, s")
    ax.set_ylabel("inlet - outlet pressure drop, kPa")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    main()
