"""Grid convergence of the pressure drop: three grids, observed order, Richardson value.

Usage::

    python benchmarks/flow_grid.py [--rate KG_S] [--factors 2 2.8284 4] [--json FILE]
    python benchmarks/flow_grid.py --radial --factors 1 2 4     # refine across the pipe only

The grids are the default grading refined by the given factors (the default
grid is factor 2); with a constant ratio r between them the observed order is
p = ln((f1 - f2) / (f2 - f3)) / ln r and the Richardson value
f_R = f3 + (f3 - f2) / (r^p - 1) (Roache, "Verification and Validation in
Computational Science and Engineering", 1998).
"""

from __future__ import annotations

import argparse
import json
import math
import time
import warnings
from pathlib import Path

MIN_ORDER = 0.5  # below this the increments are not in an asymptotic (power-law) range


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--factors", type=float, nargs=3, default=[2.0, 2 * math.sqrt(2), 4.0])
    parser.add_argument("--rate", type=float, default=None, help="mass flow rate, kg/s (default: Table 4, 1 kg/s)")
    parser.add_argument("--radial", action="store_true",
                        help="refine the cells across the pipe only (factors of the default grid's radial count)")
    parser.add_argument("--json", help="also write the figures to this file")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    from fiberdesign import flowfield
    from fiberdesign.flowfield.grid import GridSpec

    from fiberdesign import Scene

    scene = Scene()
    if args.rate is not None:
        scene = scene.replace(operation__mass_flow_rate=args.rate)
    re = flowfield.reynolds_numbers(scene.geometry, scene.fluid, scene.operation.mass_flow_rate)
    print(f"{scene.operation.mass_flow_rate:g} kg/s, {scene.fluid.viscosity * 1e3:g} cP: "
          f"throat Reynolds number {re['reynolds_throat']:.0f}")
    rows = []
    from dataclasses import replace

    from fiberdesign.flowfield.api import DEFAULT_GRID

    for k in args.factors:
        spec = (replace(DEFAULT_GRID, radial=int(round(DEFAULT_GRID.radial * k))) if args.radial
                else GridSpec().refine(k))
        start = time.perf_counter()
        field = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate, resolution=spec,
                                cache=False)
        rows.append({"factor": k, "cells": spec.cells, "pressure_drop_Pa": field.pressure_drop,
                     "centreline_drop_Pa": float(field.p[0, 0]),
                     "iterations": field.metadata["iterations"], "wall_s": time.perf_counter() - start})
        print(f"factor {k:6.3f}: {spec.cells:6d} cells, dp = {field.pressure_drop / 1e3:9.3f} kPa "
              f"(centreline {field.p[0, 0] / 1e3:9.3f} kPa), "
              f"{rows[-1]['iterations']} iterations, {rows[-1]['wall_s']:.1f} s", flush=True)
    ratio = args.factors[1] / args.factors[0]
    result = {"grids": rows, "ratio": ratio, "mass_flow_rate": scene.operation.mass_flow_rate, **re}
    for name, label in (("pressure_drop_Pa", "inlet-mean dp"), ("centreline_drop_Pa", "centreline dp")):
        f1, f2, f3 = (row[name] for row in rows)
        spread = max(f1, f2, f3) / min(f1, f2, f3) - 1
        entry = {"spread": spread}
        order = (math.log((f1 - f2) / (f2 - f3)) / math.log(ratio)
                 if (f1 - f2) * (f2 - f3) > 0 else float("nan"))
        entry["increments_Pa"] = [f2 - f1, f3 - f2]
        if order >= MIN_ORDER:
            richardson = f3 + (f3 - f2) / (ratio**order - 1)
            default = rows[0][name]  # the first (coarsest) grid
            entry.update(observed_order=order, richardson_Pa=richardson, default_error=default / richardson - 1)
            print(f"{label}: observed order {order:.2f}; Richardson {richardson / 1e3:.3f} kPa; default grid "
                  f"(factor {args.factors[0]:g}) off by {100 * (default / richardson - 1):+.2f} % (target within 2 %)")
        else:
            print(f"{label}: increments {f2 - f1:+.4g}, {f3 - f2:+.4g} Pa do not shrink like a power of h "
                  f"(order {order:.2f} < {MIN_ORDER}): no Richardson value; the three grids agree within "
                  f"{100 * spread:.2f} %")
        result[label.replace(" ", "_").replace("-", "_")] = entry
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
