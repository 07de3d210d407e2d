"""A tidy table from run folders: inputs, dimensionless features, outcome, metadata.

``build_dataset(["runs/"])`` accepts campaign folders (holding ``runs/``),
folders of run folders, or run folders, and returns one row per run: the
design variables in SI (``loading``, ``stiffness`` ...) and in field units
(``loading_g_per_L`` ...), the physics groups of :mod:`fiberdesign.surrogate.features`,
an id of the base scene (``base_scene``: the scene less its design variables
and seed), the outcome (``bridged`` = ended with a permanent plug, the rule of the
Table 3 and Fig. 14 studies), time to bridge, fibers in the plug, cost and
provenance. Failed runs stay in the table (``outcome = "failed"``, with the
reason; a relabelled scene whose rerun failed gives its cause from
``metadata.relabelled.failed``) and are left out of training. Reads ``scene.toml`` and
``result.json`` only, so a folder pruned of its time series and LAMMPS log
still counts.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

from fiberdesign.outputs import FAILED
from fiberdesign.errors import InputError
from fiberdesign.outcome import ends_plugged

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


def _row(folder: Path, base=None) -> dict:
    """The dataset row of one run folder (its scene in ``base``'s terms, :func:`in_base_terms`, when given);
    an InputError naming the folder when its files are not a run's."""
    try:
        return _read_row(folder, base)
    except InputError:  # already names the field and the value
        raise
    except (OSError, ValueError, KeyError, TypeError, AttributeError, RecursionError) as err:
        raise InputError("run folder", "a folder written by fiberdesign run (scene.toml, result.json or "
                         "failed.json)", str(folder), hint=f"{type(err).__name__}: {str(err)[:100]}") from None


def _read_row(folder: Path, base=None) -> dict:
    from fiberdesign.scene import read_recorded_scene

    scene = read_recorded_scene(folder / "scene.toml") if (folder / "scene.toml").exists() else None
    if scene is not None and base is not None:
        scene = in_base_terms(scene, base)
    row: dict = {"run": folder.name, "folder": str(folder)}
    if (folder / "result.json").exists():
        record = json.loads((folder / "result.json").read_text())
        meta = record["metadata"]
        row.update(outcome=record["outcome"], time_to_bridge_s=record["time_to_bridge_s"],
                   fibers_in_plug=record["fibers_in_plug"], fibers_injected=meta.get("fibers_injected"),
                   wall_time_s=meta.get("wall_time_s"), simulated_time_s=meta.get("simulated_time_s"),
                   timestep_s=meta.get("timestep_s"), fiberdesign_version=meta.get("fiberdesign_version"),
                   reason=meta.get("relabelled", {}).get("failed", "") if record["outcome"] == "failed" else "",
                   rule_differences="; ".join(rule_differences(meta.get("criteria"))))
    else:
        failed = json.loads((folder / FAILED).read_text())
        row.update(outcome="failed", reason=failed.get("reason", ""))
    if scene is None:
        raise InputError("run folder", "a scene.toml next to its result", str(folder))
    row["seed"] = scene.seed
    row["base_scene"] = hashlib.sha256(json.dumps(base_scene(scene), sort_keys=True).encode()).hexdigest()[:12]
    if base is not None:
        row["physics_differences"] = "; ".join(physics_differences(scene, base))
        row["numerics_differences"] = "; ".join(numerics_differences(scene, base))
    row["injection_mode"] = scene.operation.injection_mode
    row["stiffness_calibration"] = scene.fiber.stiffness_calibration
    for var in VARIABLES.values():
        if var.part == "particles" and not scene.particles:  # a fiber run carries no blend columns
            continue
        row[var.column] = var.of(scene)
        row[var.field_column] = var.in_unit(var.of(scene))
    features = physics_features({name: [row[name]] for name in VARIABLES if name in row}, scene).iloc[0].to_dict()
    if not scene.particles:  # a fiber run's row has the columns it had before blends existed
        features.pop("particle_share")
    row.update(features)
    return row


def base_scene(scene) -> dict:
    """The scene with its design variables and seed blanked (the pumped mass kept): what the runs of one
    campaign share, as a dict for :meth:`fiberdesign.Scene.from_dict`."""
    from fiberdesign.scene import Scene, spheres_at_spacing

    data = scene.to_dict()
    data["seed"] = 0
    data["numerics"]["preset"] = "custom"  # the knobs' values say what the numerics are; a preset only names them
    default = Scene()
    pumped = scene.operation.injection_time * scene.operation.mass_flow_rate  # kg of fluid (fixed pumped mass)
    data["operation"]["injection_time"] = float(f"{pumped / default.operation.mass_flow_rate:.10g}")
    for var in VARIABLES.values():
        if var.part == "particles":  # a blend's species stays (its size and density are physics); its share goes
            for species in data.get("particles", []):
                species[var.field] = var.of(default)
        else:
            data[var.part][var.field] = var.of(default)
    # the chain's spacing is what runs of another fiber length share (a plan over the length keeps it,
    # Fiber.sphere_spacing): the base has it, and the spheres it gives at the default length
    spacing = scene.fiber.sphere_spacing or scene.fiber.bond_length
    if spacing > 0:
        data["fiber"]["sphere_spacing"] = _canonical(spacing)
        data["fiber"]["spheres"] = spheres_at_spacing(default.fiber.length, scene.fiber.diameter, spacing)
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


# what a run's physics is (a blend's particle species too); numerics are its knobs
PHYSICS_PARTS = ("fiber", "fluid", "geometry", "operation", "particles")


def physics_differences(scene, base) -> list[str]:
    """The fields, other than the design variables, in which ``scene``'s physics differs from ``base``'s
    (fiber, fluid, geometry, operation; the pumped fluid mass compared, not the injection time): a model
    trained on ``base`` has not answered for those. Numerics are left out: they set a run's cost and error,
    not the physics a design check asks about."""
    return scene_differences(base_scene(scene), base_scene(base), parts=PHYSICS_PARTS)


def numerics_differences(scene, base) -> list[str]:
    """The numerics fields (time-step safety, drag interval, ...; the preset's name aside) in which two scenes
    differ: the same physics computed with other knobs, so other cost and error."""
    return scene_differences(base_scene(scene), base_scene(base), parts=("numerics",))


def rule_differences(criteria: dict | None) -> list[str]:
    """The fields in which the outcome rule a run was labelled by (``metadata.criteria`` of its result)
    differs from the rule new runs use (:class:`fiberdesign.outcome.OutcomeCriteria`'s defaults): a label
    by another rule means another thing ("permanent" after 0.1 s is not "permanent" at the end of
    injection). A run that records no rule (an export that predates the record) was labelled by
    :data:`fiberdesign.outcome.FIRST_RULE`."""
    from fiberdesign.outcome import FIRST_RULE, OutcomeCriteria

    rule = OutcomeCriteria().as_dict()
    theirs = (OutcomeCriteria.from_record(criteria) if criteria is not None else FIRST_RULE).as_dict()
    return [f"{name} {theirs[name]!r} vs {value!r}" for name, value in rule.items()
            if _canonical(theirs[name]) != _canonical(value)]


def in_base_terms(scene, base):
    """``scene`` with its fiber modulus expressed in ``base``'s stiffness calibration: Young's modulus
    E' = E x c / c_base and c' = c_base, so the bond modulus E' c' = E c is unchanged. The simulation reads
    only the bond modulus (:attr:`fiberdesign.scene.Fiber.bond_modulus`: bonds, time step), so the two
    scenes are the same physics; a study run with E = 220 MPa and no calibration is then a run of a base
    with E = 3.7 MPa x 59.5 at a stiffness of 3.697 MPa."""
    mine, theirs = scene.fiber.stiffness_calibration, base.fiber.stiffness_calibration
    if mine == theirs:
        return scene
    return scene.replace(fiber__youngs_modulus=scene.fiber.youngs_modulus * mine / theirs,
                         fiber__stiffness_calibration=theirs)


@dataclass
class Gathered:
    """Runs gathered for one base scene: the table (each run once, in the base's terms), the base, and what
    was left out or accepted, one line per study and set of differences."""

    table: "pandas.DataFrame"  # noqa: F821
    base: "object"  # fiberdesign.Scene
    left_out: list[str]
    accepted_numerics: list[str]
    label_rule: dict  # the outcome rule every label in the table follows (OutcomeCriteria.as_dict)


def same_physics(table, accept_numerics: bool):
    """(the runs of the base's physics, lines naming the runs left out per study and difference, lines naming
    the runs of other numerics taken); other numerics are an InputError unless ``accept_numerics``."""
    left_out, accepted = [], []
    for (study, differs), group in table[table.physics_differences != ""].groupby(["study", "physics_differences"]):
        left_out.append(f"{len(group)} runs of {study} (e.g. {group.run.iloc[0]}) left out: {differs}")
    table = table[table.physics_differences == ""]
    for (study, differs), group in table[table.numerics_differences != ""].groupby(["study", "numerics_differences"]):
        runs = f"{len(group)} runs of {study} (e.g. {group.run.iloc[0]})"
        if not accept_numerics:
            raise InputError("run folders", "runs with the base's numerics (other numerics: other cost and error; "
                             "--accept-numerics takes them)", runs, hint=f"other numerics: {differs}")
        accepted.append(f"{runs} have other numerics: {differs}")
    if table.empty:
        raise InputError("run folders", "runs of the base scene's physics", "none", hint=" | ".join(left_out[:3]))
    return table, left_out, accepted


def same_rule(table, leave_out_other_rules: bool, left_out: list):
    """The runs labelled by today's outcome rule; the others are an InputError, or (``leave_out_other_rules``)
    left out and named in ``left_out``, per study and rule."""
    import pandas as pd

    rules = table.get("rule_differences", pd.Series("", index=table.index)).fillna("")
    relabel = table[rules != ""]
    if len(relabel) and not leave_out_other_rules:
        first = relabel.iloc[0]
        raise InputError("run folders", "labels made by the outcome rule new runs use (OutcomeCriteria's "
                         "defaults)", f"{len(relabel)} runs by another rule (e.g. {first.study} {first.run})",
                         hint=f"their rule: {first.rule_differences}; rerun them (studies/relabel.py, then "
                         "studies/apply_labels.py), run them again, or leave them out (--leave-out-other-rules)")
    for (study, differs), group in relabel.groupby(["study", "rule_differences"]):
        left_out.append(f"{len(group)} runs of {study} (e.g. {group.run.iloc[0]}) left out: labelled by another "
                        f"outcome rule: {differs}")
    return table[rules == ""]


def gather(roots, base=None, accept_numerics: bool = False, leave_out_other_rules: bool = False) -> Gathered:
    """Every run under ``roots`` whose physics is ``base``'s apart from the design variables (default base:
    the scene of the first root's first run, less its design variables).

    A run is in ``base``'s terms first (:func:`in_base_terms`). Runs whose physics differs are left out,
    and ``left_out`` names, per root and field by field, what differs. Runs whose numerics differ are an
    InputError naming the fields, unless ``accept_numerics``. Runs labelled by another outcome rule
    (:func:`rule_differences`) are an InputError, or left out and named with ``leave_out_other_rules`` (while
    ``studies/apply_labels.py --read-prefix`` has relabelled only part of them). A scene found under several roots (studies
    that share runs name them by scene) is one row; ``study`` names the first root it is found under,
    ``studies`` all of them.
    """
    import pandas as pd

    from fiberdesign.scene import Scene, read_recorded_scene

    per_root = [(Path(root), run_folders([root])) for root in roots]
    if not any(folders for _, folders in per_root):
        raise InputError("run folders", "at least one finished run", ", ".join(map(str, roots)))
    if base is None:
        first = next(folders for _, folders in per_root if folders)[0]
        base = Scene.from_dict(base_scene(read_recorded_scene(first / "scene.toml")))
    rows = []
    for root, folders in per_root:
        name = study_name(root)
        rows += [{**_row(folder, base), "study": name} for folder in folders]
    table = with_blend_shares(pd.DataFrame(rows))
    studies = table.groupby("run").study.agg(lambda s: ";".join(dict.fromkeys(s)))
    table = table.drop_duplicates("run").reset_index(drop=True)
    table["studies"] = table.run.map(studies)
    table, left_out, accepted = same_physics(table, accept_numerics)
    table = same_rule(table, leave_out_other_rules, left_out)
    if table.empty:
        raise InputError("run folders", "runs labelled by the outcome rule new runs use", "none",
                         hint=" | ".join(left_out[:3]))
    table = table.reset_index(drop=True)
    table["bridged"] = ends_plugged(table.outcome)  # the label: the run ends plugged
    table["design_point"] = design_points(table)
    from fiberdesign.outcome import OutcomeCriteria

    return Gathered(table, base, left_out, accepted, OutcomeCriteria().as_dict())  # the others are refused or left out


def shipped_run_roots(data: str | Path | None = None) -> list[Path]:
    """The run folders the shipped model is trained on (``make model``), in order: the campaign first (its
    scene is the base), its later batches (``data/campaign_*``), then the exported studies
    (``data/studies/*``); ``data``: the repository's data folder by default."""
    data = Path(data) if data is not None else Path(__file__).resolve().parents[1] / "data"
    return [data / "campaign", *sorted(data.glob("campaign_*")), *sorted((data / "studies").glob("*"))]


def study_name(root: Path) -> str:
    """A study's name from its folder: ``data/studies/fig14_zone/runs`` -> fig14_zone, ``data/campaign`` ->
    campaign."""
    root = Path(root)
    return root.parent.name if root.name == "runs" else root.name


def _canonical(value):
    return float(f"{value:.10g}") if isinstance(value, float) else value


def build_dataset(roots) -> "pandas.DataFrame":  # noqa: F821
    """One row per run folder under ``roots`` (see the module docstring)."""
    import pandas as pd

    folders = run_folders(roots)
    if not folders:
        raise InputError("run folders", "at least one finished run", ", ".join(map(str, roots)))
    table = with_blend_shares(pd.DataFrame([_row(folder) for folder in folders]))
    table["bridged"] = ends_plugged(table.outcome)  # the label: the run ends plugged
    table["design_point"] = design_points(table)
    return table


def design_points(table) -> "pandas.Series":  # noqa: F821
    """An id per design point: runs with the same design values (to 8 significant digits) and different
    seeds share it, so cross-validation can hold out all seeds of a point together."""
    columns = design_columns(table)
    keys = table[columns].apply(lambda row: "|".join(f"{v:.8g}" for v in row), axis=1)
    return keys.map(lambda k: hashlib.sha256(k.encode()).hexdigest()[:12])


def with_blend_shares(table):
    """``table`` with a share of none where fiber runs stand beside blends (their rows carry no share)."""
    blend = [c for c in table if c.startswith("particle_share")]
    table[blend] = table[blend].fillna(0.0)
    return table


def design_columns(table) -> list[str]:
    """The design variables a dataset holds: every one, a blend's particle share only where a run is a blend
    (a dataset of fiber runs has the columns, hash and design points it had before blends existed)."""
    return [name for name in VARIABLES if name in table]


def training_rows(table):
    """The rows a model learns from: runs that finished (failed runs are left out)."""
    return table[table.outcome != "failed"].reset_index(drop=True)


def dataset_hash(table) -> str:
    """SHA-256 of what a model learns: the runs' names, design values and outcomes (order-free)."""
    columns = ["run", *design_columns(table), "outcome"]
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
