"""Numerical stability under extreme inputs: every run completes bounded or stops named, none hangs.

Usage::

    python benchmarks/stability.py [--out benchmarks/results/stability] [--runs out/stability/runs]
        [--multipliers 0.5 1 2 3 5] [--steps 20000] [--budget 600] [--workers 2]

Corners: every combination of viscosity 0.5 and 1000 cP, mass flow rate 0.01 and 5 kg/s, Young's
modulus 0.1 and 500 MPa (the bonds' modulus) and cohesion off and 100 J/m², at 60 g/L of fiber, plus
the paper's Table 4 scene (17 g/L) as a middle point. Fibers enter as pre-formed flocs, so contacts,
bonds and cohesion are loaded as soon as the first floc is in. Each corner runs at time steps of
``--multipliers`` x its automatic step (Numerics.timestep_safety = 0.15 x multiplier), for the same
simulated time: until the first floc is due, then ``--steps`` automatic steps.

Each run is a subprocess with a wall-clock budget (``--budget`` s; past it the run is killed and
counted as a hang). It ends as one of:

* ``completed``: energy and bond strain stayed bounded (the stability guard's checks held at every
  chunk); the largest bond strain and the largest kinetic energy are recorded, and the result is
  checked for NaN;
* ``unstable``: SimulationUnstable, with its cause (the guard, or LAMMPS losing atoms);
* ``refused``: InputError before the engine starts (input outside what the model supports);
* ``failed``: any other error, with its type and message (a flow solve that did not converge).

The empirical stability limit of a corner is the largest multiplier up to which every run
completed. Writes ``runs.csv``, ``corners.csv`` (the summary table, also printed) and
``summary.json``. Resumable: finished runs are kept.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from pathlib import Path

AUTO_SAFETY = 0.15  # the automatic step: the accurate preset's, and the default
CORNERS = {"viscosity": (0.0005, 1.0), "mass_flow_rate": (0.01, 5.0), "youngs_modulus": (0.1e6, 500e6),
           "cohesion": (0.0, 100.0)}
LOADING = 60.0  # g/L
RESULT = "stability.json"


def corner_scenes():
    """(name, scene) for every corner and the Table 4 middle point."""
    from fiberdesign import Scene

    base = Scene().replace(operation__injection_mode="flocs")
    out = [("table4 17 g/L", base)]
    for mu, q, e, w in itertools.product(*CORNERS.values()):
        name = f"{mu * 1e3:g} cP, {q:g} kg/s, {e / 1e6:g} MPa, cohesion {w:g}"
        out.append((name, base.replace(fluid__viscosity=mu, operation__mass_flow_rate=q, fiber__youngs_modulus=e,
                                       fiber__cohesion=w, operation__fiber_loading=LOADING)))
    return out


def run_one(folder: Path) -> dict:
    """Run the job in ``folder`` (scene.toml, job.json); write and return its record."""
    import warnings

    warnings.simplefilter("ignore")
    import numpy as np

    from fiberdesign import Scene
    from fiberdesign.errors import InputError, SimulationUnstable
    from fiberdesign.run import simulate

    job = json.loads((folder / "job.json").read_text())
    scene = Scene.from_toml(folder / "scene.toml")
    record = {"status": None, "cause": "", "error": ""}
    start = time.perf_counter()
    try:
        result = simulate(scene, folder / "run", max_time=job["max_time_s"], early_stop=False, plot=False)
    except SimulationUnstable as err:
        record.update(status="unstable", cause=err.cause, error=str(err))
    except InputError as err:
        record.update(status="refused", cause=f"{err.where}: {err.constraint}", error=str(err))
    except Exception as err:  # recorded with its type, never dropped
        record.update(status="failed", cause=type(err).__name__, error=str(err)[:500])
    else:
        series, meta = result.series, result.metadata
        numeric = series.drop(columns=["front_x"], errors="ignore").select_dtypes("number").to_numpy(float)
        values = [result.time_to_bridge] if result.time_to_bridge is not None else []
        record.update(status="completed", steps=int(round(meta["simulated_time_s"] / meta["timestep_s"])),
                      timestep_s=meta["timestep_s"], simulated_time_s=meta["simulated_time_s"],
                      outcome=result.outcome, fibers_injected=meta["fibers_injected"],
                      largest_bond_strain=float(series.largest_bond_strain.max()) if len(series) else 0.0,
                      largest_kinetic_energy_J=float(series.kinetic_energy.max()) if len(series) else 0.0,
                      nan_in_result=bool(not np.isfinite(numeric).all() or not all(map(math.isfinite, values))))
    record["wall_time_s"] = time.perf_counter() - start
    (folder / RESULT).write_text(json.dumps(record, indent=2))
    return record


def launch(folder: Path, budget: float) -> dict:
    """Run ``folder``'s job in a subprocess; a run past ``budget`` s is killed and recorded as a hang."""
    if (folder / RESULT).exists():
        return json.loads((folder / RESULT).read_text())
    start = time.perf_counter()
    try:
        done = subprocess.run([sys.executable, __file__, "--one", str(folder)], capture_output=True, text=True,
                              timeout=budget)
    except subprocess.TimeoutExpired:
        record = {"status": "hang", "cause": f"no result within {budget:g} s of wall time", "error": "",
                  "wall_time_s": time.perf_counter() - start}
    else:
        if (folder / RESULT).exists():
            return json.loads((folder / RESULT).read_text())
        record = {"status": "failed", "cause": f"worker exited with code {done.returncode}",
                  "error": done.stderr[-500:], "wall_time_s": time.perf_counter() - start}
    (folder / RESULT).write_text(json.dumps(record, indent=2))
    return record


