"""Two-way coupling cost: the same scene one-way and two-way, side by side, on this machine.

Usage::

    python benchmarks/coupling_cost.py [--scene TOML] [--injection-time 0.02] [--intervals 200 1000]
                                       [--resolution 1] [--json FILE]

Runs the scene (default: Table 4 with 0.02 s of injection, 9 fibers) one-way, then two-way with an
exchange every N steps for each N of ``--intervals``, all on the same flow grid (``--resolution`` x the
default), and prints for each: wall time, its ratio to the one-way run, the number of exchanges and the
mean cost of one, the outcome, the pressure drop's peak over the clean flow's, and the momentum
balance. The issue's target is two-way <= 2 x one-way (the paper: about 6 x).
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
import warnings
from pathlib import Path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scene", help="scene TOML (default: Table 4)")
    parser.add_argument("--injection-time", type=float, default=0.02, help="s of fiber injection (default 0.02)")
    parser.add_argument("--intervals", type=int, nargs="+", default=[200, 1000], help="steps between exchanges")
    parser.add_argument("--resolution", type=float, default=1.0, help="flow grid, x the default")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import flowfield
    from fiberdesign import Scene
    from fiberdesign.run import simulate

    base = (Scene.from_toml(args.scene) if args.scene else Scene()).replace(
        operation__injection_time=args.injection_time)
    flow = flowfield.solve(base.geometry, base.fluid, base.operation.mass_flow_rate, resolution=args.resolution)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for mode, interval in [("one-way", None)] + [("two-way", n) for n in args.intervals]:
            scene = base.replace(numerics__coupling=mode, **({"numerics__coupling_interval": interval}
                                                             if interval else {}))
            start = time.perf_counter()
            result = simulate(scene, Path(tmp) / f"{mode}-{interval}", flow=flow, plot=False)
            wall = time.perf_counter() - start
            summary = result.metadata.get("two_way") or {}
            exchanges = summary.get("exchanges", 0)
            rows.append({"mode": mode, "interval_steps": interval, "wall_s": wall, "outcome": result.outcome,
                         "exchanges": exchanges,
                         "peak_pressure_ratio": (summary.get("pressure_drop_max_Pa") or flow.pressure_drop)
                         / flow.pressure_drop,
                         "momentum_residual": summary.get("momentum_residual_relative")})
    one = rows[0]["wall_s"]
    print(f"scene: {base.operation.fiber_loading:g} g/L, {base.operation.mass_flow_rate:g} kg/s, "
          f"{base.fluid.viscosity * 1e3:g} cP, {args.injection_time:g} s of injection; flow grid "
          f"{flow.metadata['cells']} cells")
    print(f"{'run':<22}{'wall s':>9}{'x one-way':>11}{'exchanges':>11}{'extra s/exch':>13}{'peak dp':>9}"
          f"{'momentum':>11}  outcome")
    for r in rows:
        name = r["mode"] + (f", every {r['interval_steps']}" if r["interval_steps"] else "")
        per = (r["wall_s"] - one) / r["exchanges"] if r["exchanges"] else float("nan")
        residual = "-" if r["momentum_residual"] is None else f"{r['momentum_residual']:.1e}"
        print(f"{name:<22}{r['wall_s']:>9.1f}{r['wall_s'] / one:>11.1f}{r['exchanges']:>11}{per:>13.2f}"
              f"{r['peak_pressure_ratio']:>9.2f}{residual:>11}  {r['outcome']}")
    if args.json:
        Path(args.json).write_text(json.dumps({"rows": rows, "one_way_s": one}, indent=1))


if __name__ == "__main__":
    main()
