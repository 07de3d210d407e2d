"""Turn a study's run table back into run folders, so that every run is data for the surrogate.

Usage::

    python studies/export_runs.py studies/results/fig14_zone [more studies] --out data/studies

The Fig. 14, Table 3, calibration and geometry studies keep their runs as rows of
``runs.csv`` (their run folders were scratch; where a run's folder is still there,
its ``result.json`` is copied as it is, with the outcome rule it was labelled by). Each row names its run folder
by :func:`fiberdesign.batch.scene_key`, a hash of the whole scene (seed
included), and the study's ``study.json``, ``sweep.json`` or
``calibration.json`` holds the base scene. This script rebuilds each run's
scene exactly as the study built it (the same ``Scene.replace`` calls as
``fig14.py``, ``geometry.py``, ``table3.py`` and ``calibrate_zone.py``) and **refuses any row
whose rebuilt scene does not hash to the folder name it ran in**, so an exported
scene is the scene that ran. It writes ``OUT/STUDY/runs/KEY/`` with
``scene.toml`` and ``result.json`` (the row's outcome, time to bridge, fibers
in the plug, injected fibers, cost and version; ``restored_from`` names the
row) or ``failed.json``, which :func:`fiberdesign.surrogate.dataset.build_dataset` reads
like any pruned run folder, and ``OUT/STUDY/export.json`` with the command.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path


def study_kind(folder: Path) -> tuple[str, dict]:
    """("fig14" | "geometry" | "table3" | "calibration", the study's record)."""
    for name, kind in (("study.json", "fig14"), ("sweep.json", "table3"), ("calibration.json", "calibration")):
        if (folder / name).exists():
            record = json.loads((folder / name).read_text())
            return ("geometry" if "diameters_in" in record else kind), record
    sys.exit(f"export_runs: {folder} holds none of study.json, sweep.json, calibration.json")


def scene_of(kind: str, base, row):
    """The scene a study's row ran, built as the study script builds it."""
    if kind == "fig14":
        pumped = base.operation.injection_time * base.operation.mass_flow_rate
        return base.replace(seed=int(row.seed), operation__mass_flow_rate=float(row.rate),
                            operation__fiber_loading=float(row.loading), operation__injection_time=pumped / row.rate)
    if kind == "geometry":
        from geometry import MM, geometry_changes

        length = getattr(row, "fiber_length_mm", None)  # a study of the diameter alone: the base's fibers
        length = base.fiber.length / MM if length is None or length != length else float(length)
        return base.replace(seed=int(row.seed), operation__fiber_loading=float(row.loading),
                            **geometry_changes(base, float(row.restriction_diameter_in), length))
    if kind == "calibration":
        return base.replace(seed=int(row.seed), fiber__youngs_modulus=float(row.youngs_modulus_MPa) * 1e6)
    changes = {}
    if isinstance(row.field, str) and row.field:
        changes[row.field] = float(row.value)
        if row.field == "operation__mass_flow_rate":  # the sweep keeps the pumped volume
            changes["operation__injection_time"] = (base.operation.injection_time * base.operation.mass_flow_rate
                                                    / float(row.value))
    return base.replace(seed=int(row.seed), **changes)


def main() -> None:
    import pandas as pd

    from fiberdesign import Scene, __version__
    from fiberdesign.batch import FAILED, scene_key
    from fiberdesign.outputs import mark_folder, write_atomic
    from fiberdesign.provenance import script_command

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("studies", nargs="+", help="study result folders (studies/results/NAME)")
    parser.add_argument("--out", default="data/studies", help="folder of exported studies (default data/studies)")
    args = parser.parse_args()
    for folder in map(Path, args.studies):
        kind, record = study_kind(folder)
        base = Scene.from_dict(record["base"])
        runs = pd.read_csv(folder / "runs.csv")
        target = Path(args.out) / folder.name
        written = 0
        for row in runs.itertuples():
            scene = scene_of(kind, base, row)
            key = Path(row.folder).name
            if scene_key(scene) != key:
                sys.exit(f"export_runs: {folder.name} row {row.Index}: the rebuilt scene hashes to "
                         f"{scene_key(scene)}, not to its run folder {key}; nothing of it is exported")
            run = target / "runs" / key
            run.mkdir(parents=True, exist_ok=True)
            mark_folder(run, "run")
            scene.to_toml(run / "scene.toml")
            source = f"{folder.as_posix()}/runs.csv row {row.Index + 1}"
            ran = Path(row.folder) / "result.json"
            if ran.exists() and row.outcome != "failed":  # the run folder is still there: its own result, verbatim
                write_atomic(run / "result.json", ran.read_text())
            elif row.outcome == "failed":
                write_atomic(run / FAILED, json.dumps({"outcome": "failed", "reason": row.reason,
                                                       "restored_from": source}, indent=2))
            else:
                ttb = None if pd.isna(row.time_to_bridge_s) else float(row.time_to_bridge_s)
                number = (lambda v: None if pd.isna(v) else float(v))
                write_atomic(run / "result.json", json.dumps({
                    "result_version": 1, "outcome": row.outcome, "time_to_bridge_s": ttb,
                    "fibers_in_plug": int(row.fibers_in_plug),
                    "metadata": {"fiberdesign_version": record.get("fiberdesign_version"),
                                 "wall_time_s": number(row.wall_time_s),
                                 "simulated_time_s": number(getattr(row, "simulated_time_s", math.nan)),
                                 "fibers_injected": number(getattr(row, "fibers_injected", math.nan)),
                                 "restored_from": source, "study_command": record.get("command")}}, indent=2))
            written += 1
        (target / "export.json").write_text(json.dumps({
            "command": script_command(), "fiberdesign_version": __version__,
            "study": folder.as_posix(), "study_command": record.get("command"), "runs": written,
            "distinct_scenes": int(runs.folder.map(lambda f: Path(f).name).nunique())}, indent=2))
        print(f"{folder.name}: {written} rows -> {target}/runs ({runs.folder.nunique()} distinct scenes, every "
              "scene rebuilt and matched to its folder name)")


if __name__ == "__main__":
    main()
