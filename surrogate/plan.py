"""Sampling plans: which scenes a campaign runs, read from TOML.

A plan names a base scene, the ranges of the design variables (required:
loading, stiffness, rate, viscosity; optional: cohesion, fiber_length,
restriction_diameter), a sampler (Sobol or Latin hypercube, both from
``scipy.stats.qmc``), the number of design points and the seeds per point::

    [plan]
    base = "campaign_base.toml"    # scene TOML, relative to the plan file
    points = 256
    method = "sobol"               # or "lhs"
    sampler_seed = 1
    seeds_per_point = 1            # replicate runs of a point with different seeds
    first_seed = 1
    fixed_pumped_mass = true       # injection time = base time x base rate / rate
    max_throat_reynolds = 15000    # optional: leave out points beyond the flow model's range
    preset = "fast"                # numerics preset of the runs (the default); "custom": the base's own

    [variables.loading]
    low = "2 g/L"
    high = "30 g/L"
    scale = "log"                  # or "linear"; low = high fixes the variable

With ``fixed_pumped_mass`` (the default) every rate pumps the same fluid mass
as the base scene, so a loading pumps the same fibers at every rate, as in the
Table 3 and Fig. 14 studies: the rate then acts through the flow alone.
Point i with replicate r runs with seed ``first_seed + i * seeds_per_point + r``.

``max_throat_reynolds`` keeps only design points whose throat Reynolds number
4 m_dot / (pi D_t mu) is at most that value: the sampler's sequence is drawn
further and the first ``points`` that qualify are kept (rejection on the
low-discrepancy sequence). The steady laminar flow field is no model of the
turbulent jet of thin fluid at high rate, and there one-way runs blow up
(the shipped campaign's first runs at throat Re 3.6e4-3e5 did).

A plan over the fiber length keeps the base fiber's sphere spacing
(``Fiber.sphere_spacing``, unless the base sets its own): a 6 mm fiber is a
chain of 4 of the 1.6 mm spheres 1.49 mm apart, a 20 mm one of 13, as the 15 mm
fiber is of 10, so the length moves and the chain's resolution does not.

``preset`` sets the runs' numerics (``fiberdesign.scene.PRESETS``; default
:data:`CAMPAIGN_PRESET`, the cheapest preset whose outcomes agree with
``accurate`` on >= 90 % of the scenes measured: benchmarks/results/time_vs_error
and cheapest_setting); ``"custom"`` keeps
the base scene's numerics as written.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from fiberdesign.errors import InputError

from .variables import REQUIRED, VARIABLES, variable

METHODS = ("sobol", "lhs")
MAX_POINTS = 100_000  # design points of one plan
SCALES = ("log", "linear")


@dataclass(frozen=True)
class Range:
    """Range of one design variable, SI."""

    name: str
    low: float
    high: float
    scale: str = "log"

    def __post_init__(self):
        where = f"variables.{self.name}"
        if self.scale not in SCALES:
            raise InputError(f"{where}.scale", f"one of {', '.join(SCALES)}", self.scale)
        if not (math.isfinite(self.low) and math.isfinite(self.high) and self.high >= self.low):
            raise InputError(f"{where}.high", f">= low = {self.low:g} (equal fixes the variable)", self.high)
        if self.scale == "log" and self.low <= 0:
            raise InputError(f"{where}.low", "> 0 on a log scale", self.low)
        if self.low < 0:
            raise InputError(f"{where}.low", ">= 0", self.low)

    def from_unit(self, u):
        """Map u in [0, 1] onto the range (geometric on a log scale)."""
        import numpy as np

        u = np.asarray(u, dtype=float)
        if self.high == self.low:
            return np.full_like(u, self.low)
        if self.scale == "log":
            return np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))
        return self.low + u * (self.high - self.low)

    def to_unit(self, x):
        """Inverse of :meth:`from_unit`."""
        import numpy as np

        x = np.asarray(x, dtype=float)
        if self.high == self.low:
            return np.zeros_like(x)
        if self.scale == "log":
            return (np.log(x) - np.log(self.low)) / (np.log(self.high) - np.log(self.low))
        return (x - self.low) / (self.high - self.low)


# Numerics preset of a campaign's runs unless its plan names another ([plan] preset; "custom": the base
# scene's numerics as they are): the cheapest preset whose outcomes agreed with accurate's numerics on >= 90 %
# of the 20 scenes with temporary plugs (with the compiled fix, safety 0.6 and a scaled inertia since issue 23:
# 18/20 at 0.17 x their wall time, benchmarks/results/fix_throughput/fast_rechosen); on the 10 time-against-error
# scenes 8/10 with the sweep's base and 7/10 with fine, against a chaos floor of 8/10, at 0.11 x the base's
# wall time (benchmarks/results/time_vs_error).
CAMPAIGN_PRESET = "fast"


@dataclass(frozen=True)
class SamplingPlan:
    base: "object"  # fiberdesign.Scene
    ranges: tuple[Range, ...]
    points: int = 256
    method: str = "sobol"
    sampler_seed: int = 1
    seeds_per_point: int = 1
    first_seed: int = 1
    fixed_pumped_mass: bool = True
    max_throat_reynolds: float | None = None
    source: dict = field(default_factory=dict, compare=False)  # the TOML as read, for the campaign record

    def __post_init__(self):
        if self.method not in METHODS:
            raise InputError("plan.method", f"one of {', '.join(METHODS)}", self.method)
        from fiberdesign.scene import MAX_SEED

        for name, value, low, high in (("points", self.points, 1, MAX_POINTS),
                                       ("seeds_per_point", self.seeds_per_point, 1, 1000),
                                       ("first_seed", self.first_seed, 0, MAX_SEED),
                                       ("sampler_seed", self.sampler_seed, 0, MAX_SEED)):
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
                raise InputError(f"plan.{name}", f"an integer in [{low}, {high}]", value)
        if not isinstance(self.fixed_pumped_mass, bool):
            raise InputError("plan.fixed_pumped_mass", "true or false", self.fixed_pumped_mass)
        if self.max_throat_reynolds is not None and not (
                isinstance(self.max_throat_reynolds, (int, float)) and not isinstance(self.max_throat_reynolds, bool)
                and 0 < self.max_throat_reynolds < math.inf):
            raise InputError("plan.max_throat_reynolds", "a finite number > 0", self.max_throat_reynolds)
        names = [r.name for r in self.ranges]
        missing = [n for n in REQUIRED if n not in names]
        if missing:
            raise InputError("variables", f"ranges for {', '.join(REQUIRED)}", f"missing {', '.join(missing)}")

    @property
    def names(self) -> list[str]:
        return [r.name for r in self.ranges]

    def unit_points(self, count: int | None = None):
        """count (default: points) x variables in [0, 1): the sampler's sequence, before any constraint."""
        import warnings

        from scipy.stats import qmc

        d, count = len(self.ranges), count or self.points
        if self.method == "sobol":
            sampler = qmc.Sobol(d, scramble=True, seed=self.sampler_seed)
            with warnings.catch_warnings():  # a count that is not a power of 2 loses Sobol's balance, not its use
                warnings.simplefilter("ignore", UserWarning)
                return sampler.random(count)
        return qmc.LatinHypercube(d, seed=self.sampler_seed).random(count)

    def admissible(self, table):
        """Boolean mask of the design points (SI table by variable) that the plan's constraints allow."""
        import numpy as np

        if self.max_throat_reynolds is None:
            return np.ones(len(table), dtype=bool)
        from .features import physics_features

        return (physics_features(table, self.base).reynolds_throat <= self.max_throat_reynolds).to_numpy()

    def design(self):
        """The design points as a table of SI values (one column per variable)."""
        import pandas as pd

        count = self.points
        for _ in range(12):
            unit = self.unit_points(count)
            table = pd.DataFrame({r.name: r.from_unit(unit[:, j]) for j, r in enumerate(self.ranges)})
            keep = self.admissible(table)
            if keep.sum() >= self.points:
                return table[keep].head(self.points).reset_index(drop=True)
            count *= 2
        raise InputError("plan.max_throat_reynolds", "a limit that some of the ranges' points meet",
                         self.max_throat_reynolds)

    def scene_at(self, values: dict, seed: int):
        """The base scene with ``values`` (SI, by variable name) and ``seed``."""
        base = self.base
        changes = {VARIABLES[name].replace_key: float(v) for name, v in values.items()}
        if self.fixed_pumped_mass and "rate" in values:
            pumped = base.operation.injection_time * base.operation.mass_flow_rate  # kg of fluid
            changes["operation__injection_time"] = pumped / float(values["rate"])
        return base.replace(seed=int(seed), **changes)

    def scenes(self) -> list[tuple[int, int, object]]:
        """(point, replicate, scene) for every run of the plan, in order."""
        out = []
        for i, row in enumerate(self.design().to_dict("records")):
            for r in range(self.seeds_per_point):
                out.append((i, r, self.scene_at(row, self.first_seed + i * self.seeds_per_point + r)))
        return out

    def bounds(self) -> dict[str, tuple[float, float]]:
        return {r.name: (r.low, r.high) for r in self.ranges}

    @classmethod
    def from_toml(cls, path: str | Path) -> "SamplingPlan":
        from fiberdesign.scene import read_toml

        return cls.from_dict(read_toml(path, "plan file"), root=Path(path).parent)

    @classmethod
    def from_dict(cls, data: dict, root: Path | None = None) -> "SamplingPlan":
        from fiberdesign.scene import Scene

        from fiberdesign.errors import short_repr

        unknown = set(data) - {"plan", "variables"}
        if unknown:
            raise InputError("plan file", "tables [plan] and [variables.*] only",
                             ", ".join(map(short_repr, sorted(unknown))))
        for table in ("plan", "variables"):
            if not isinstance(data.get(table, {}), dict):
                raise InputError(table, "a table", data[table])
        plan = dict(data.get("plan", {}))
        known = {"base", "points", "method", "sampler_seed", "seeds_per_point", "first_seed", "fixed_pumped_mass",
                 "max_throat_reynolds", "preset"}
        extra = set(plan) - known
        if extra:
            raise InputError("plan", f"keys among {', '.join(sorted(known))}", ", ".join(sorted(extra)))
        base = plan.pop("base", None)
        if base is not None and not isinstance(base, str):
            raise InputError("plan.base", "the path of a scene TOML, relative to the plan file", base)
        if base is None:
            scene = Scene()
        else:
            base_path = Path(base) if root is None or Path(base).is_absolute() else Path(root) / base
            scene = Scene.from_toml(base_path)
        from fiberdesign.scene import PRESETS

        preset = plan.pop("preset", CAMPAIGN_PRESET)
        if not isinstance(preset, str) or preset not in PRESETS:
            raise InputError("plan.preset", f"one of {', '.join(PRESETS)} ('custom': the base scene's numerics "
                             "as they are)", preset)
        if preset != "custom":
            scene = scene.replace(numerics=scene.numerics.with_preset(preset))
        from .variables import design_scene

        if "fiber_length" in data.get("variables", {}) and not scene.fiber.sphere_spacing:
            scene = scene.replace(fiber__sphere_spacing=scene.fiber.bond_length)  # module docstring
        ranges = []
        for name, spec in data.get("variables", {}).items():
            var = variable(name, "variables")
            if not isinstance(spec, dict) or not {"low", "high"} <= set(spec) or set(spec) - {"low", "high", "scale"}:
                raise InputError(f"variables.{name}", "a table with low, high and optionally scale", spec)
            ends = {end: var.to_si(spec[end], f"variables.{name}.{end}", scene.fluid.density) for end in ("low", "high")}
            for end, value in ends.items():  # each end is a scene of the base: finite, physical, below packing
                design_scene(scene, {name: value}, {name: f"variables.{name}.{end}"})
            ranges.append(Range(name, ends["low"], ends["high"], spec.get("scale", "log")))
        return cls(base=scene, ranges=tuple(ranges), source=data, **plan)
