"""The design variables the surrogate knows: scene field, unit, and the paper's Table 3 sign.

One table (:data:`VARIABLES`) shared by sampling plans, datasets, the
classifier's monotone constraints, envelopes and design checks. ``sign`` is
the direction in which bridging moves when the variable grows (paper,
Table 3): +1 loading, stiffness, cohesion; -1 rate, viscosity; 0 where the
paper gives none. The geometry's signs are those of the paper's floc-to-restriction ratio
beta = D_floc / D_t (eq. 8 and Fig. 13: bridging rises with beta, D_floc rises with the fiber length):
+1 fiber length, -1 restriction diameter.
"""

from __future__ import annotations

from dataclasses import dataclass

from fiberdesign.errors import InputError
from fiberdesign.units import convert, format_si, is_bare_number, mass_rate_to_si, refuse_unit_slip, to_si


@dataclass(frozen=True)
class Variable:
    name: str  # as the CLI and the API spell it
    part: str  # Scene part
    field: str  # field of that part
    kind: str  # fiberdesign.units kind
    si_unit: str
    unit: str  # field unit for tables and plots
    sign: int  # paper's Table 3 (the geometry: beta's): +1 bridging rises with it, -1 falls, 0 none given
    label: str
    log_axis: bool = True  # plotted and compared on a log scale (False: may be zero)

    @property
    def column(self) -> str:
        """Column of a dataset holding the SI value."""
        return self.name

    @property
    def field_column(self) -> str:
        """Column holding the value in the field unit."""
        return self.column_in(self.unit)

    def column_in(self, unit: str) -> str:
        """Column holding the value in ``unit`` (``loading_g_per_L``, ``rate_bpm``)."""
        return f"{self.name}_{unit.replace('/', '_per_').replace('**', '')}"

    def to_si(self, value, where: str | None = None, density=None) -> float:
        """The SI value of ``value``; a rate may be a volume rate, converted with the fluid ``density``
        (kg/m³, or a function returning it: :func:`fiberdesign.units.mass_rate_to_si`; None refuses one)."""
        if self.kind == "mass_flow_rate":
            return mass_rate_to_si(value, density, where or self.name)
        return to_si(value, self.kind, where or self.name)

    def in_unit(self, si_value, unit: str | None = None, si_unit: str | None = None):
        """The SI value (a number or an array) in the field unit, or in ``unit`` (all units here are
        proportional to SI; ``si_unit``: the unit the value is in, when not this variable's)."""
        factor = convert(1.0, si_unit or self.si_unit, unit or self.unit)
        return si_value * factor if not isinstance(si_value, (int, float)) else float(si_value) * factor

    def format(self, si_value: float) -> str:
        return format_si(si_value, self.si_unit, self.unit)

    def of(self, scene) -> float:
        """This variable's SI value in ``scene`` (a blend's particle share: its one species', 0 without one)."""
        if self.part == "particles":
            return float(getattr(scene.particles[0], self.field)) if scene.particles else 0.0
        return float(getattr(getattr(scene, self.part), self.field))

    @property
    def record(self) -> type:
        """The scene record that holds this variable's field (a scene part, or a blend's Particles)."""
        from fiberdesign.scene import PARTS, Particles

        return Particles if self.part == "particles" else PARTS[self.part]

    def log_scaled(self, low: float) -> bool:
        """True when a range starting at ``low`` is spaced and compared in log values."""
        return self.log_axis and low > 0

    def axis(self, low: float, high: float, n: int):
        """``n`` values from ``low`` to ``high``: log-spaced when :meth:`log_scaled`, else even."""
        import numpy as np

        return np.geomspace(low, high, n) if self.log_scaled(low) else np.linspace(low, high, n)

    def from_unit(self, low: float, high: float, u):
        """The point a fraction ``u`` (0-1) of the way from ``low`` to ``high`` on this variable's scale."""
        import numpy as np

        return np.exp(np.log(low) + u * np.log(high / low)) if self.log_scaled(low) else low + u * (high - low)

    def to_unit(self, low: float, high: float, x):
        """Inverse of :meth:`from_unit`: how far ``x`` lies from ``low`` (0) to ``high`` (1) on this variable's
        scale (outside 0-1 beyond the range); linear when a value is not positive."""
        import numpy as np

        x = np.asarray(x, dtype=float)
        if self.log_scaled(low) and np.all(x > 0):
            return np.log(x / low) / np.log(high / low)
        return (x - low) / (high - low)

    @property
    def replace_key(self) -> str:
        """Keyword for :meth:`fiberdesign.Scene.replace`."""
        return f"{self.part}__{self.field}"


