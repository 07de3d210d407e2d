"""Hydrodynamic forces and torques on the spheres of the fibers (one-way coupling).

For a sphere of diameter d = 2a, volume V, velocity v and spin omega in a
fluid of viscosity mu and density rho_f whose local velocity is u, pressure
gradient grad p and vorticity Omega:

    drag       F_d = 3 pi mu d (u - v) f(Re_p),  Re_p = rho_f |u - v| d / mu,
               f the Schiller-Naumann factor of :mod:`fiberdesign.drag`;
    pressure   F_p = -V grad p   (the undisturbed flow's pressure gradient);
    weight     F_g = (rho_p - rho_f) V g   (gravity and buoyancy);
    torque     T = 8 pi mu a³ (Omega / 2 - omega)   (rotational Stokes drag).

Each sphere is drag-free of its neighbours (no hydrodynamic interactions):
for a rigid chain of N touching beads this gives Jeffery orbits with the
equivalent aspect ratio r_e = sqrt((N² + 1) / 2) (tests/validation).

Any object with ``evaluate(points) -> (u, grad_p, vorticity)``, each (N, 3),
is a flow: a :class:`fiberdesign.flowfield.FlowField`, or the analytic flows here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numba import njit

from fiberdesign.flowfield.sampling import sample

from .drag import di_felice_exponent, drag_factor
from .errors import InputError

# the drag law of fiberdesign.drag, compiled for the force kernel (one definition for numpy and numba)
_drag_factor = njit(cache=True)(drag_factor)
_di_felice_exponent = njit(cache=True)(di_felice_exponent)


class Flow(Protocol):
    def evaluate(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


# ------------------------------------------------------------ analytic flows
class Quiescent:
    """Fluid at rest: u = 0, grad p = 0 (hydrostatics is in the weight), Omega = 0."""

    def evaluate(self, points):
        zero = np.zeros((len(points), 3))
        return zero, zero.copy(), zero.copy()


@dataclass(frozen=True)
class SimpleShear:
    """u = (shear_rate y, 0, 0); Omega = (0, 0, -shear_rate); grad p = 0."""

    shear_rate: float  # 1/s

    def evaluate(self, points):
        points = np.asarray(points, dtype=float)
        u = np.zeros_like(points)
        u[:, 0] = self.shear_rate * points[:, 1]
        vorticity = np.zeros_like(points)
        vorticity[:, 2] = -self.shear_rate
        return u, np.zeros_like(points), vorticity


@dataclass(frozen=True)
class Poiseuille:
    """Developed laminar flow along x in a pipe of radius R: u_x = 2U(1 - r²/R²),
    dp/dx = -8 mu U / R², Omega = (4U / R²)(0, -z, y); zero outside the pipe."""

    radius: float  # m
    mean_speed: float  # m/s
    viscosity: float  # Pa s

    def evaluate(self, points):
        points = np.asarray(points, dtype=float)
        y, z = points[:, 1], points[:, 2]
        R, U = self.radius, self.mean_speed
        inside = (y * y + z * z) <= R * R
        u, grad_p, vorticity = np.zeros_like(points), np.zeros_like(points), np.zeros_like(points)
        u[:, 0] = np.where(inside, 2 * U * (1 - (y * y + z * z) / R**2), 0.0)
        grad_p[:, 0] = np.where(inside, -8 * self.viscosity * U / R**2, 0.0)
        vorticity[:, 1] = np.where(inside, -4 * U * z / R**2, 0.0)
        vorticity[:, 2] = np.where(inside, 4 * U * y / R**2, 0.0)
        return u, grad_p, vorticity


class OutletJet:
    """A flow continued past the outlet as a straight jet: a point beyond the outlet sees the flow
    of the outlet section at its radius, clamped to the outlet's radius.

    Fibers leaving the throat keep moving with the jet until they are removed,
    instead of stopping where the solved field ends (a sphere of a fiber that
    spreads beyond the throat's radius there would otherwise meet still fluid
    while its neighbours move at the jet's speed, and tear the fiber).
    """

    def __init__(self, flow, outlet_x: float, outlet_radius: float):
        self.flow, self.outlet_x, self.radius = flow, outlet_x * (1 - 1e-9), outlet_radius * (1 - 1e-6)

    def evaluate(self, points):
        points = np.asarray(points, dtype=float)
        beyond = points[:, 0] > self.outlet_x
        if beyond.any():
            points = points.copy()
            p = points[beyond]
            p[:, 0] = self.outlet_x
            r = np.hypot(p[:, 1], p[:, 2])
            scale = np.where(r > self.radius, self.radius / np.maximum(r, 1e-300), 1.0)
            p[:, 1:] *= scale[:, None]
            points[beyond] = p
        return self.flow.evaluate(points)

    def sampling_tables(self):
        """(outlet x, outlet radius, the field's sampling tables) when the flow is a tabulated field, else None."""
        tables = getattr(self.flow, "sampling_tables", None)
        return None if tables is None else (self.outlet_x, self.radius, tables())


# ----------------------------------------------------------------- forces
@njit(cache=True, error_model="numpy")
def _one_way(x, v, omega, radius, outlet_x, outlet_radius, nodes, z_lut, xi_lut, wall, dwall, z_first, z_last,
             mu, rho_f, rho_p, displaced, g, points, u, grad_p, vorticity, eps, torque, fext, torque_out,
             torque_scale):
    """The one-way hook in one compiled call: points past the outlet moved onto it (:class:`OutletJet`),
    the field sampled (``fiberdesign.flowfield.sampling.sample``), the forces (:func:`_forces`) written into ``fext``
    and the torques times ``torque_scale`` added to ``torque_out``. Returns the largest drag coefficient."""
    for n in range(x.shape[0]):
        px, py, pz = x[n, 0], x[n, 1], x[n, 2]
        if px > outlet_x:
            px = outlet_x
            r = np.sqrt(py * py + pz * pz)
            if r > outlet_radius:
                py *= outlet_radius / r
                pz *= outlet_radius / r
        points[n, 0], points[n, 1], points[n, 2] = px, py, pz
    sample(points, nodes, z_lut, xi_lut, wall, dwall, z_first, z_last, u, grad_p, vorticity)
    largest = _forces(u, grad_p, vorticity, eps, v, omega, radius, mu, rho_f, rho_p, displaced, g, fext, torque)
    for n in range(x.shape[0]):
        for k in range(3):
            torque_out[n, k] += torque_scale * torque[n, k]
    return largest


@njit(cache=True, error_model="numpy")
def _forces(u, grad_p, vorticity, eps, v, omega, radius, mu, rho_f, rho_p, displaced, g, force, torque):
    """Fill force and torque (N, 3); return the largest drag coefficient b (N s/m).

    ``displaced`` is the fluid volume each sphere stands for (m³), or 0 for its own volume. ``eps`` (N,)
    is the fluid fraction at each sphere: below 1 the drag is Di Felice's (``fiberdesign.coupling``),
    b = 3 pi mu d f(Re_s) eps^(1 - chi), Re_s = eps Re; at 1 it is the single sphere's.
    """
    pi = np.pi
    largest = 0.0
    for n in range(u.shape[0]):
        a = radius[n]
        d = 2.0 * a
        volume = displaced if displaced > 0.0 else 4.0 / 3.0 * pi * a * a * a
        wx, wy, wz = u[n, 0] - v[n, 0], u[n, 1] - v[n, 1], u[n, 2] - v[n, 2]
        slip = np.sqrt(wx * wx + wy * wy + wz * wz)
        e = eps[n]
        re = rho_f * e * slip * d / mu
        c = 3.0 * pi * mu * d * _drag_factor(re)
        if e < 1.0:
            c *= e ** (1.0 - _di_felice_exponent(re))
        if c > largest:
            largest = c
        b = (rho_p - rho_f) * volume
        force[n, 0] = c * wx - volume * grad_p[n, 0] + b * g[0]
        force[n, 1] = c * wy - volume * grad_p[n, 1] + b * g[1]
        force[n, 2] = c * wz - volume * grad_p[n, 2] + b * g[2]
        k = 8.0 * pi * mu * a * a * a
        for i in range(3):
            torque[n, i] = k * (0.5 * vorticity[n, i] - omega[n, i])
    return largest


class HydrodynamicForces:
    """A force provider for :meth:`fiberdesign.engine.Engine.set_force_provider`.

    Parameters
    ----------
    flow : Flow
        The fluid's velocity, pressure gradient and vorticity at points.
    viscosity, fluid_density : float
        Pa s, kg/m³.
    particle_density : float
        kg/m³ (the fiber's).
    gravity : (3,) array
        m/s² (default none; a horizontal pipe along x is ``(0, 0, -9.81)``).
    displaced_volume : float, optional
        Fluid volume each sphere stands for, m³, in the pressure-gradient
        force and the weight (default: the sphere's own; for a fiber whose
        spheres overlap, the fiber's volume over its sphere count).
    fluid_fraction : object with ``at(points) -> (N,)``, optional
        The fluid fraction eps at the spheres (two-way coupling): the drag is
        then hindered (Di Felice). Default: 1 everywhere.
    """

    def __init__(self, flow: Flow, viscosity: float, fluid_density: float, particle_density: float,
                 gravity=(0.0, 0.0, 0.0), displaced_volume: float | None = None, fluid_fraction=None):
        for name, value in (("viscosity", viscosity), ("fluid_density", fluid_density),
                            ("particle_density", particle_density)):
            if not (np.isfinite(value) and value > 0):
                raise InputError(f"HydrodynamicForces.{name}", "a finite number > 0", value)
        g = np.asarray(gravity, dtype=float)
        if g.shape != (3,) or not np.all(np.isfinite(g)):
            raise InputError("HydrodynamicForces.gravity", "three finite numbers (m/s²)", gravity)
        if not callable(getattr(flow, "evaluate", None)):
            raise InputError("HydrodynamicForces.flow", "an object with evaluate(points) -> (u, grad p, vorticity)",
                             type(flow).__name__)
        self.flow, self.viscosity, self.fluid_density = flow, float(viscosity), float(fluid_density)
        self.particle_density, self.gravity = float(particle_density), g
        if displaced_volume is not None and not (np.isfinite(displaced_volume) and displaced_volume > 0):
            raise InputError("HydrodynamicForces.displaced_volume", "a finite number > 0 (m³)", displaced_volume)
        self.displaced_volume = float(displaced_volume or 0.0)
        self.fluid_fraction = fluid_fraction
        self.largest_coefficient = 0.0  # the largest drag coefficient b = |F_d| / |u - v| of the last call, N s/m
        self._buffers = None  # work arrays of apply()
        self._work = None  # (n, the first n rows of each work array)
        self._static = None  # (the flow they were read from, _one_way's arguments that do not change, or None)

    @classmethod
    def for_scene(cls, scene, flow: Flow, gravity=(0.0, 0.0, 0.0), fluid_fraction=None) -> "HydrodynamicForces":
        fiber = scene.fiber
        return cls(flow, scene.fluid.viscosity, scene.fluid.density, fiber.density, gravity,
                   displaced_volume=fiber.volume / fiber.spheres, fluid_fraction=fluid_fraction)

    def apply(self, x, v, omega, radius, fext, torque, torque_scale: float) -> None:
        """Write the forces into ``fext`` and add the torques times ``torque_scale`` into ``torque``, in place
        (the engine's hook). One compiled call when the flow is an :class:`OutletJet` over a tabulated field
        and the fluid fraction is 1: equal to :meth:`__call__`, without its Python steps."""
        args = self.compiled_arguments(x, v, omega, radius, fext, torque, torque_scale)
        if args is None:
            force, spin = self(x, v, omega, radius)  # the Python path: __call__ always returns a torque
            fext[:] = force
            torque += spin * torque_scale
            return
        self.largest_coefficient = _one_way(*args)

    def compiled_arguments(self, x, v, omega, radius, fext, torque, torque_scale: float) -> tuple | None:
        """The arguments of the compiled hook :func:`_one_way` for these arrays, or None where the Python
        path applies (a flow without sampling tables, or a fluid fraction). What does not change from call
        to call (tables, fluid, work arrays of the same length) is made once."""
        if self._static is None or self._static[0] is not self.flow:
            jet = self.flow.sampling_tables() if isinstance(self.flow, OutletJet) else None
            fixed = None if jet is None or self.fluid_fraction is not None else (
                jet[0], jet[1], *jet[2], self.viscosity, self.fluid_density, self.particle_density,
                self.displaced_volume, self.gravity)
            self._static = (self.flow, fixed)
        fixed = self._static[1]
        if fixed is None:
            return None
        n = len(x)
        if self._work is None or self._work[0] != n:
            if self._buffers is None or self._buffers[0].shape[0] < n:
                size = max(n, 64) * 2
                self._buffers = [np.empty((size, 3)) for _ in range(5)] + [np.ones(size)]
            self._work = (n, tuple(b[:n] for b in self._buffers))
        points, u, grad_p, vorticity, spin, eps = self._work[1]
        return (x, v, omega, radius, *fixed, points, u, grad_p, vorticity, eps, spin, fext, torque,
                float(torque_scale))

    def __call__(self, x, v, omega, radius):
        x = np.ascontiguousarray(x)
        u, grad_p, vorticity = self.flow.evaluate(x)
        n = len(radius)
        force, torque = np.empty((n, 3)), np.empty((n, 3))
        eps = np.ones(n) if self.fluid_fraction is None else self.fluid_fraction.at(x)
        self.largest_coefficient = _forces(u, grad_p, vorticity, eps, np.ascontiguousarray(v),
                                        np.ascontiguousarray(omega), np.ascontiguousarray(radius),
                                        self.viscosity, self.fluid_density, self.particle_density,
                                        self.displaced_volume, self.gravity, force, torque)
        return force, torque
