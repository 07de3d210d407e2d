"""The scene model: what is simulated, as frozen dataclasses in SI units.

A :class:`Scene` holds a :class:`Fiber`, a :class:`Fluid`, a
:class:`Geometry`, an :class:`Operation`, :class:`Numerics` and a seed. Every
quantity is a float in SI inside; any field also accepts a string with a field
unit (``Fluid(viscosity="60 cP")``), converted once by :mod:`fiberdesign.units`.
Every field is validated in ``__post_init__``; a bad value raises
:class:`~fiberdesign.errors.InputError` naming the field, the constraint and the
value, before any engine starts.

Defaults are the paper's Table 4 set-up (fluid 923 kg/m³ and 60 cP, 1 kg/s,
fibers 1400 kg/m³ and 1.5 cm long, spheres of 1.6 mm, E = 3.7 MPa, loading
17 g/L; a 1 in pipe narrowing to 0.25 in, 5.5 in long) with the contact
parameters of its Table 1. The paper prints densities in "g/L"; they are g/cm³.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import groups
from .errors import InputError
from .units import SI_UNITS, mass_rate_to_si, to_si

INCH = 0.0254  # m

# Random packing limit of rods (Philipse 1996, Langmuir 12, 1127): phi * L/d ~ 5.4
# for long rods; spheres pack randomly to 0.64.
RANDOM_PACKING_ROD_CONSTANT = 5.4
RANDOM_PACKING_SPHERES = 0.64

COUPLING_MODES = ("one-way", "two-way", "auto")
INJECTION_MODES = ("dispersed", "flocs", "flocculation-zone")
GRAVITY_MODES = ("horizontal", "upward-flow", "downward-flow", "off")  # pipe placement; g along -z, -x, +x, none
STANDARD_GRAVITY = 9.80665  # m/s²
# Named numerics (Numerics.preset): the knobs each one fixes. Chosen from the measured time-against-error
# front (benchmarks/time_vs_error.py, results in benchmarks/results/time_vs_error) and the 20 boundary scenes
# (benchmarks/cheapest_setting.py, benchmarks/results/fix_throughput); re-chosen with the compiled fix (issue
# 23): accurate evaluates the forces every 2 steps (the same outcomes and a 1e-4 Jeffery error, at half the
# fix's cost per step); fast scales the spheres' rotational inertia by 3 (the bond rotation limit x sqrt 3,
# so bond shear sets the step) and takes 0.6 of it with the forces every step (held for more steps at that
# step, the drag pumps the fastest mode and tore a fiber on the boundary scenes: timestep.HELD_FORCE_RESONANCE);
# balanced stays the shipped campaign's numerics. "custom" fixes none.
SHARED_PRESET_KNOBS = {"contact_softening": 1.0, "flow_resolution": 1.0}
PRESETS: dict[str, dict[str, Any]] = {
    "custom": {},
    "accurate": {"timestep_safety": 0.15, "drag_interval": 2, "rotational_inertia": 1.0, **SHARED_PRESET_KNOBS},
    "balanced": {"timestep_safety": 0.3, "drag_interval": 5, "rotational_inertia": 1.0, **SHARED_PRESET_KNOBS},
    "fast": {"timestep_safety": 0.6, "drag_interval": 1, "rotational_inertia": 3.0, **SHARED_PRESET_KNOBS},
}
# The fast preset's knobs until issue 23 re-chose it: the numerics of the silo studies and of the benchmarks'
# "before" settings, which stay what they were
FAST_BEFORE_ISSUE_23: dict[str, Any] = {"timestep_safety": 0.45, "drag_interval": 5}


class FiberModelWarning(UserWarning):
    """A fiber is valid but coarse enough to change its contacts."""


def quantity(default: float, kind: str, check: str = "positive", doc: str = ""):
    """A dataclass field holding an SI float of physical ``kind``.

    ``check`` is one of ``positive`` (> 0), ``nonnegative`` (>= 0),
    ``fraction`` (in (0, 1]), ``unit_interval`` ([0, 1]) or ``poisson`` ((-1, 0.5)).
    """
    return field(default=default, metadata={"kind": kind, "check": check, "doc": doc})


_CHECKS = {
    "positive": (lambda v: v > 0, "a finite number > 0"),
    "nonnegative": (lambda v: v >= 0, "a finite number >= 0"),
    "fraction": (lambda v: 0 < v <= 1, "a finite number in (0, 1]"),
    "unit_interval": (lambda v: 0 <= v <= 1, "a finite number in [0, 1]"),
    "poisson": (lambda v: -1 < v < 0.5, "a finite number in (-1, 0.5)"),
}
# The range of every quantity a scene may hold, SI, by kind: wide enough for any lab or field value (a
# nanometre to a kilometre, a gas's viscosity to pitch's), narrow enough that no formula downstream
# overflows or divides by a denormal. A "positive" quantity must lie in [low, high]; any other, at most high.
QUANTITY_RANGE = {
    "length": (1e-9, 1e3),
    "density": (1e-3, 1e5),
    "viscosity": (1e-7, 1e9),
    "pressure": (1.0, 1e13),
    "mass_flow_rate": (1e-9, 1e4),
    "loading": (1e-9, 1e5),
    "time": (1e-12, 1e7),
    "surface_energy": (1e-12, 1e3),
    "dimensionless": (1e-9, 1e6),
}


def check_quantity(value: float, kind: str, check: str, where: str) -> float:
    """``value`` (SI) if it meets ``check`` (a key of the checks above) and :data:`QUANTITY_RANGE`, else an
    InputError naming ``where`` and the limit it breaks."""
    ok, constraint = _CHECKS[check]
    if not (math.isfinite(value) and ok(value)):
        raise InputError(where, constraint, value)
    low, high = QUANTITY_RANGE[kind]
    unit = f" {SI_UNITS[kind]}" if SI_UNITS[kind] else ""
    if value > high:
        raise InputError(where, f"at most {high:g}{unit} (beyond what this model is built for)", value)
    if check == "positive" and value < low:
        raise InputError(where, f"at least {low:g}{unit} (below what this model is built for)", value)
    return value


def _convert_and_check(obj) -> None:
    """Convert quantity fields of a frozen dataclass to SI and check them."""
    cls = type(obj).__name__
    for f in dataclasses.fields(obj):
        kind = f.metadata.get("kind")
        if kind is None:
            continue
        where = f"{cls}.{f.name}"
        given = getattr(obj, f.name)
        # a volume rate needs the fluid's density: a Scene converts it first (with_mass_rate), a lone part refuses it
        si = mass_rate_to_si(given, None, where) if kind == "mass_flow_rate" else to_si(given, kind, where)
        value = check_quantity(si, kind, f.metadata["check"], where)
        object.__setattr__(obj, f.name, value)


MAX_SPECIES = 8  # a fiber and particle species in one scene (LAMMPS atom types 1, 2, ...)
MAX_SEED = 2**31 - 1000  # LAMMPS takes 32-bit seeds; the engine adds small offsets to a scene's
MAX_COUNT = 10**6  # spheres per fiber, steps between exchanges: beyond any run this model can afford


def with_mass_rate(operation: dict[str, Any], fluid) -> dict[str, Any]:
    """Operation fields with a volume rate given for ``mass_flow_rate`` (``"10 bbl/min"``) converted with
    ``fluid``'s density: ṁ = ρ Q (kg/s)."""
    if "mass_flow_rate" not in operation:
        return operation
    return {**operation, "mass_flow_rate": mass_rate_to_si(operation["mass_flow_rate"], fluid.density,
                                                           "Operation.mass_flow_rate")}


