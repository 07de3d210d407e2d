"""The fast table of a trained surrogate: P(bridge) on a regular grid, read with numpy alone.

``fiberdesign check`` and ``envelope`` answer from this table instead of the
scikit-learn model, because importing scikit-learn and skops alone takes
about 1.5 s on a 2-core machine (measured; ``benchmarks/surrogate.py``), three
times the 0.5 s a design check may take. ``fiberdesign train`` writes it next
to the model (``<model>.table.npz``) with the model file's SHA-256 and the
model's base scene (``fiberdesign table MODEL`` writes it again from the model
alone). A table is used only with the model it was made from: one that is
unreadable, of another format or of another model file is refused, naming the
file and the remedy (``--exact`` answers from the model itself). The hash
tells a stale or foreign table, not a forged one: whoever can write beside a
model can replace the model too.

The grid spans the training range of every variable the runs varied, with
``nodes`` points per axis, log-spaced where the variable is
(:attr:`~surrogate.variables.Variable.log_axis`). Between nodes P is
multilinear in the axis coordinates (log value or value); outside the ranges
it is held at the edge (``check`` warns there). Multilinear interpolation is
written here (twenty lines, tested against
:class:`scipy.interpolate.RegularGridInterpolator`) because importing
``scipy.interpolate`` costs 0.35 s. :func:`build_table` refines the grid
until the largest difference from the exact model over 4096 Sobol points is
at most ``tolerance`` and records that error; a table that cannot get there
(a step-wise model such as boosted trees) is kept with ``within_tolerance``
false and the CLI uses the exact model instead. A variable the runs did not
vary cannot be changed in the table (the CLI falls back to the exact model).
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fiberdesign.errors import InputError

from .variables import VARIABLES, check_design_arrays

TABLE_FORMAT = 2  # 2: the base scene is in the table (design checks validate against it)


def file_sha256(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def table_path(model_path) -> Path:
    path = Path(model_path)
    return path.with_name(path.stem + ".table.npz")


@dataclass
class ProbabilityTable:
    names: list  # the varied variables, one grid axis each
    nodes: list  # SI node values per axis
    grid: np.ndarray  # P(bridge) at the nodes, shape (len(nodes[0]), len(nodes[1]), ...)
    defaults: dict  # SI value of every variable in the base scene (what a missing value takes)
    card: dict = field(default_factory=dict)  # the model's card
    runs: dict = field(default_factory=dict)  # training runs as columns: run, outcome, bridged, SI per variable
    error: dict = field(default_factory=dict)  # measured against the exact model (build_table)
    model_sha256: str = ""
    base_scene: dict = field(default_factory=dict)  # the model's base scene (Scene.to_dict)
    made_by: dict = field(default_factory=dict)  # command and version that wrote the table

    @functools.cached_property
    def base(self):
        """The model's base scene (a :class:`fiberdesign.Scene`, built once): the constants of every
        prediction."""
        from fiberdesign.scene import Scene

        return Scene.from_dict(self.base_scene)

    @property
    def ranges(self) -> dict:
        return {k: tuple(v) for k, v in self.card.get("variable_ranges", {}).items()}

    @property
    def run_columns(self) -> dict:
        return self.runs

    @property
    def runs_table(self):
        import pandas as pd

        return pd.DataFrame(self.runs)

    def off_axis(self, values: dict) -> list[str]:
        """Variables in ``values`` without an axis here whose value differs from the base scene's."""
        return [name for name, v in values.items() if name not in self.names and
                not np.allclose(np.asarray(v, float), self.defaults[name], rtol=1e-9, atol=0)]

    def covers(self, values: dict) -> bool:
        """True when every value in ``values`` is on an axis or equals the base scene's (the table can answer)."""
        return not self.off_axis(values)

    def probability(self, values) -> np.ndarray:
        """P(bridge) at each design point (mapping of SI arrays by variable name; missing: base scene)."""
        check_design_arrays(values)
        off = self.off_axis(values)
        if off:
            raise InputError(", ".join(off), "variables the training runs varied (the table has no axis for "
                             "the others)", "changed", hint="use the exact model (fiberdesign check --exact)")
        n = len(np.asarray(next(iter(values.values())), float).reshape(-1)) if values else 1
        coordinates = []
        for name, nodes in zip(self.names, self.nodes):
            x = np.asarray(values.get(name, self.defaults[name]), float).reshape(-1)
            x = np.broadcast_to(x, (n,))
            log = VARIABLES[name].log_scaled(nodes[0])
            axis = np.log(nodes) if log else nodes
            coordinates.append(((np.log(x) if log else x) - axis[0]) / (axis[-1] - axis[0]) * (len(axis) - 1))
        return multilinear(self.grid, np.stack(coordinates, axis=1))

    def save(self, path) -> Path:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.npz")
        arrays = {f"nodes_{i}": np.asarray(v) for i, v in enumerate(self.nodes)}
        meta = {"format": "fiberdesign-table", "format_version": TABLE_FORMAT, "names": self.names,
                "defaults": self.defaults, "card": self.card, "error": self.error, "model_sha256": self.model_sha256,
                "base_scene": self.base_scene, "made_by": self.made_by,
                "runs": {k: list(map(str, v)) if k in ("run", "outcome") else np.asarray(v).tolist()
                         for k, v in self.runs.items()}}
        np.savez_compressed(tmp, grid=self.grid.astype(np.float32), meta=json.dumps(meta), **arrays)
        tmp.replace(path)
        return path


