"""Automatic time step: the smallest critical step of the physics, times a safety factor.

Each limit is the largest stable step of one mechanism for velocity Verlet,
``2 / omega_max``, or a travel limit:

* Rayleigh: dt_R = pi R sqrt(rho / G) / (0.1631 nu + 0.8766), G = E_c / (2 (1 + nu)),
  with E_c the (softened) contact modulus and rho the sphere's effective density;
* bond axial: omega² = 4 k_r / m (highest mode of a chain);
* bond shear: omega² = 4 k_s / m;
* bond bending and twist: omega² = (4 k_b + k_s L0²) / I_s and 4 k_t / I_s,
  I_s = (2/5) m a²;
* hydrodynamic relaxation: explicit drag is stable for dt < 2 tau, with tau
  the shorter of the translational m / (3 pi mu d) and the rotational
  I_s / (8 pi mu a³) = m / (10 pi mu d) (0.3 of the translational);
* with ``Numerics.rotational_inertia`` = s > 1, I_s is s (2/5) m a²: the bending and twist limits and the
  rotational relaxation rise by sqrt(s) and s (the compiled fix divides every torque by s, which is the
  same for velocity Verlet);
* with ``Numerics.bond_shear_softening`` = s_k < 1, k_s is s_k 12 E I / L0³: the shear limit rises by
  1 / sqrt(s_k) (and the bending limit a little, through k_s L0²);
* travel: v_max dt <= d/2 (with the default safety 0.15, a sphere moves at most
  7.5 % of its diameter a step).

dt = safety * min(limits). Every limit is reported in the run metadata.

The fluid forces are evaluated every ``Numerics.drag_interval`` = N steps and
held in between (``fix external pf/callback N 1``). A velocity-dependent force
held for T = N dt lags the motion: on the fastest mode of the step's limit
(omega_max = 2 / dt_crit) its phase :func:`held_force_phase` = omega_max T =
2 N dt / dt_crit. Past about :data:`HELD_FORCE_RESONANCE` the held drag no
longer damps that mode but pumps it (``benchmarks/held_drag.py``: a damped
oscillator with a sample-and-hold drag, and a campaign scene that tears a
fiber at 3.0 and runs at 1.8): the bond damping absorbs that where the drag
is weak, and a fiber held in the fast jet of the throat, whose drag is tens of
times the Stokes drag, can tear. ``balanced`` (0.3, N = 5) runs at 3.0,
``fast`` (0.6, 1) at 1.2, ``accurate`` (0.15, 2) at 0.6; 0.6 with N = 2 (2.4)
and N = 5 (6) each tore a fiber in one of the 20 boundary scenes of
``benchmarks/cheapest_setting.py`` (``benchmarks/results/fix_throughput``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from .fibers import species_templates
from .groups import mean_speed
from .mechanics import BondStiffness
from .scene import Fiber, Scene

TRAVEL_FRACTION = 0.5
# rad: the held force's phase on the fastest mode past which a sample-and-hold drag pumps it instead of
# damping it (the oscillator of benchmarks/held_drag.py: its energy grows from 2.6 rad)
HELD_FORCE_RESONANCE = 2.6


def held_force_phase(timestep: float, critical: float, every: int) -> float:
    """omega_max N dt = 2 N dt / dt_crit, rad: how far a force held for ``every`` steps of ``timestep`` (s)
    lags the fastest mode of the critical step ``critical`` (s, omega_max = 2 / dt_crit)."""
    return 2.0 * every * timestep / critical


@dataclass(frozen=True)
class TimestepLimits:
    """Critical steps, s (``inf`` where a mechanism is absent)."""

    rayleigh: float
    bond_axial: float
    bond_shear: float
    bond_rotation: float
    hydrodynamic: float
    travel: float

    @property
    def critical(self) -> float:
        """The smallest limit, s."""
        return min(asdict(self).values())

    @property
    def controlling(self) -> str:
        """Name of the smallest limit."""
        values = asdict(self)
        return min(values, key=values.get)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


def rayleigh_step(radius: float, density: float, modulus: float, poisson: float) -> float:
    """Rayleigh critical step, s: pi R sqrt(rho/G) / (0.1631 nu + 0.8766)."""
    shear = modulus / (2 * (1 + poisson))
    return math.pi * radius * math.sqrt(density / shear) / (0.1631 * poisson + 0.8766)


def timestep_limits(fiber: Fiber, viscosity: float | None, max_speed: float,
                    contact_softening: float = 1.0, contacts: bool = True,
                    inertia_scale: float = 1.0, shear_softening: float = 1.0) -> TimestepLimits:
    """All critical steps of a scene's fibers, s.

    Parameters
    ----------
    fiber : Fiber
    viscosity : float or None
        Pa s; None for a run in vacuum (no drag limit).
    max_speed : float
        Fastest speed expected, m/s (for the travel limit); 0 disables it.
    contact_softening : float
        Multiplier of the contact modulus.
    contacts : bool
        False when no sphere can touch another or a wall (no Rayleigh limit).
    inertia_scale : float
        The spheres' rotational inertia, times (2/5) m a² (``Numerics.rotational_inertia``).
    shear_softening : float
        Multiplier of the bonds' shear stiffness (``Numerics.bond_shear_softening``).
    """
    inf = math.inf
    a = fiber.diameter / 2
    m = fiber.sphere_mass
    sphere_volume = 4 / 3 * math.pi * a**3
    rayleigh = (rayleigh_step(a, m / sphere_volume, fiber.contact_modulus * contact_softening,
                              fiber.poisson_ratio) if contacts else inf)
    if fiber.spheres > 1:
        k = BondStiffness.for_fiber(fiber, shear_softening=shear_softening)
        inertia = 0.4 * m * a * a * inertia_scale
        axial = 2 / math.sqrt(4 * k.axial / m)
        shear = 2 / math.sqrt(4 * k.shear / m)
        rotation = 2 / math.sqrt(max(4 * k.bending + k.shear * k.rest_length**2, 4 * k.twist) / inertia)
    else:
        axial = shear = rotation = inf
    # rotational relaxation, I_s / (8 pi mu a^3); translational m / (3 pi mu d) once the inertia is scaled past it
    hydro = (min(2 * m * inertia_scale / (10 * math.pi * viscosity * fiber.diameter),
                 2 * m / (3 * math.pi * viscosity * fiber.diameter)) if viscosity else inf)
    travel = TRAVEL_FRACTION * fiber.diameter / max_speed if max_speed > 0 else inf
    return TimestepLimits(rayleigh, axial, shear, rotation, hydro, travel)


def automatic_timestep(limits: TimestepLimits, safety: float) -> float:
    """dt = safety * min(limits), s."""
    if not math.isfinite(limits.critical):
        raise ValueError("no finite time-step limit: nothing constrains the step")
    return safety * limits.critical


def peak_flow_speed(scene: Scene) -> float:
    """Twice the mean speed in the throat (the laminar centreline), m/s."""
    return 2 * mean_speed(scene.operation.mass_flow_rate, scene.fluid.density, scene.geometry.restriction_diameter)


def limits_for_scene(scene: Scene, *, viscosity: float | None | str = "scene",
                     max_speed: float | None = None) -> TimestepLimits:
    """The time-step limits of a scene's fibers in its fluid and flow (of a blend: each limit the smallest
    over its species).

    ``viscosity`` is the scene's unless given (None: vacuum); ``max_speed``
    defaults to :func:`peak_flow_speed`.
    """
    mu = scene.fluid.viscosity if viscosity == "scene" else viscosity
    speed = peak_flow_speed(scene) if max_speed is None else max_speed
    bodies = [body for _, body in species_templates(scene).values()]
    each = [timestep_limits(body, mu, speed, scene.numerics.contact_softening, contacts=True,
                            inertia_scale=scene.numerics.rotational_inertia,
                            shear_softening=scene.numerics.bond_shear_softening) for body in bodies]
    if len(each) == 1:
        return each[0]
    return TimestepLimits(**{name: min(getattr(limits, name) for limits in each) for name in each[0].as_dict()})