def _check_int(obj, name: str, minimum: int, maximum: int = MAX_COUNT) -> None:
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, int) or not minimum <= value <= maximum:
        raise InputError(f"{type(obj).__name__}.{name}", f"an integer in [{minimum}, {maximum}]", value)


def _check_choice(obj, name: str, choices: tuple[str, ...]) -> None:
    value = getattr(obj, name)
    if value not in choices:
        raise InputError(f"{type(obj).__name__}.{name}", f"one of {', '.join(choices)}", value)


def spheres_at_spacing(length: float, diameter: float, spacing: float) -> int:
    """Spheres of a chain ``length`` long (end to end) whose centres are nearest ``spacing`` apart:
    round((length - diameter) / spacing) + 1, at least 2 (m, m, m)."""
    return max(2, round((length - diameter) / spacing) + 1)


@dataclass(frozen=True)
class Fiber:
    """A flexible fiber: a chain of ``spheres`` bonded spheres (or as many as ``sphere_spacing`` asks).

    The chain spans ``length`` from end to end: sphere centres are
    ``(length - diameter) / (spheres - 1)`` apart (a :class:`FiberModelWarning`
    says when that exceeds two diameters, so that another sphere could slip
    through the chain). A fiber of one sphere
    (``length == diameter``) is a particle, a particulate diverter. Its mass is
    that of a spherocylinder, ``density * (pi d^2/4 (L - d) + pi d^3/6)``,
    shared equally by its spheres. Bending and stretching stiffness come from
    :attr:`bond_modulus` = ``youngs_modulus`` x ``stiffness_calibration`` (Euler-Bernoulli, see
    :mod:`fiberdesign.mechanics`);
    contacts use ``contact_modulus`` (Hertz).
    """

    length: float = quantity(0.015, "length", doc="m, end to end")
    diameter: float = quantity(1.6e-3, "length", doc="m, sphere and fiber diameter")
    spheres: int = 10
    density: float = quantity(1400.0, "density", doc="kg/m^3")
    youngs_modulus: float = quantity(3.7e6, "pressure", doc="Pa, bending/stretching modulus of the fiber")
    contact_modulus: float = quantity(100e6, "pressure", doc="Pa, Hertz modulus of the spheres (Table 1)")
    poisson_ratio: float = quantity(0.35, "dimensionless", "poisson")
    friction: float = quantity(0.61, "dimensionless", "nonnegative", doc="fiber-fiber static friction")
    restitution: float = quantity(0.5, "dimensionless", "fraction", doc="fiber-fiber, normal and tangential")
    wall_friction: float = quantity(0.35, "dimensionless", "nonnegative")
    wall_restitution: float = quantity(0.01, "dimensionless", "fraction")
    cohesion: float = quantity(0.0, "surface_energy", "nonnegative", doc="J/m^2, work of cohesion; 0 = off")
    stiffness_calibration: float = quantity(1.0, "dimensionless", doc="the bonds use youngs_modulus x this "
                                            "(1 = none; see bond_modulus)")
    sphere_spacing: float = quantity(0.0, "length", "nonnegative", doc="m; 0: ``spheres`` as given; > 0: "
                                     "spheres = round((length - diameter) / sphere_spacing) + 1 (at least 2), so "
                                     "a longer fiber is a longer chain of the same spheres and bonds")

    def __post_init__(self):
        _convert_and_check(self)
        if self.sphere_spacing > 0:  # the chain's resolution follows the length (a campaign over the length)
            object.__setattr__(self, "spheres", spheres_at_spacing(self.length, self.diameter, self.sphere_spacing))
        _check_int(self, "spheres", 1)
        if self.length < self.diameter * (1 - 1e-12):
            raise InputError("Fiber.length", f">= Fiber.diameter = {self.diameter:g} m", self.length)
        if self.spheres == 1 and not math.isclose(self.length, self.diameter, rel_tol=1e-9):
            raise InputError("Fiber.length", "equal to Fiber.diameter for a one-sphere particle", self.length,
                             hint="a fiber of one sphere is a particle")
        if self.spheres > 1:
            if math.isclose(self.length, self.diameter, rel_tol=1e-9):
                raise InputError("Fiber.length", f"> Fiber.diameter = {self.diameter:g} m for a chain of "
                                 f"{self.spheres} spheres", self.length)
            if self.bond_length > 2 * self.diameter:
                warnings.warn(f"Fiber: sphere centres are {self.bond_length / self.diameter:.3g} diameters apart "
                              f"(> 2): another fiber's sphere can pass between them; use spheres >= "
                              f"{math.ceil((self.length - self.diameter) / (2 * self.diameter)) + 1} for contacts "
                              "to hold", FiberModelWarning, stacklevel=3)

    @property
    def bond_modulus(self) -> float:
        """Modulus the chain's bonds are built with, Pa: ``youngs_modulus * stiffness_calibration``.

        The calibration stands for what a coarse chain cannot have: one model fiber of ten 1.6 mm spheres
        stands for many real fibers, and the network stiffness of their floc has to come from the chain's
        bending stiffness. 1 keeps the given modulus; the flocculation-zone model reproduces the paper's
        Fig. 14 with 59.5 on Table 4's 3.7 MPa (220 MPa; studies/results/zone_calibration).
        """
        return self.youngs_modulus * self.stiffness_calibration

    @property
    def bond_length(self) -> float:
        """Distance between neighbouring sphere centres, m (0 for a particle)."""
        return 0.0 if self.spheres == 1 else (self.length - self.diameter) / (self.spheres - 1)

    @property
    def volume(self) -> float:
        """Spherocylinder volume, m³: pi d²/4 (L - d) + pi d³/6."""
        d = self.diameter
        return math.pi * d**2 / 4 * (self.length - d) + math.pi * d**3 / 6

    @property
    def mass(self) -> float:
        """Fiber mass, kg."""
        return self.density * self.volume

    @property
    def sphere_mass(self) -> float:
        """Mass of one sphere, kg (the fiber mass shared equally)."""
        return self.mass / self.spheres

    @property
    def aspect_ratio(self) -> float:
        """c = L/d."""
        return self.length / self.diameter


