"""Zone and two-way runs with the compiled fix on 1 and 2 MPI ranks: outcomes, momentum and wall time.

Usage::

    python benchmarks/ranks_agreement.py [--base data/campaign/base.toml] [--scenes 20]
        [--injection-time 0.5] [--out out/ranks]

Scenes: the 20 Sobol scenes of ``benchmarks/cheapest_setting.py`` (loading 5-30 g/L, rate 0.5-2 kg/s,
modulus x0.5-x2, viscosity 20-200 cP, one pumped volume) around the calibrated flocculation-zone scene;
every second one two-way coupled. Each runs with ``FIBERDESIGN_FORCES=fix`` (``fiberdesign run --np 1`` and
``--np 2``, one after the other, nothing else on the machine's two cores). The two are different draws of
the same physics (the decomposition changes the order of sums, and a run amplifies round-off), so they are
compared in distribution: the runs whose outcome agrees, and Fisher's exact test on bridged or not (ends
plugged, the model's label) between the two sets. Two-way runs report the largest momentum residual of their
exchanges (drag on the spheres plus what the fluid received, relative to the largest drag). Writes
``runs.csv`` and ``summary.json``; resumable (run folders).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))


def run(scene, folder: Path, ranks: int) -> dict:
    """The run's result.json (running it first unless it is there)."""
    result = folder / "result.json"
    if not result.exists():
        folder.mkdir(parents=True, exist_ok=True)
        scene.to_toml(folder.parent / f"{folder.name}.toml")
        env = dict(os.environ, FIBERDESIGN_FORCES="fix")
        done = subprocess.run([sys.executable, "-m", "fiberdesign", "run", str(folder.parent / f"{folder.name}.toml"),
                               "--np", str(ranks), "--out", str(folder), "--overwrite", "-q"], env=env,
                              capture_output=True, text=True)
        if done.returncode != 0:
            return {"outcome": "failed", "reason": done.stderr.strip().splitlines()[-1:]}
    return json.loads(result.read_text())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="data/campaign/base.toml")
    parser.add_argument("--scenes", type=int, default=20)
    parser.add_argument("--injection-time", type=float, default=0.5)
    parser.add_argument("--out", default="out/ranks")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import pandas as pd
    from scipy.stats import fisher_exact

    from cheapest_setting import scenes
    from fiberdesign import Scene, __version__
    from fiberdesign.outcome import ends_plugged
    from fiberdesign.provenance import script_command

    base = Scene.from_toml(args.base)
    out, rows = Path(args.out), []
    for i, scene in enumerate(scenes(base, args.scenes, args.injection_time)):
        scene = scene.replace(numerics__coupling="two-way" if i % 2 else "one-way")
        row = {"scene": i, "coupling": scene.numerics.coupling, "loading": scene.operation.fiber_loading,
               "rate": scene.operation.mass_flow_rate, "modulus": scene.fiber.youngs_modulus,
               "viscosity": scene.fluid.viscosity}
        for ranks in (1, 2):
            result = run(scene, out / f"scene{i:02d}_np{ranks}", ranks)
            meta = result.get("metadata", {})
            row[f"outcome_np{ranks}"] = result["outcome"]
            row[f"wall_s_np{ranks}"] = meta.get("wall_time_s")
            row[f"simulated_s_np{ranks}"] = meta.get("simulated_time_s")
            row[f"momentum_residual_np{ranks}"] = meta.get("two_way", {}).get("momentum_residual_relative")
            row[f"exchanges_np{ranks}"] = meta.get("two_way", {}).get("exchanges")
        rows.append(row)
        print(f"scene {i:2d} {row['coupling']:8s}: 1 rank {row['outcome_np1']:9s} {row['wall_s_np1'] or 0:6.1f} s, "
              f"2 ranks {row['outcome_np2']:9s} {row['wall_s_np2'] or 0:6.1f} s", flush=True)
    table = pd.DataFrame(rows)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "runs.csv", index=False)
    ok = table[(table.outcome_np1 != "failed") & (table.outcome_np2 != "failed")]
    bridged = {r: int(sum(ends_plugged(o) for o in ok[f"outcome_np{r}"])) for r in (1, 2)}
    _, p = fisher_exact([[bridged[1], len(ok) - bridged[1]], [bridged[2], len(ok) - bridged[2]]])
    residuals = table.filter(like="momentum_residual").to_numpy(float)
    summary = {"command": script_command(), "fiberdesign_version": __version__,
               "scenes": len(table), "compared": len(ok), "failed": int(len(table) - len(ok)),
               "outcome_agreement": int((ok.outcome_np1 == ok.outcome_np2).sum()),
               "bridged_agreement": int(sum(ends_plugged(a) == ends_plugged(b)
                                            for a, b in zip(ok.outcome_np1, ok.outcome_np2))),
               "bridged_np1": bridged[1], "bridged_np2": bridged[2], "fisher_p": float(p),
               "largest_momentum_residual": float(pd.Series(residuals.ravel()).max()),
               "wall_s_np1": float(ok.wall_s_np1.sum()), "wall_s_np2": float(ok.wall_s_np2.sum())}
    (out / "summary.json").write_text(json.dumps(summary, indent=2))
    print(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
