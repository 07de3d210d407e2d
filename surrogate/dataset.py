"""A tidy table from run folders: inputs, dimensionless features, outcome, metadata.

``build_dataset(["runs/"])`` accepts campaign folders (holding ``runs/``),
folders of run folders, or run folders, and returns one row per run: the
design variables in SI (``loading``, ``stiffness`` ...) and in field units
(``loading_g_per_L`` ...), the physics groups of :mod:`surrogate.features`,
an id of the base scene (``base_scene``: the scene less its design variables
and seed), the outcome (``bridged`` = ended with a permanent plug, the rule of the
Table 3 and Fig. 14 studies), time to bridge, fibers in the plug, cost and
provenance. Failed runs stay in the table (``outcome = "failed"``, with the
reason) and are left out of training. Reads ``scene.toml`` and
``result.json`` only, so a folder pruned of its time series and LAMMPS log
still counts.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

from fiberdesign.batch import FAILED
from fiberdesign.errors import InputError

from .features import physics_features
from .variables import VARIABLES


def run_folders(roots) -> list[Path]:
    """Every run folder (holding result.json or failed.json) under the given roots, sorted, no duplicates."""
    found: dict[str, Path] = {}
    for root in roots:
        root = Path(root)
        if not root.exists():
            raise InputError("run folder", "an existing folder", str(root))
        candidates = [root] if _is_run(root) else sorted(root.glob("*")) + sorted(root.glob("runs/*"))
        for folder in candidates:
            if folder.is_dir() and not folder.name.startswith(".") and _is_run(folder):
                found.setdefault(str(folder.resolve()), folder)
    return [found[k] for k in sorted(found)]


def _is_run(folder: Path) -> bool:
    return (folder / "result.json").exists() or (folder / FAILED).exists()


def _row(folder: Path) -> dict:
    """The dataset row of one run folder; an InputError naming the folder when its files are not a run's."""
    try:
        return _read_row(folder)
    except InputError:  # already names the field and the value
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as err:
        raise InputError("run folder", "a folder written by fiberdesign run (scene.toml, result.json or "
                         "failed.json)", str(folder), hint=f"{type(err).__name__}: {str(err)[:100]}") from None


def _read_row(folder: Path) -> dict:
    from fiberdesign import Scene

    scene = Scene.from_toml(folder / "scene.toml") if (folder / "scene.toml").exists() else None
    row: dict = {"run": folder.name, "folder": str(folder)}
    if (folder / "result.json").exists():
        record = json.loads((folder / "result.json").read_text())
        meta = record["metadata"]
        row.update(outcome=record["outcome"], time_to_bridge_s=record["time_to_bridge_s"],
                   fibers_in_plug=record["fibers_in_plug"], fibers_injected=meta.get("fibers_injected"),
                   wall_time_s=meta.get("wall_time_s"), simulated_time_s=meta.get("simulated_time_s"),
                   timestep_s=meta.get("timestep_s"), fiberdesign_version=meta.get("fiberdesign_version"),
                   reason="")
    else:
        failed = json.loads((folder / FAILED).read_text())
        row.update(outcome="failed", reason=failed.get("reason", ""))
    if scene is None:
        raise InputError("run folder", "a scene.toml next to its result", str(folder))
    row["seed"] = scene.seed
    row["base_scene"] = hashlib.sha256(json.dumps(base_scene(scene), sort_keys=True).encode()).hexdigest()[:12]
    row["injection_mode"] = scene.operation.injection_mode
    row["stiffness_calibration"] = scene.fiber.stiffness_calibration
    for var in VARIABLES.values():
        row[var.column] = var.of(scene)
        row[var.field_column] = var.in_unit(var.of(scene))
    row.update(physics_features({name: [row[name]] for name in VARIABLES}, scene).iloc[0].to_dict())
    return row


