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
(:attr:`~fiberdesign.surrogate.variables.Variable.log_axis`). Between nodes P is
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

from .features import AXIS_QUANTITIES, AXIS_QUANTITY
from .variables import VARIABLES, check_design_arrays

TABLE_FORMAT = 4  # 2: the base scene is in the table (design checks validate against it); 3: the 95 % band;
# 4: a gated hazard's gate logit on its own grid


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
    low: np.ndarray | None = None  # 2.5 % and 97.5 % points of P over the bootstrap refits, on the same nodes
    high: np.ndarray | None = None
    # a gated hazard (classifier.GatedPairwiseHazard): grid holds ln(n lambda) and gate the gate's logit, both
    # multilinear in the axis coordinates (every input is linear in one of them), so P = G (1 - exp(-exp(eta)))
    # is exact between nodes up to float32
    gate: np.ndarray | None = None
    # a gated hazard's band: every refit's ln(n lambda) and gate logit at the 2^d corners of the box (refits x
    # 2 x ... x 2); multilinear in the axes, so the corners give them exactly everywhere, and the band is the
    # refits' percentiles of P at the point itself, as the model computes it (its percentile surfaces bend
    # where refits cross, which no grid of a few MB resolves: 0.056 off at 17 nodes per axis)
    member_eta: np.ndarray | None = None
    member_gate: np.ndarray | None = None
    # variable -> the quantity whose log is its axis's coordinate (features.AXIS_QUANTITIES: the viscosity's axis
    # of the drag candidate is the drag viscosity mu_d(rate, mu)); its nodes are in that quantity's units
    axis_quantities: dict = field(default_factory=dict)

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

    def outside(self, values: dict) -> list[str]:
        """Variables whose value (from ``values``, else the base scene's) lies beyond the table's axis (the
        training range): the table
        would hold P at the edge there while the model extrapolates, so it does not answer them."""
        out = []
        for name, nodes in zip(self.names, self.nodes):
            v = np.asarray(values.get(name, self.defaults[name]), float)  # a missing value: the base scene's
            low, high = self.ranges[name] if name in self.axis_quantities else (nodes[0], nodes[-1])
            if np.any(v < low - 1e-9 * abs(low)) or np.any(v > high + 1e-9 * abs(high)):
                out.append(name)
        return out

    def covers(self, values: dict) -> bool:
        """True when every value in ``values`` is on an axis or equals the base scene's (the table can answer)."""
        return not self.off_axis(values)

    @property
    def exposure(self) -> bool:
        """True when the model is of the exposure form (it answers for any pumped volume)."""
        return bool(self.card.get("exposure"))

    @property
    def pumped_volume(self) -> float:
        from .features import pumped_volume

        return pumped_volume(self.base)

    def checked_volume(self, volume: float | None) -> float | None:
        """As :meth:`fiberdesign.surrogate.model.Surrogate.checked_volume`."""
        from .features import checked_volume

        return checked_volume(volume, self.pumped_volume, self.exposure)

    def probability(self, values, volume: float | None = None) -> np.ndarray:
        """P(bridge) at each design point (mapping of SI arrays by variable name; missing: base scene) for
        ``volume`` m³ pumped: with a constant hazard per fiber, P_V = 1 - (1 - P_V0)^(V/V0) exactly."""
        return self._at(self.grid, values, volume)

    def cap(self, values) -> np.ndarray:
        """The gate G at each point, the P that no pumped volume exceeds (1 for an ungated model)."""
        coordinates = self._coordinates(values)
        if self.gate is None:
            return np.ones(len(coordinates))
        return gate_probability(multilinear(self.gate, coordinates))

    def band(self, values, volume: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The 95 % interval of P over the model's bootstrap refits, per point (as :meth:`probability`)."""
        if self.member_eta is not None:
            return self._refit_band(values, self.checked_volume(volume))
        if self.low is None:
            raise InputError("table", "a table of a model with bootstrap refits", "none",
                             hint="train the model again: fiberdesign train")
        return self._at(self.low, values, volume), self._at(self.high, values, volume)

    def _refit_band(self, values, volume) -> tuple[np.ndarray, np.ndarray]:
        """2.5 % and 97.5 % points of the refits' P (:meth:`member_probabilities`)."""
        low, high = np.percentile(self._refit_probabilities(values, volume), [2.5, 97.5], axis=0)
        return low, high

    def member_probabilities(self, values, volume: float | None = None) -> np.ndarray:
        """P at each point from every bootstrap refit (refits x points), as the model's own."""
        if self.member_eta is None:
            raise InputError("table", "a table that holds the refits' corner values (format 4)", "none",
                             hint="write it again: fiberdesign table MODEL --overwrite")
        return self._refit_probabilities(values, self.checked_volume(volume))

    def _refit_probabilities(self, values, volume) -> np.ndarray:
        """The refits' P = G (1 - exp(-exp(eta))) from their corner values (refits x points)."""
        t = self._coordinates(values) / (np.array([len(n) for n in self.nodes]) - 1)  # 0..1 across each axis
        eta = multilinear(self.member_eta, t, leading=1)  # refits x points (the corners: indices 0..1)
        if volume is not None:
            eta = eta + np.log(volume / self.pumped_volume)
        return gated_probability(eta, multilinear(self.member_gate, t, leading=1))

    def _at(self, grid, values, volume) -> np.ndarray:
        volume = self.checked_volume(volume)
        coordinates = self._coordinates(values)
        value = multilinear(grid, coordinates)
        if self.link == "cloglog":  # the grid holds eta = ln(expected plugs): P = 1 - exp(-exp(eta))
            if volume is not None:
                value = value + np.log(volume / self.pumped_volume)  # expected plugs scale with the volume
            if self.gate is not None:  # P = G (1 - exp(-exp(eta))), the gate on the same coordinates
                return gated_probability(value, multilinear(self.gate, coordinates))
            return -np.expm1(-np.exp(np.minimum(value, 50.0)))
        return value if volume is None else -np.expm1(volume / self.pumped_volume
                                                      * np.log1p(-np.minimum(value, 1 - 1e-16)))

    @property
    def link(self) -> str:
        """What the grid holds: "identity" (P) or "cloglog" (eta = ln(-ln(1 - P)), the ln of the expected
        plugs of an exposure-form model, which is smooth where P is steep and interpolates far better)."""
        return self.error.get("link", "identity")

    def _coordinates(self, values) -> np.ndarray:
        """Fractional node indices (points x axes) of ``values``, checked to lie on the table's axes."""
        check_design_arrays(values)
        off = self.off_axis(values)
        beyond = self.outside(values)
        if beyond:
            raise InputError(", ".join(beyond), "values inside the training range for the fast table",
                             "outside", hint="use the exact model (fiberdesign check --exact)")
        if off:
            raise InputError(", ".join(off), "variables the training runs varied (the table has no axis for "
                             "the others)", "changed", hint="use the exact model (fiberdesign check --exact)")
        n = len(np.asarray(next(iter(values.values())), float).reshape(-1)) if values else 1
        point = {name: np.broadcast_to(np.asarray(values.get(name, self.defaults[name]), float).reshape(-1), (n,))
                 for name in VARIABLES}
        coordinates = []
        for name, nodes in zip(self.names, self.nodes):
            x = point[name]
            log = VARIABLES[name].log_scaled(nodes[0])
            if name in self.axis_quantities:  # the axis of a quantity of several variables (always > 0)
                x = AXIS_QUANTITY[self.axis_quantities[name]](point["rate"], point["viscosity"], self.base)
                log = True
            axis = np.log(nodes) if log else nodes
            coordinates.append(((np.log(x) if log else x) - axis[0]) / (axis[-1] - axis[0]) * (len(axis) - 1))
        return np.clip(np.stack(coordinates, axis=1), 0, np.array([len(n) for n in self.nodes]) - 1)

    def save(self, path) -> Path:
        path = Path(path)
        tmp = path.with_name(path.name + ".tmp.npz")
        arrays = {f"nodes_{i}": np.asarray(v) for i, v in enumerate(self.nodes)}
        meta = {"format": "fiberdesign-table", "format_version": TABLE_FORMAT, "names": self.names,
                "defaults": self.defaults, "card": self.card, "error": self.error, "model_sha256": self.model_sha256,
                "base_scene": self.base_scene, "made_by": self.made_by, "axis_quantities": self.axis_quantities,
                "runs": {k: list(map(str, v)) if k in ("run", "outcome") else np.asarray(v).tolist()
                         for k, v in self.runs.items()}}
        if self.low is not None:
            arrays.update(low=self.low.astype(np.float32), high=self.high.astype(np.float32))
        if self.gate is not None:
            arrays.update(gate=self.gate.astype(np.float32))
        if self.member_eta is not None:
            arrays.update(member_eta=self.member_eta, member_gate=self.member_gate)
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
            low = data["low"].astype(float) if "low" in data else None
            high = data["high"].astype(float) if "high" in data else None
            gate = data["gate"].astype(float) if "gate" in data else None
            member_eta = data["member_eta"].astype(float) if "member_eta" in data else None
            member_gate = data["member_gate"].astype(float) if "member_gate" in data else None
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
    cloglog = meta["error"].get("link") == "cloglog"
    def valid(g):  # P in [0, 1], or a finite eta
        return bool(np.all(np.isfinite(g)) and (cloglog or np.all((g >= 0) & (g <= 1))))

    if grid.shape != tuple(len(n) for n in nodes) or not valid(grid):
        raise InputError(where, "finite probabilities in [0, 1] (or their cloglog) on its nodes", "a damaged grid",
                         hint=remedy)
    if low is not None and not (low.shape == high.shape == grid.shape and valid(low) and valid(high)):
        raise InputError(where, "interval grids in [0, 1] on its nodes", "a damaged grid", hint=remedy)
    if gate is not None and not (gate.shape == grid.shape and np.all(np.isfinite(gate))):
        raise InputError(where, "a finite gate logit on its nodes", "a damaged grid", hint=remedy)
    corners = (2,) * len(nodes)
    if (member_eta is None) != (member_gate is None) or member_eta is not None and not (
            member_eta.shape == member_gate.shape and member_eta.shape[1:] == corners
            and np.all(np.isfinite(member_eta)) and np.all(np.isfinite(member_gate))):
        raise InputError(where, "the refits' finite corner values", "a damaged grid", hint=remedy)
    return ProbabilityTable(meta["names"], nodes, grid, filled_defaults(meta["defaults"], meta["base_scene"]),
                            meta["card"], runs,
                            meta["error"], meta["model_sha256"], meta["base_scene"], meta.get("made_by", {}), low, high,
                            gate, member_eta, member_gate, meta.get("axis_quantities", {}))


def filled_defaults(defaults: dict, base_scene: dict) -> dict:
    """A table's base values of every variable: those it stored, and a variable newer than the table (a blend's
    particle share) as its base scene has it."""
    missing = [name for name in VARIABLES if name not in defaults]
    if not missing:
        return defaults
    from fiberdesign.scene import Scene

    base = Scene.from_dict(base_scene)
    return {**defaults, **{name: VARIABLES[name].of(base) for name in missing}}


def gate_probability(logit) -> np.ndarray:
    """G = 1 / (1 + exp(-logit)) (classifier.GatedPairwiseHazard's gate), the logit clipped to +-50 (G moves by
    < 1e-21 there)."""
    return 1 / (1 + np.exp(-np.clip(logit, -50.0, 50.0)))


def gated_probability(eta, logit) -> np.ndarray:
    """P = G (1 - exp(-exp(eta))), G = :func:`gate_probability` (classifier.GatedPairwiseHazard); eta clipped to
    +-50 as well, where P moves by < 1e-21 and exp never takes its slow path for results below 1e-308."""
    return -np.expm1(-np.exp(np.clip(eta, -50.0, 50.0))) * gate_probability(logit)


def multilinear(grid: np.ndarray, coordinates: np.ndarray, leading: int = 0) -> np.ndarray:
    """Multilinear interpolation of ``grid`` at fractional indices ``coordinates`` (points x axes),
    clamped to the grid: the sum over the 2^d corners of the cell of grid value x prod(weights). The first
    ``leading`` axes of ``grid`` are not interpolated (a stack of grids: the result is stack x points)."""
    shape = np.array(grid.shape[leading:])
    t = np.clip(coordinates, 0, shape - 1)
    low = np.minimum(np.floor(t).astype(int), shape - 2)
    frac = t - low
    if len(t):  # an axis all points share (an envelope's fixed variables): interpolated along once, first
        shared = [j for j in range(len(shape)) if np.all(t[:, j] == t[0, j])]
        for j in reversed(shared):
            i, f = low[0, j], frac[0, j]
            grid = (1 - f) * np.take(grid, i, axis=leading + j) + f * np.take(grid, i + 1, axis=leading + j)
        if len(shared) == len(shape):
            return np.repeat(np.asarray(grid, float)[..., None], len(t), axis=-1)
        kept = [j for j in range(len(shape)) if j not in shared]
        shape, low, frac = shape[kept], low[:, kept], frac[:, kept]
    stack = grid.shape[:leading]
    # one row per node, the stack along it: each corner gathers whole rows. A 100 x 100 envelope's band from
    # 200 refits on a 2x2x15x15x2 grid (profiled with both cores busy): 1.75 s indexing the stacked grid per
    # corner, 1.04 s gathering rows, 0.17 s once the three shared axes are interpolated first
    rows = np.ascontiguousarray(grid.reshape(int(np.prod(stack)), -1).T)
    result = np.zeros((len(t), rows.shape[1]))
    d = len(shape)
    for corner in range(2**d):
        bits = [(corner >> j) & 1 for j in range(d)]
        weight = np.ones(len(t))
        index = []
        for j, b in enumerate(bits):
            weight *= frac[:, j] if b else 1 - frac[:, j]
            index.append(low[:, j] + b)
        result += weight[:, None] * rows[np.ravel_multi_index(tuple(index), tuple(shape))]
    return result.T.reshape(*stack, len(t))


def _to_link(p: np.ndarray, link: str) -> np.ndarray:
    """P on the table's scale (float32 precision, as saved): P itself, or eta = ln(-ln(1 - P))."""
    p = np.asarray(p, float)
    if link == "cloglog":
        p = np.log(-np.log1p(-np.clip(p, 1e-12, 1 - 1e-12)))
    return p.astype(np.float32).astype(float)


def quantity_axis(model, quantity: str, n: int) -> np.ndarray:
    """``n`` log-spaced values of ``quantity`` (features.AXIS_QUANTITY) from its least to its largest over the
    training box of the rate and the viscosity (their corners and a 65 x 65 grid between them)."""
    rate = VARIABLES["rate"].axis(*model.ranges.get("rate", (model.defaults["rate"],) * 2), 65)
    viscosity = VARIABLES["viscosity"].axis(*model.ranges.get("viscosity", (model.defaults["viscosity"],) * 2), 65)
    r, mu = np.meshgrid(rate, viscosity, indexing="ij")
    values = AXIS_QUANTITY[quantity](r.ravel(), mu.ravel(), model.base)
    return np.geomspace(values.min(), values.max(), n)


def node_features(model, names: list, mesh: list, quantities: dict):
    """The model's inputs at the table's nodes (``mesh``: one array per axis, in its units): the features of
    the design point, with each quantity axis's value put in for the inputs made of it (``log_`` + quantity)."""
    flat = {name: m.ravel() for name, m in zip(names, mesh)}
    design = {name: (np.full(len(next(iter(flat.values()))), model.defaults[name]) if name in quantities else v)
              for name, v in flat.items()}
    X = model.feature_table(design)
    for name, quantity in quantities.items():
        for column, value in ((quantity, flat[name]), (f"log_{quantity}", np.log(flat[name]))):
            if column in X:
                X[column] = value
    return X


def node_grids(model, X, shape: tuple, link: str):
    """(grid, gate) at the nodes (``X``: the model's inputs there): a gated hazard's eta and gate logit, each
    exact between nodes; an exposure model's eta (from P it would be lost where P rounds to 1); else P on the
    table's link. float32 values, as saved."""
    if link == "cloglog" and model.gated:
        eta, logit = model.classifier.gate_parts(X)
        return tuple(g.reshape(shape).astype(np.float32).astype(float) for g in (eta, logit))
    if link == "cloglog":
        return model.classifier.log_expected_plugs(X).reshape(shape).astype(np.float32).astype(float), None
    return _to_link(model.classifier.predict_proba(X)[:, 1].reshape(shape), link), None


def tabulate_band(table: ProbabilityTable, model, X, shape: tuple, quantities: dict) -> None:
    """The band into ``table``: a gated hazard's refit parts at the box's corners (exact between them), or
    the refits' percentile surfaces on the nodes (``X`` the model's inputs there, ``shape`` the grid's)."""
    if table.gate is not None:
        corners = np.meshgrid(*[[axis[0], axis[-1]] for axis in table.nodes], indexing="ij")
        parts = model.member_gate_parts_of(node_features(model, table.names, corners, quantities))
        table.member_eta, table.member_gate = (g.reshape(len(g), *corners[0].shape) for g in parts)
        return
    table.low, table.high = (_to_link(b.reshape(shape), table.link) for b in model.band_of_inputs(X))


def build_table(model, model_sha256: str = "", tolerance: float = 0.02, band_tolerance: float = 0.05,
                start: int = 9, max_cells: int = 2_000_000,
                probes: int = 4096, seed: int = 0, made_by: dict | None = None) -> ProbabilityTable:
    """Tabulate ``model`` (a :class:`~fiberdesign.surrogate.model.Surrogate`) on a grid fine enough that P differs from
    the exact model by at most ``tolerance`` at ``probes`` Sobol points of the training box (nodes per axis
    9, 11, 13 ... while the grid stays under ``max_cells``: the smallest such table, as it is shipped and
    read at every ``check``; with many axes, from the most nodes under ``max_cells``), and its bootstrap band
    within ``band_tolerance`` (the band's percentiles switch from refit to refit, so they are not smooth; the
    2.5 % point of 200 refits has a sampling error of that size itself); the measured errors go into
    ``table.error``. An exposure-form model is tabulated as eta = ln(expected plugs), multilinear in the log
    axes for the pairwise hazard (interpolated exactly up to float32, but for the product of two inputs of one
    axis, such as ln(L/D_t) ln(L/d)); a gated one as its hazard's eta and its gate's logit (linear in the
    log axes), exact alike."""
    from scipy.stats import qmc

    names = list(model.ranges)
    defaults, runs = model.defaults, model.run_columns
    unit = qmc.Sobol(len(names), seed=seed).random(probes)
    probe = {name: VARIABLES[name].from_unit(*model.ranges[name], unit[:, j]) for j, name in enumerate(names)}
    exact = model.probability(probe)
    exact_band = None
    quantities = {name: q for name, q in AXIS_QUANTITIES.get(model.feature_set, {}).items() if name in names}
    n = start
    while n ** len(names) > max_cells and n > 3:  # many axes (a geometry campaign's seven): fewer nodes first
        n -= 2
    while True:
        nodes = [quantity_axis(model, quantities[name], n) if name in quantities else
                 VARIABLES[name].axis(*model.ranges[name], n) for name in names]
        mesh = np.meshgrid(*nodes, indexing="ij")
        X = node_features(model, names, mesh, quantities)
        link = "cloglog" if model.exposure else "identity"
        grid, gate = node_grids(model, X, mesh[0].shape, link)
        table = ProbabilityTable(names, nodes, grid, defaults, model.card,
                                 runs, model_sha256=model_sha256, base_scene=model.base.to_dict(),
                                 made_by=dict(made_by or {}), error={"link": link}, gate=gate,
                                 axis_quantities=quantities)
        approx = table.probability(probe)
        diff = np.abs(approx - exact)
        # float32 nodes: |d value| <= 2^-24 |value| at a node, so at any point (a convex combination) P moves by
        # at most that times max dP/d value (1 for P, 1/e for eta) -- added to the measured error as its bound
        roundoff = 2.0**-24 * float(np.abs(grid).max()) * (1 / np.e if link == "cloglog" else 1.0)
        if gate is not None:  # dP/d logit = P (1 - G) <= 1/4
            roundoff += 2.0**-24 * float(np.abs(gate).max()) / 4
        table.error = {"link": link, "gated": gate is not None, "nodes_per_axis": n, "probes": probes, "max_abs": float(diff.max()),
                       "bound": float(diff.max()) + roundoff, "roundoff_bound": roundoff,
                       "rms": float(np.sqrt(np.mean(diff**2))),
                       "verdict_agreement": float(np.mean((approx >= 0.5) == (exact >= 0.5))), "tolerance": tolerance,
                       "within_tolerance": bool(diff.max() <= tolerance)}
        band_ok = True
        if model.members and diff.max() <= tolerance:  # the band, to the same tolerance
            tabulate_band(table, model, X, mesh[0].shape, quantities)
            if exact_band is None:
                exact_band = model.band(probe)
            approx_band = table.band(probe)
            band_error = max(float(np.abs(a - e).max()) for a, e in zip(approx_band, exact_band))
            table.error.update(band_max_abs=band_error, band_tolerance=band_tolerance)
            table.error["within_tolerance"] = band_ok = band_error <= band_tolerance
        if (diff.max() <= tolerance and band_ok) or (n + 2) ** len(names) > max_cells:
            return table
        n += 2