VARIABLES: dict[str, Variable] = {v.name: v for v in (
    Variable("loading", "operation", "fiber_loading", "loading", "kg/m**3", "g/L", +1, "fiber loading"),
    Variable("stiffness", "fiber", "youngs_modulus", "pressure", "Pa", "MPa", +1, "fiber Young's modulus"),
    Variable("rate", "operation", "mass_flow_rate", "mass_flow_rate", "kg/s", "kg/s", -1, "mass flow rate"),
    Variable("viscosity", "fluid", "viscosity", "viscosity", "Pa*s", "cP", -1, "viscosity"),
    Variable("cohesion", "fiber", "cohesion", "surface_energy", "J/m**2", "J/m**2", +1, "work of cohesion",
             log_axis=False),
    Variable("fiber_length", "fiber", "length", "length", "m", "mm", +1, "fiber length"),
    Variable("restriction_diameter", "geometry", "restriction_diameter", "length", "m", "in", -1,
             "restriction diameter"),
    # a blend's one particle species (Scene.particles): its share of the loading by mass; no Table 3 sign
    Variable("particle_share", "particles", "share", "dimensionless", "", "percent", 0,
             "particles' share of the loading", log_axis=False),
)}
REQUIRED = ("loading", "stiffness", "rate", "viscosity")

# The units of each output system (`check`/`envelope --units`): "lab" is each variable's own unit (above);
# "field" the oilfield's, a loading in lb per 1 000 gal, a modulus in psi, a rate as a volume rate in barrels
# per minute (fiberdesign.units.DEFINITIONS), a restriction in inches.
FIELD_UNITS = {"loading": "ppt", "stiffness": "psi", "rate": "bpm", "viscosity": "cP", "cohesion": "J/m**2",
               "fiber_length": "mm", "restriction_diameter": "in", "particle_share": "percent"}
UNIT_SYSTEMS = ("lab", "field")


@dataclass(frozen=True)
class Display:
    """How design values are shown: in ``system`` "lab" (each variable's :attr:`Variable.unit`: g/L, MPa,
    kg/s, cP) or "field" (:data:`FIELD_UNITS`: ppt, psi, bpm, cP, in). A mass rate shown as a volume rate is
    Q = ṁ / ρ with the fluid ``density`` (kg/m³, the model's base scene's)."""

    system: str = "lab"
    density: float | None = None

    def __post_init__(self):
        if self.system not in UNIT_SYSTEMS:
            raise InputError("--units", f"one of {', '.join(UNIT_SYSTEMS)}", self.system)

    def unit(self, var: Variable) -> str:
        return FIELD_UNITS[var.name] if self.system == "field" else var.unit

    def label(self, var: Variable) -> str:
        """An axis label's name: a rate shown as a volume rate is a "pump rate", not a mass flow rate."""
        return "pump rate" if self.system == "field" and var.kind == "mass_flow_rate" else var.label

    def value(self, var: Variable, si_value):
        """The SI value (a number or an array) in this display's unit."""
        if self.system == "lab":
            return var.in_unit(si_value)
        if var.kind != "mass_flow_rate":
            return var.in_unit(si_value, self.unit(var))
        if self.density is None:
            raise InputError("--units", "lab here (a rate shown in bpm needs the fluid's density)", self.system)
        return var.in_unit(si_value / self.density, self.unit(var), si_unit="m**3/s")

    def format(self, var: Variable, si_value: float) -> str:
        if self.system == "lab":
            return var.format(si_value)
        return f"{self.value(var, float(si_value)):.6g} {self.unit(var)}"

    def column(self, var: Variable) -> str:
        """A table column holding the variable in this display's unit (``loading_g_per_L``, ``rate_bpm``)."""
        return var.column_in(self.unit(var))