def base_scene(scene) -> dict:
    """The scene with its design variables and seed blanked (the pumped mass kept): what the runs of one
    campaign share, as a dict for :meth:`fiberdesign.Scene.from_dict`."""
    from fiberdesign import Scene

    data = scene.to_dict()
    data["seed"] = 0
    data["numerics"]["preset"] = "custom"  # the knobs' values say what the numerics are; a preset only names them
    default = Scene()
    pumped = scene.operation.injection_time * scene.operation.mass_flow_rate  # kg of fluid (fixed pumped mass)
    data["operation"]["injection_time"] = float(f"{pumped / default.operation.mass_flow_rate:.10g}")
    for var in VARIABLES.values():
        data[var.part][var.field] = var.of(default)
    return data


def scene_differences(mine: dict, theirs: dict, parts=None) -> list[str]:
    """``"part.field a vs b"`` for every field in which two scene dicts (``Scene.to_dict``, or
    :func:`base_scene`) differ, floats to 10 significant digits; only ``parts`` when given."""
    out = []
    for part in sorted(set(mine) | set(theirs)):
        if parts is not None and part not in parts:
            continue
        a, b = mine.get(part), theirs.get(part)
        if isinstance(a, dict) and isinstance(b, dict):
            for name in sorted(set(a) | set(b)):
                x, y = a.get(name), b.get(name)
                if _canonical(x) != _canonical(y):
                    out.append(f"{part}.{name} {x!r} vs {y!r}")
        elif _canonical(a) != _canonical(b):
            out.append(f"{part} {a!r} vs {b!r}")
    return out


PHYSICS_PARTS = ("fiber", "fluid", "geometry", "operation")  # what a run's physics is; numerics are its knobs


def physics_differences(scene, base) -> list[str]:
    """The fields, other than the design variables, in which ``scene``'s physics differs from ``base``'s
    (fiber, fluid, geometry, operation; the pumped fluid mass compared, not the injection time): a model
    trained on ``base`` has not answered for those. Numerics are left out: they set a run's cost and error,
    not the physics a design check asks about."""
    return scene_differences(base_scene(scene), base_scene(base), parts=PHYSICS_PARTS)


def _canonical(value):
    return float(f"{value:.10g}") if isinstance(value, float) else value


def build_dataset(roots) -> "pandas.DataFrame":  # noqa: F821
    """One row per run folder under ``roots`` (see the module docstring)."""
    import pandas as pd

    folders = run_folders(roots)
    if not folders:
        raise InputError("run folders", "at least one finished run", ", ".join(map(str, roots)))
    table = pd.DataFrame([_row(folder) for folder in folders])
    table["bridged"] = table.outcome == "permanent"
    table["design_point"] = design_points(table)
    return table


def design_points(table) -> "pandas.Series":  # noqa: F821
    """An id per design point: runs with the same design values (to 8 significant digits) and different
    seeds share it, so cross-validation can hold out all seeds of a point together."""
    columns = [var.column for var in VARIABLES.values()]
    keys = table[columns].apply(lambda row: "|".join(f"{v:.8g}" for v in row), axis=1)
    return keys.map(lambda k: hashlib.sha256(k.encode()).hexdigest()[:12])


def training_rows(table):
    """The rows a model learns from: runs that finished (failed runs are left out)."""
    return table[table.outcome != "failed"].reset_index(drop=True)


def dataset_hash(table) -> str:
    """SHA-256 of what a model learns: the runs' names, design values and outcomes (order-free)."""
    columns = ["run", *VARIABLES, "outcome"]
    text = training_rows(table)[columns].sort_values("run").to_csv(index=False, float_format="%.10g")
    return hashlib.sha256(text.encode()).hexdigest()


def save_dataset(table, path: str | Path) -> Path:
    """CSV, or parquet when the name ends in .parquet (needs pyarrow)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".parquet":
        try:
            table.to_parquet(path, index=False)
        except ImportError:
            raise InputError("dataset file", "a .csv name, or pyarrow installed for .parquet", str(path)) from None
    else:
        table.to_csv(path, index=False)
    return path
