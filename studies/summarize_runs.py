"""A markdown table of run folders: what each scene changes from a reference scene, and its outcome.

Usage::

    python studies/summarize_runs.py FOLDER [FOLDER ...] [--reference data/table4.toml] [--csv FILE]

Each FOLDER is a run folder (``scene.toml`` + ``result.json``) or a folder of
them. Columns: the run, the scene fields that differ from the reference (SI
units), outcome, time to bridge, fibers injected and the wall time.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _flat(scene_dict: dict) -> dict:
    out = {}
    for part, values in scene_dict.items():
        if isinstance(values, dict):
            out.update({f"{part}.{k}": v for k, v in values.items()})
        else:
            out[part] = values
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folders", nargs="+")
    parser.add_argument("--reference", default=None, help="scene TOML to compare with (default: Table 4)")
    parser.add_argument("--csv", help="also write the table as CSV")
    args = parser.parse_args()
    import pandas as pd

    from fiberdesign import Scene

    reference = _flat((Scene.from_toml(args.reference) if args.reference else Scene()).to_dict())
    runs = []
    for folder in map(Path, args.folders):
        runs += [folder] if (folder / "result.json").exists() else sorted(p.parent for p in folder.glob("*/result.json"))
    rows = []
    for run in runs:
        scene = _flat(Scene.from_toml(run / "scene.toml").to_dict())
        result = json.loads((run / "result.json").read_text())
        meta = result["metadata"]
        changes = ", ".join(f"{k.split('.')[-1]}={v:g}" if isinstance(v, float) else f"{k.split('.')[-1]}={v}"
                            for k, v in scene.items() if k != "seed" and reference.get(k) != v)
        ttb = result["time_to_bridge_s"]
        rows.append({"run": run.name, "changes from reference": changes, "seed": scene["seed"],
                     "outcome": result["outcome"], "time to bridge (s)": "-" if ttb is None else f"{ttb:.3f}",
                     "fibers injected": meta["fibers_injected"], "wall (s)": round(meta["wall_time_s"])})
    table = pd.DataFrame(rows)
    print("| " + " | ".join(table.columns) + " |")
    print("|" + " --- |" * len(table.columns))
    for row in table.itertuples(index=False):
        print("| " + " | ".join(str(v) for v in row) + " |")
    if args.csv:
        table.to_csv(args.csv, index=False)


if __name__ == "__main__":
    main()