def design_scene(base, values: dict[str, float], labels: dict[str, str] | None = None):
    """``base`` with the design ``values`` (SI floats by variable name), validated as every scene is: finite,
    inside the physical range, the loading below the fibers' random packing limit, the restriction
    narrower than the pipe and wider than a sphere (:mod:`fiberdesign.scene`). An InputError names the
    variable as ``labels`` spells it (``{"loading": "--loading"}``; default: its name)."""
    import warnings

    labels = labels or {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # coarse-fiber notes are for runs, not for a check of values
            return base.replace(**{VARIABLES[name].replace_key: value for name, value in values.items()})
    except InputError as err:
        for name in values:
            var = VARIABLES[name]
            if var.part == "particles" and err.where == "Scene.particles":
                raise InputError(labels.get(name, name), "0 here: the base scene has no particle species to give a "
                                 "share (a model trained on fibers alone)", var.format(values[name])) from None
            if err.where == f"{var.record.__name__}.{var.field}":
                raise InputError(labels.get(name, name), err.constraint, var.format(values[name])) from None
        given = ", ".join(f"{labels.get(k, k)} {VARIABLES[k].format(v)}" for k, v in values.items()
                          if v != VARIABLES[k].of(base))
        raise InputError(err.where, err.constraint, err.value,
                         hint=f"in the model's base scene with {given or 'its own values'}") from None


def checked_point(base, values: dict, labels: dict | None = None) -> dict[str, float]:
    """Every design variable's SI value at a point (``values``, SI by variable name; the others from
    ``base``), validated by :func:`design_scene`."""
    given = {}
    for name, value in values.items():
        var = variable(name, "design values")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            try:
                value = float(value)  # numpy scalars and 0-d arrays
            except (TypeError, ValueError):
                raise InputError((labels or {}).get(var.name, var.name), f"a number in {var.si_unit} (SI)",
                                 value) from None
        given[var.name] = float(value)
    design_scene(base, given, labels)
    return {name: given.get(name, var.of(base)) for name, var in VARIABLES.items()}


def check_design_arrays(values) -> None:
    """Refuse design values (SI arrays by variable name) that no formula may see: not finite, or breaking
    their scene field's sign (> 0, or >= 0 for cohesion). :func:`design_scene` checks one point fully."""
    import dataclasses

    import numpy as np

    for name in values:
        if name not in VARIABLES:  # other columns of a dataset
            continue
        var = VARIABLES[name]
        x = np.asarray(values[name], dtype=float)
        f = next(f for f in dataclasses.fields(var.record) if f.name == var.field)
        check = f.metadata["check"]
        allowed = {"nonnegative": (x >= 0, ">= 0"), "unit_interval": ((x >= 0) & (x <= 1), "in [0, 1]")}
        inside, said = allowed.get(check, (x > 0, "> 0"))
        ok = np.isfinite(x) & inside
        if not ok.all():
            raise InputError(name, f"finite values {said}", float(x[~ok].flat[0]))


def si_values(values: dict, where: str, density: float | None = None) -> dict[str, float]:
    """``{"loading": "12 g/L", "rate": "10 bpm", ...}`` -> SI floats by variable name; a volume rate is
    converted with the fluid ``density`` (kg/m³, the model's base scene's); an InputError names a bad key or
    value."""
    return {variable(name, where).name: VARIABLES[name].to_si(value, name, density)
            for name, value in values.items()}


def refuse_unit_slips(given: dict, ranges: dict, labels: dict | None = None) -> None:
    """The bare-number rule where a model answers (:func:`fiberdesign.units.refuse_unit_slip`): an InputError
    for a design value ``given`` as a bare number (by variable name, as the user wrote it) more than
    ``UNIT_SLIP_FACTOR`` times outside the model's training ``ranges`` (SI)."""
    for name, value in given.items():
        var = variable(name, "design values")
        if var.name in ranges and is_bare_number(value):
            refuse_unit_slip(value, var.to_si(value, name), ranges[var.name], (labels or {}).get(var.name, var.name),
                             var.si_unit, var.unit, "the model's training range")


def bare_design_values(data: dict) -> dict:
    """The design values a scene's TOML tables (``data``, as read) give as bare numbers
    (:func:`fiberdesign.units.is_bare_number`: a TOML number, or a string of a number alone), by variable name."""
    bare = {}
    for name, var in VARIABLES.items():
        table = data.get(var.part)
        value = table.get(var.field) if isinstance(table, dict) else None
        if is_bare_number(value):
            bare[name] = value
    return bare


def variable(name: str, where: str = "variable") -> Variable:
    """The variable called ``name``, or an InputError listing the known ones."""
    try:
        return VARIABLES[name]
    except KeyError:
        raise InputError(where, f"one of {', '.join(VARIABLES)}", name) from None