@dataclass(frozen=True)
class Particles:
    """A particulate diverter in a blend: spheres of one size and density with their share of the loading.

    ``share`` is the fraction by mass of ``Operation.fiber_loading`` (the diverter's loading, fibers and
    particles together) that these particles carry; the fibers carry what the particle species leave. The
    particles' contacts are the fiber's (:meth:`Scene.bodies`): one diverter material.
    """

    diameter: float = quantity(1.6e-3, "length", doc="m")
    density: float = quantity(1400.0, "density", doc="kg/m^3")
    share: float = quantity(0.5, "dimensionless", "unit_interval", doc="of the loading, by mass")

    def __post_init__(self):
        _convert_and_check(self)


@dataclass(frozen=True)
class Fluid:
    """A Newtonian carrier fluid."""

    density: float = quantity(923.0, "density", doc="kg/m^3")
    viscosity: float = quantity(0.06, "viscosity", doc="Pa s (60 cP)")

    def __post_init__(self):
        _convert_and_check(self)


@dataclass(frozen=True)
class Geometry:
    """A pipe along +x that narrows through a linear taper into a throat.

    From the inlet at x = 0: a straight pipe of ``pipe_diameter``, a cone of
    ``taper_length`` down to ``restriction_diameter``, and a throat of that
    diameter and ``throat_length`` ending at the outlet x = ``length``.
    """

    pipe_diameter: float = quantity(1.0 * INCH, "length", doc="m")
    restriction_diameter: float = quantity(0.25 * INCH, "length", doc="m")
    length: float = quantity(5.5 * INCH, "length", doc="m, inlet to outlet")
    taper_length: float = quantity(0.020, "length", doc="m")
    throat_length: float = quantity(0.010, "length", doc="m")

    def __post_init__(self):
        _convert_and_check(self)
        if self.restriction_diameter >= self.pipe_diameter:
            raise InputError("Geometry.restriction_diameter",
                             f"< Geometry.pipe_diameter = {self.pipe_diameter:g} m", self.restriction_diameter)
        if self.taper_length + self.throat_length >= self.length:
            raise InputError("Geometry.length", "> taper_length + throat_length = "
                             f"{self.taper_length + self.throat_length:g} m", self.length)

    @property
    def taper_start(self) -> float:
        """x where the cone begins, m."""
        return self.length - self.taper_length - self.throat_length

    @property
    def throat_start(self) -> float:
        """x where the throat begins, m."""
        return self.length - self.throat_length

    @property
    def volume(self) -> float:
        """Fluid volume of pipe, cone and throat, m³."""
        R, r = self.pipe_diameter / 2, self.restriction_diameter / 2
        cone = math.pi * self.taper_length * (R * R + R * r + r * r) / 3
        return math.pi * R * R * self.taper_start + cone + math.pi * r * r * self.throat_length

    def radius_at(self, x):
        """Wall radius at axial position x, m (an array of them for an array of positions)."""
        R, r = self.pipe_diameter / 2, self.restriction_diameter / 2
        if not isinstance(x, (int, float)):
            import numpy as np

            x = np.asarray(x, dtype=float)
            return np.where(x <= self.taper_start, R, np.where(
                x >= self.throat_start, r, R + (r - R) * (x - self.taper_start) / self.taper_length))
        if x <= self.taper_start:
            return R
        if x >= self.throat_start:
            return r
        return R + (r - R) * (x - self.taper_start) / self.taper_length