def corner_table(runs):
    """One row per corner: status by multiplier, the empirical limit (largest multiplier up to which
    every run completed; a lower bound when all did) and whether the automatic step (x1) is within it
    and at least half of it."""
    import pandas as pd

    corners = []
    for (c, name), group in runs.groupby(["corner", "name"], sort=True):
        group = group.sort_values("multiplier")
        ok = group.status.eq("completed").to_numpy()
        limit = max((m for m, good in zip(group.multiplier, ok.cumprod().astype(bool)) if good), default=None)
        first_bad = group[~ok].head(1)
        corners.append({
            "corner": c, "name": name, "controlling_limit": group.controlling_limit.iloc[0],
            "auto_timestep_s": group.auto_timestep_s.iloc[0],
            **{f"x{m:g}": s for m, s in zip(group.multiplier, group.status)},
            "empirical_limit_x_auto": limit,
            "limit_is_lower_bound": bool(ok.all()),
            "auto_within_limit": limit is not None and limit >= 1,
            "auto_at_least_half_limit": limit is not None and limit <= 2 and not ok.all(),
            "first_failure": "" if first_bad.empty else f"x{first_bad.multiplier.iloc[0]:g} "
                             f"{first_bad.status.iloc[0]}: {first_bad.cause.iloc[0]}",
            "largest_bond_strain": group["largest_bond_strain"].max() if "largest_bond_strain" in group else None,
        })
    return pd.DataFrame(corners)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="benchmarks/results/stability")
    parser.add_argument("--runs", default="out/stability/runs")
    parser.add_argument("--multipliers", type=float, nargs="+", default=[0.5, 1, 2, 3, 5])
    parser.add_argument("--steps", type=int, default=20000, help="simulated time, in automatic steps")
    parser.add_argument("--budget", type=float, default=600.0, help="wall seconds per run before it counts as a hang")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rotational-inertia", type=float, default=1.0,
                        help="Numerics.rotational_inertia of every run (the step's rotation limit rises by its "
                             "square root: a larger automatic step)")
    parser.add_argument("--one", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        run_one(Path(args.one))
        return
    import pandas as pd
    from tqdm import tqdm

    import numpy as np

    from fiberdesign import __version__
    from fiberdesign.injection import Injector
    from fiberdesign.provenance import script_command
    from fiberdesign.timestep import automatic_timestep, limits_for_scene

    out, root = Path(args.out), Path(args.runs)
    out.mkdir(parents=True, exist_ok=True)
    jobs = []
    for c, (name, scene) in enumerate(corner_scenes()):
        scene = scene.replace(numerics__rotational_inertia=args.rotational_inertia)
        limits = limits_for_scene(scene)
        auto = automatic_timestep(limits, AUTO_SAFETY)
        first_floc = Injector(scene, np.random.default_rng(scene.seed)).floc_size / scene.fiber_injection_rate
        for m in args.multipliers:
            folder = root / f"corner{c:02d}-x{m:g}"
            folder.mkdir(parents=True, exist_ok=True)
            s = scene.replace(numerics__timestep_safety=AUTO_SAFETY * m)
            s.to_toml(folder / "scene.toml")
            (folder / "job.json").write_text(json.dumps({"max_time_s": first_floc + args.steps * auto,
                                                         "multiplier": m}))
            jobs.append({"corner": c, "name": name, "multiplier": m, "folder": folder, "auto_timestep_s": auto,
                         "controlling_limit": limits.controlling, "critical_s": limits.critical})
    rows = []
    with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool, \
            tqdm(total=len(jobs), desc="stability runs", unit="run", file=sys.stderr) as bar:
        futures = {pool.submit(launch, job["folder"], args.budget): job for job in jobs}
        for future in as_completed(futures):
            job, record = futures[future], future.result()
            rows.append({**{k: v for k, v in job.items() if k != "folder"}, "folder": str(job["folder"]), **record})
            bar.set_postfix_str(f"{job['name']} x{job['multiplier']:g}: {record['status']}")
            bar.update()
    runs = pd.DataFrame(rows).sort_values(["corner", "multiplier"]).reset_index(drop=True)
    runs.to_csv(out / "runs.csv", index=False)

    corners = corner_table(runs)
    corners.to_csv(out / "corners.csv", index=False)
    counts = runs.status.value_counts().to_dict()
    nan = int(runs.get("nan_in_result", pd.Series(dtype=bool)).fillna(False).astype(bool).sum())
    unnamed = int((runs.status.isin(["unstable", "refused", "failed"]) & runs.cause.fillna("").eq("")).sum())
    with pd.option_context("display.width", 250, "display.max_colwidth", 60):
        print(corners.drop(columns=["corner", "auto_timestep_s"]).to_string(index=False))
    print(f"{len(runs)} runs: {counts}; NaN results {nan}; hangs {counts.get('hang', 0)}; unnamed failures {unnamed}")
    (out / "summary.json").write_text(json.dumps({
        "command": script_command(), "fiberdesign_version": __version__,
        "multipliers": args.multipliers, "steps": args.steps, "budget_s": args.budget, "auto_safety": AUTO_SAFETY,
        "rotational_inertia": args.rotational_inertia,
        "counts": counts, "nan_results": nan, "hangs": counts.get("hang", 0), "unnamed_failures": unnamed,
        "corners": corners.to_dict("records")}, indent=2, default=str))


if __name__ == "__main__":
    main()