def load_table(path, model_sha256: str | None = None) -> ProbabilityTable:
    """Read a table written by :meth:`ProbabilityTable.save` (no pickles); refuse a stale or foreign one."""
    where = f"table file {path}"
    remedy = f"write it again from the model: fiberdesign table {Path(path).name.replace('.table.npz', '.skops')} " \
             "--overwrite; or answer from the model itself: --exact"
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"]))
            nodes = [data[f"nodes_{i}"] for i in range(len(meta["names"]))]
            grid = data["grid"].astype(float)
        runs = {k: np.asarray(v) for k, v in meta["runs"].items()}
    except Exception as err:
        raise InputError(where, "a fiberdesign probability table (.npz)", "unreadable",
                         hint=f"{type(err).__name__}: {str(err)[:120]}; {remedy}") from None
    if not isinstance(meta, dict) or meta.get("format") != "fiberdesign-table":
        raise InputError(where, "a fiberdesign probability table (.npz)", "another kind of file", hint=remedy)
    if meta.get("format_version") != TABLE_FORMAT:
        raise InputError(where, f"table format {TABLE_FORMAT}", meta.get("format_version"), hint=remedy)
    if model_sha256 is not None and meta.get("model_sha256") != model_sha256:
        raise InputError(where, "the table of the model file beside it (its SHA-256)", "a table of another model",
                         hint=remedy)
    if grid.shape != tuple(len(n) for n in nodes) or not np.all((grid >= 0) & (grid <= 1)):
        raise InputError(where, "probabilities in [0, 1] on its nodes", "a damaged grid", hint=remedy)
    return ProbabilityTable(meta["names"], nodes, grid, meta["defaults"], meta["card"], runs,
                            meta["error"], meta["model_sha256"], meta["base_scene"], meta.get("made_by", {}))


def multilinear(grid: np.ndarray, coordinates: np.ndarray) -> np.ndarray:
    """Multilinear interpolation of ``grid`` at fractional indices ``coordinates`` (points x axes),
    clamped to the grid: the sum over the 2^d corners of the cell of grid value x prod(weights)."""
    shape = np.array(grid.shape)
    t = np.clip(coordinates, 0, shape - 1)
    low = np.minimum(np.floor(t).astype(int), shape - 2)
    frac = t - low
    result = np.zeros(len(t))
    d = grid.ndim
    for corner in range(2**d):
        bits = [(corner >> j) & 1 for j in range(d)]
        weight = np.ones(len(t))
        index = []
        for j, b in enumerate(bits):
            weight *= frac[:, j] if b else 1 - frac[:, j]
            index.append(low[:, j] + b)
        result += weight * grid[tuple(index)]
    return result


def build_table(model, model_sha256: str = "", tolerance: float = 0.02, start: int = 9, max_cells: int = 2_000_000,
                probes: int = 4096, seed: int = 0, made_by: dict | None = None) -> ProbabilityTable:
    """Tabulate ``model`` (a :class:`~surrogate.model.Surrogate`) on a grid fine enough that P differs from
    the exact model by at most ``tolerance`` at ``probes`` Sobol points of the training box (nodes per axis
    9, 11, 13 ... while the grid stays under ``max_cells``: the smallest such table, as it is shipped and
    read at every ``check``); the measured error goes into ``table.error``."""
    from scipy.stats import qmc

    names = list(model.ranges)
    defaults, runs = model.defaults, model.run_columns
    unit = qmc.Sobol(len(names), seed=seed).random(probes)
    probe = {name: VARIABLES[name].from_unit(*model.ranges[name], unit[:, j]) for j, name in enumerate(names)}
    exact = model.probability(probe)
    n = start
    while True:
        nodes = [VARIABLES[name].axis(*model.ranges[name], n) for name in names]
        mesh = np.meshgrid(*nodes, indexing="ij")
        flat = {name: m.ravel() for name, m in zip(names, mesh)}
        probability = model.probability(flat).reshape(mesh[0].shape) if names else np.asarray(model.probability({}))
        table = ProbabilityTable(names, nodes, probability.astype(np.float32).astype(float), defaults, model.card,
                                 runs, model_sha256=model_sha256, base_scene=model.base.to_dict(),
                                 made_by=dict(made_by or {}))
        approx = table.probability(probe)
        diff = np.abs(approx - exact)
        table.error = {"nodes_per_axis": n, "probes": probes, "max_abs": float(diff.max()),
                       "rms": float(np.sqrt(np.mean(diff**2))),
                       "verdict_agreement": float(np.mean((approx >= 0.5) == (exact >= 0.5))), "tolerance": tolerance,
                       "within_tolerance": bool(diff.max() <= tolerance)}
        if diff.max() <= tolerance or (n + 2) ** len(names) > max_cells:
            return table
        n += 2