@dataclass(frozen=True)
class Operation:
    """The pumping schedule: rate, fiber loading and how fibers are injected."""

    mass_flow_rate: float = quantity(1.0, "mass_flow_rate", doc="kg/s of fluid")
    fiber_loading: float = quantity(17.0, "loading", doc="kg/m^3 = g/L of fiber in the fluid")
    injection_time: float = quantity(1.0, "time", doc="s of fiber injection")
    injection_mode: str = "dispersed"
    flocculation_time: float = quantity(2e-3, "time", doc="s, e-folding time of the flocculation zone's pull "
                                        "(injection_mode 'flocculation-zone')")
    gravity: str = "horizontal"

    def __post_init__(self):
        _convert_and_check(self)
        _check_choice(self, "injection_mode", INJECTION_MODES)
        _check_choice(self, "gravity", GRAVITY_MODES)

    @property
    def gravity_vector(self) -> tuple[float, float, float]:
        """g, m/s², in the pipe's frame (flow along +x): horizontal pipe -z, upward flow -x."""
        g = STANDARD_GRAVITY
        return {"horizontal": (0.0, 0.0, -g), "upward-flow": (-g, 0.0, 0.0), "downward-flow": (g, 0.0, 0.0),
                "off": (0.0, 0.0, 0.0)}[self.gravity]


@dataclass(frozen=True)
class Numerics:
    """Numerical knobs; they change cost and error, not the physics asked for."""

    timestep_safety: float = quantity(0.15, "dimensionless", "fraction",
                                      doc="dt = safety * smallest critical step")
    contact_softening: float = quantity(1.0, "dimensionless", "fraction",
                                        doc="multiplies Fiber.contact_modulus")
    coupling: str = "one-way"  # "two-way": drag exchanged with the flow; "auto": two-way once a cell is this full
    # steps between exchanges (two-way: checks of the drag load; auto: of the solid). 100: the pressure signal
    # agrees with checks every 5 steps as well as every 10 does; every 1000 misses short pulses (time_vs_error)
    coupling_interval: int = 100
    coupling_solid_fraction: float = quantity(0.3, "dimensionless", "fraction",
                                              doc="auto: couple once the solid fraction of a flow cell passes it")
    coupling_tolerance: float = quantity(0.02, "dimensionless", "unit_interval",
                                         doc="re-solve the flow once the fibers' drag load has moved by this "
                                             "fraction of the pressure drop (0: at every exchange)")
    coupling_resolution: float = quantity(0.5, "dimensionless", "positive",
                                          doc="the coupled flow's grid, x the default one-way grid (0.5: cells "
                                              "about a sphere diameter long in the pipe)")
    preset: str = "custom"  # a name in PRESETS: it fixes the knobs it lists ("custom": none)
    bond_strain_limit: float = quantity(0.5, "dimensionless", "fraction",
                                        doc="stability guard: largest bond stretch (r - r0)/r0")
    bond_damping: float = quantity(0.3, "dimensionless", "unit_interval",
                                   doc="bond damping, fraction of critical for each bond mode (0: none)")
    upstream_length: float = quantity(0.03, "length", doc="m of straight pipe simulated upstream of the taper")
    drag_interval: int = 1  # steps between evaluations of the hydrodynamic forces
    bond_shear_softening: float = quantity(1.0, "dimensionless", "fraction",
                                           doc="multiplies the bonds' shear stiffness k_s = 12 E I / L0^3: the "
                                               "bond shear limit of the time step rises by 1 / sqrt of it; a "
                                               "fiber of N spheres bends about (1/s - 1) / N^2 more under a "
                                               "transverse load")
    rotational_inertia: float = quantity(1.0, "dimensionless", "positive",
                                         doc="the spheres' rotational inertia, x 2/5 m a^2 (>= 1; the bond "
                                             "rotation limit of the time step rises by its square root; with the "
                                             "compiled fix, FIBERDESIGN_FORCES=fix)")
    flow_resolution: float = quantity(1.0, "dimensionless", "positive",
                                      doc="the one-way flow's grid, x the default grid's cell counts")
    observe_interval: float = quantity(1e-3, "time", doc="s between observations of the run")

    def __post_init__(self):
        _convert_and_check(self)
        _check_choice(self, "coupling", COUPLING_MODES)
        _check_int(self, "coupling_interval", 1)
        _check_int(self, "drag_interval", 1)
        if not self.rotational_inertia >= 1:
            raise InputError("Numerics.rotational_inertia", ">= 1 (the spheres' own inertia times it)",
                             self.rotational_inertia)
        _check_choice(self, "preset", tuple(PRESETS))
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        for name, value in PRESETS[self.preset].items():
            mine = getattr(self, name)
            if mine == defaults[name]:
                object.__setattr__(self, name, value)
            elif not math.isclose(mine, value, rel_tol=1e-12):
                raise InputError(f"Numerics.{name}", f"{value!r}, as preset {self.preset!r} sets it (or "
                                 "preset = 'custom' to choose it yourself)", mine)

    def with_preset(self, name: str) -> "Numerics":
        """These numerics with the knobs of preset ``name`` (the others, such as coupling, kept)."""
        if name not in PRESETS:
            raise InputError("Numerics.preset", f"one of {', '.join(PRESETS)}", name)
        if name == "custom":
            return dataclasses.replace(self, preset="custom")
        defaults = {f.name: f.default for f in dataclasses.fields(self)}
        knobs = {k: defaults[k] for k in set().union(*PRESETS.values())}
        return dataclasses.replace(self, preset=name, **knobs)


PARTS = {"fiber": Fiber, "fluid": Fluid, "geometry": Geometry, "operation": Operation, "numerics": Numerics}


@dataclass(frozen=True)
class Scene:
    """Everything one simulation needs, with the seed of its random numbers."""

    fiber: Fiber = field(default_factory=Fiber)
    fluid: Fluid = field(default_factory=Fluid)
    geometry: Geometry = field(default_factory=Geometry)
    operation: Operation = field(default_factory=Operation)
    numerics: Numerics = field(default_factory=Numerics)
    seed: int = 12345
    particles: tuple[Particles, ...] = ()  # a blend's particle species, beside the fiber

    def __post_init__(self):
        for name, cls in PARTS.items():
            if not isinstance(getattr(self, name), cls):
                raise InputError(f"Scene.{name}", f"a {cls.__name__}", getattr(self, name))
        _check_int(self, "seed", 0, MAX_SEED)
        self._check_particles()
        fiber, geometry = self.fiber, self.geometry
        if fiber.length >= geometry.length:
            raise InputError("Fiber.length", f"< Geometry.length = {geometry.length:g} m", fiber.length)
        if fiber.diameter >= geometry.restriction_diameter:
            raise InputError("Fiber.diameter", "< Geometry.restriction_diameter = "
                             f"{geometry.restriction_diameter:g} m (spheres must fit the throat)", fiber.diameter)
        if self.numerics.upstream_length < fiber.length:
            raise InputError("Numerics.upstream_length", f">= Fiber.length = {fiber.length:g} m (fibers enter there)",
                             self.numerics.upstream_length)
        zone = self.operation.injection_mode == "flocculation-zone"
        if zone and self.numerics.upstream_length < geometry.pipe_diameter:
            raise InputError("Numerics.upstream_length", f">= Geometry.pipe_diameter = {geometry.pipe_diameter:g} m "
                             "(the flocculation zone, a sphere inscribed in the pipe, lies in the simulated pipe)",
                             self.numerics.upstream_length)
        if self.numerics.upstream_length > geometry.taper_start:
            raise InputError("Numerics.upstream_length", f"<= the straight pipe's {geometry.taper_start:g} m",
                             self.numerics.upstream_length)
        phi = self.fiber_volume_fraction
        phi_max = self.max_fiber_volume_fraction
        if phi >= phi_max:
            raise InputError("Operation.fiber_loading", f"< {phi_max * fiber.density:.4g} kg/m^3, the random "
                             f"packing limit of these fibers (volume fraction {phi_max:.3g}, Philipse 1996)",
                             self.operation.fiber_loading)
        solids = phi + sum(p.share * self.operation.fiber_loading / p.density for p in self.particles)
        if solids >= RANDOM_PACKING_SPHERES:
            raise InputError("Operation.fiber_loading", f"a loading whose fibers and particles together fill less "
                             f"than {RANDOM_PACKING_SPHERES} of the fluid (random close packing); they fill "
                             f"{solids:.3g}", self.operation.fiber_loading)

    def _check_particles(self) -> None:
        """A blend's species: each one a :class:`Particles` that fits the throat, their shares at most 1."""
        particles = self.particles
        if isinstance(particles, list):
            particles = tuple(particles)
            object.__setattr__(self, "particles", particles)
        if not isinstance(particles, tuple) or not all(isinstance(p, Particles) for p in particles):
            raise InputError("Scene.particles", "a list of Particles tables ([[particles]] in TOML)", particles)
        if len(particles) > MAX_SPECIES - 1:
            raise InputError("Scene.particles", f"at most {MAX_SPECIES - 1} particle species", len(particles))
        for k, p in enumerate(particles):
            if p.diameter >= self.geometry.restriction_diameter:
                raise InputError(f"Scene.particles[{k}].diameter", "< Geometry.restriction_diameter = "
                                 f"{self.geometry.restriction_diameter:g} m (spheres must fit the throat)", p.diameter)
        total = sum(p.share for p in particles)
        if total > 1 + 1e-12:
            raise InputError("Scene.particles.share", "at most 1 in all (the share of the loading the particle "
                             "species carry; the fibers carry the rest)", total)
        if particles and self.numerics.coupling != "one-way":
            raise InputError("Numerics.coupling", "'one-way' for a blend (the two-way exchange deposits one "
                             "species' volume)", self.numerics.coupling)
        if particles and self.operation.injection_mode == "flocs":
            raise InputError("Operation.injection_mode", "'dispersed' or 'flocculation-zone' for a blend (pre-formed "
                             "flocs are of fibers only)", self.operation.injection_mode)

    def bodies(self) -> list[tuple[str, Fiber, float]]:
        """(name, body, share of the loading) of every species injected: the fiber ("fiber", the loading the
        particles leave, left out when that is nothing), then each particle species ("particles_1", ...) as a
        one-sphere :class:`Fiber` of its diameter and density with the fiber's contact properties."""
        rest = self.fiber_share
        out = [("fiber", self.fiber, rest)] if rest > 1e-12 else []
        for k, p in enumerate(self.particles, 1):
            body = dataclasses.replace(self.fiber, length=p.diameter, diameter=p.diameter, spheres=1, density=p.density)
            out.append((f"particles_{k}", body, p.share))
        return out

    @property
    def body_injection_rate(self) -> float:
        """Bodies (fibers and a blend's particles) per second entering with the fluid (a scene of one species:
        :attr:`fiber_injection_rate`)."""
        return sum(self.injection_rate(body, share) for _, body, share in self.bodies())

    @property
    def sphere_injection_rate(self) -> float:
        """Spheres per second entering with the fluid, every species together."""
        return sum(self.injection_rate(body, share) * body.spheres for _, body, share in self.bodies())

    def injection_rate(self, body: Fiber, share: float) -> float:
        """Bodies per second of one species entering with the fluid: share x loading x Q / its mass."""
        return share * self.operation.fiber_loading * self.volumetric_flow_rate / body.mass

    @property
    def fiber_share(self) -> float:
        """The share of the loading the fibers carry: 1, less what a blend's particles carry."""
        return 1.0 - sum(p.share for p in self.particles) if self.particles else 1.0

    @property
    def fiber_volume_fraction(self) -> float:
        """phi_f = the fibers' share of the loading / fiber density (dimensionless)."""
        return self.fiber_share * self.operation.fiber_loading / self.fiber.density

    @property
    def max_fiber_volume_fraction(self) -> float:
        """Random close packing of the fibers: min(0.64, 5.4 d/L) (Philipse 1996)."""
        return min(RANDOM_PACKING_SPHERES, RANDOM_PACKING_ROD_CONSTANT / self.fiber.aspect_ratio)

    @property
    def crowding_number(self) -> float:
        """N = 2/3 phi c² (Kerekes; the paper's eq. 8; :func:`fiberdesign.groups.crowding_number`)."""
        return groups.crowding_number(self.fiber_volume_fraction, self.fiber.aspect_ratio)

    @property
    def floc_diameter(self) -> float:
        """Mean floc diameter D_floc = L/2 (1 + N/c), m (Switzer 2002; the paper's eq. 8)."""
        return groups.floc_diameter(self.fiber.length, self.fiber_volume_fraction, self.fiber.aspect_ratio)

    @property
    def domain_start(self) -> float:
        """x where the simulated pipe begins (Numerics.upstream_length before the taper), m."""
        return self.geometry.taper_start - self.numerics.upstream_length

    @property
    def fiber_injection_rate(self) -> float:
        """Fibers per second entering with the fluid: the fibers' share of the loading x Q / fiber mass."""
        return self.injection_rate(self.fiber, self.fiber_share)

    @property
    def volumetric_flow_rate(self) -> float:
        """Q = mass flow rate / fluid density, m³/s."""
        return self.operation.mass_flow_rate / self.fluid.density

    def replace(self, **parts: Any) -> "Scene":
        """A copy with whole parts or ``part__field`` values replaced.

        ``scene.replace(fluid__viscosity="1 cP", seed=3)``
        """
        direct = {k: v for k, v in parts.items() if "__" not in k}
        nested: dict[str, dict[str, Any]] = {}
        for key, value in parts.items():
            if "__" in key:
                part, name = key.split("__", 1)
                nested.setdefault(part, {})[name] = value
        if "particles" in nested:  # a blend's one species: scene.replace(particles__share=0.25)
            direct["particles"] = self._replaced_species(nested.pop("particles"))
        for part, values in sorted(nested.items(), key=lambda item: item[0] != "fluid"):  # the fluid first
            if part not in PARTS:
                raise InputError("Scene", f"a part among {', '.join(PARTS)} (or particles)", part)
            base = direct.get(part, getattr(self, part))
            if part == "operation":
                values = with_mass_rate(values, direct.get("fluid", self.fluid))
            direct[part] = dataclasses.replace(base, **_checked_keys(PARTS[part], values))
        return dataclasses.replace(self, **direct)

    def _replaced_species(self, values: dict[str, Any]) -> tuple:
        """The scene's one particle species with ``values`` replaced (a design variable of a blend's plan); a
        share of nothing for a scene without particles is that scene."""
        if not self.particles and set(values) == {"share"} and values["share"] == 0:
            return ()
        if len(self.particles) != 1:
            raise InputError("Scene.particles", "one particle species (a [[particles]] table) to replace a field "
                             "of", len(self.particles))
        return (dataclasses.replace(self.particles[0], **_checked_keys(Particles, values)),)

    # ------------------------------------------------------------------ TOML
    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict of SI floats, ints and strings (``particles`` only for a blend: a scene without
        them keeps the dict, and so the key, it had before blends existed)."""
        out: dict[str, Any] = {"seed": self.seed}
        for name in PARTS:
            out[name] = dataclasses.asdict(getattr(self, name))
        if self.particles:
            out["particles"] = [dataclasses.asdict(p) for p in self.particles]
        return out

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Scene":
        """Build from a nested dict; values may carry units (``"60 cP"``)."""
        data = _checked_keys(cls, dict(data))
        kwargs: dict[str, Any] = {}
        for name, value in sorted(data.items(), key=lambda item: item[0] != "fluid"):  # the fluid first
            if name in PARTS:
                if not isinstance(value, dict):
                    raise InputError(f"Scene.{name}", "a table of fields", value)
                if name == "operation":  # a volume rate takes the fluid's density
                    value = with_mass_rate(_checked_keys(PARTS[name], value), kwargs.get("fluid", Fluid()))
                kwargs[name] = PARTS[name](**_checked_keys(PARTS[name], value))
            elif name == "particles":
                if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                    raise InputError("Scene.particles", "a list of tables ([[particles]] in TOML)", value)
                kwargs[name] = tuple(Particles(**_checked_keys(Particles, v)) for v in value)
            else:
                kwargs[name] = value
        return cls(**kwargs)

    def to_toml(self, path: str | Path) -> Path:
        """Write the scene to a TOML file in SI units; return its path."""
        import tomli_w

        path = Path(path)
        header = ("# fiberdesign scene, SI units: m, kg/m^3, Pa, Pa s, kg/s, s, J/m^2.\n"
                  "# Any value may instead be written with a unit, e.g. viscosity = \"60 cP\".\n")
        path.write_text(header + tomli_w.dumps(self.to_dict()))
        return path

    @classmethod
    def from_toml(cls, path: str | Path, preset: str | None = None) -> "Scene":
        """Read a scene from a TOML file (unknown keys are refused).

        ``preset``: a numerics preset given beside the file (``--preset``), read as if the file's
        ``[numerics]`` said ``preset = NAME``: a knob written at its default takes the preset's value; any
        other value of a knob the preset fixes, or another preset named in the file, is an error naming
        both (never a silent substitution).
        """
        data = read_toml(path, "scene file")
        if preset is not None:
            data = _with_preset_option(data, preset, path)
        return cls.from_dict(data)


def read_recorded_scene(path: str | Path) -> "Scene":
    """The scene a run recorded (its folder's scene.toml), read as the values it was run with: its numerics as
    ``custom``, so that a preset re-chosen since (issue 23 moved ``accurate`` and ``fast``) neither refuses the
    record nor silently reads a knob written at its default as the preset's new value."""
    data = read_toml(path, "scene file")
    if isinstance(data.get("numerics"), dict):
        data["numerics"] = {**data["numerics"], "preset": "custom"}
    return Scene.from_dict(data)


def _with_preset_option(data: dict[str, Any], preset: str, path) -> dict[str, Any]:
    """The scene tables with ``[numerics] preset = preset``; an InputError when the file says otherwise."""
    if preset not in PRESETS:
        raise InputError("--preset", f"one of {', '.join(PRESETS)}", preset)
    numerics = data.get("numerics", {})
    if not isinstance(numerics, dict):
        return data  # Scene.from_dict names the bad table
    written = numerics.get("preset", "custom")
    if written not in ("custom", preset):
        raise InputError("--preset", f"the preset the scene file {path} names (preset = {written!r} in its "
                         "[numerics]) or left out", preset)
    fields = {f.name: f for f in dataclasses.fields(Numerics)}
    for name, value in PRESETS[preset].items():
        if name not in numerics:
            continue
        f, mine = fields[name], numerics[name]
        if "kind" in f.metadata:
            mine = to_si(mine, f.metadata["kind"], f"Numerics.{name}")
        if mine != f.default and not (isinstance(mine, (int, float)) and math.isclose(mine, value, rel_tol=1e-12)):
            raise InputError("--preset", f"a preset that agrees with the scene file {path}: it writes "
                             f"Numerics.{name} = {numerics[name]!r}, preset {preset!r} sets {value!r} (remove "
                             "one of them)", preset)
    return {**data, "numerics": {**numerics, "preset": preset}}


MAX_TOML_BYTES = 1 << 20  # a scene or plan is a few hundred bytes; a larger file is not one


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The tables of a TOML file; an InputError naming ``what`` when it is missing, a folder, larger than
    :data:`MAX_TOML_BYTES`, not UTF-8, nested deeper than the parser can follow, or not TOML."""
    path = Path(path)
    try:
        if path.is_dir():
            raise InputError(what, "a file, not a folder", str(path))
        with open(path, "rb") as handle:
            data = handle.read(MAX_TOML_BYTES + 1)
    except FileNotFoundError:
        raise InputError(what, "an existing file", str(path)) from None
    except OSError as err:
        raise InputError(what, "a readable file", str(path), hint=err.strerror or type(err).__name__) from None
    if len(data) > MAX_TOML_BYTES:
        raise InputError(what, f"a TOML file of at most {MAX_TOML_BYTES} bytes", str(path))
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as err:
        raise InputError(what, "a UTF-8 text file", str(path), hint=f"byte {err.start} is not UTF-8") from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise InputError(f"{what} {path}", "valid TOML", str(err)) from None
    except RecursionError:
        raise InputError(f"{what} {path}", "TOML nested no deeper than a scene's tables", "deeper nesting") from None


def _checked_keys(cls, values: dict[str, Any]) -> dict[str, Any]:
    """Refuse keys that are not fields of ``cls``, suggesting the nearest one."""
    names = [f.name for f in dataclasses.fields(cls)]
    for key in values:
        if key not in names:
            near = difflib.get_close_matches(key, names, n=1)
            hint = f"did you mean {near[0]!r}?" if near else f"valid keys: {', '.join(names)}"
            raise InputError(f"{cls.__name__}.{key}", f"a known field ({hint})", values[key])
    return values
