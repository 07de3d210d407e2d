"""The paper's flocculation zone: an artificial attraction near the inlet that gathers fibers into flocs.

The paper (Sec. 3.3.2, Fig. 12) injects fibers dispersed and lets them "undergo
artificial attractive forces in the sphere placed near the inlet to form fiber
flocs before reaching the restriction". Here the zone is the sphere inscribed
in the pipe at the start of the simulated pipe (centre on the axis one pipe
radius downstream of the entrance, radius R = D_pipe/2), where fibers enter.
Every sphere i inside it is pulled toward the centre of the spheres inside it,
x̄, with the Stokes drag of a flow converging on x̄ at the rate 1/t_f::

    F_i = 3 π μ d (x̄ − x_i) / t_f          (t_f = Operation.flocculation_time)

so that, drag-dominated, the distances to x̄ shrink as exp(−t/t_f). The pulls
sum to zero (equal spheres): the zone moves no momentum, it only gathers what
passes it. The fibers inside at one time, and hence the floc, grow with the
loading: n ≈ loading × (π D_pipe³/6) / m_fiber, independent of the rate. Once
out of the zone a floc holds by friction, entanglement and, with
``Fiber.cohesion``, adhesion.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .engine import apply_provider
from .hydrodynamics import _one_way


class FlocculationZone:
    """Wraps a force provider (x, v, omega, radius) -> (force, torque) and adds the zone's pull."""

    def __init__(self, provider, centre, zone_radius: float, viscosity: float, time: float):
        self.provider = provider
        self.centre = np.asarray(centre, dtype=float)
        self.zone_radius, self.viscosity, self.time = float(zone_radius), float(viscosity), float(time)
        self.inside_last = 0  # spheres in the zone at the last call
        c = self.centre  # the pull's arguments: centre, R², 3 pi mu / t_f (fixed for the zone's life)
        self._pull_arguments = (c[0], c[1], c[2], self.zone_radius**2, 3 * math.pi * self.viscosity / self.time)

    @classmethod
    def for_scene(cls, scene, provider) -> "FlocculationZone":
        """The zone of ``scene``: the sphere inscribed in the pipe at the start of the simulated pipe."""
        radius = scene.geometry.pipe_diameter / 2
        return cls(provider, (scene.domain_start + radius, 0.0, 0.0), radius, scene.fluid.viscosity,
                   scene.operation.flocculation_time)

    def __getattr__(self, name):  # the wrapped provider's diagnostics (largest_coefficient, ...)
        return getattr(self.provider, name)

    def apply(self, x, v, omega, radius, fext, torque, torque_scale: float) -> None:
        """In place, as :meth:`HydrodynamicForces.apply`: the wrapped provider's forces, then the pull (in one
        compiled call when the provider has one)."""
        compiled = getattr(self.provider, "compiled_arguments", None)
        args = None if compiled is None else compiled(x, v, omega, radius, fext, torque, torque_scale)
        if args is None:
            apply_provider(self.provider, x, v, omega, radius, fext, torque, torque_scale)
            self._add_pull(x, radius, fext)
            return
        self.provider.largest_coefficient, self.inside_last = _one_way_and_pull(*args, *self._pull_arguments)

    def __call__(self, x, v, omega, radius):
        force, torque = self.provider(x, v, omega, radius)
        self._add_pull(x, radius, force)
        return force, torque

    def _add_pull(self, x, radius, force) -> None:
        self.inside_last = _pull(np.ascontiguousarray(x), np.ascontiguousarray(radius), *self._pull_arguments, force)


@njit(cache=True, error_model="numpy")
def _one_way_and_pull(x, v, omega, radius, outlet_x, outlet_radius, nodes, z_lut, xi_lut, wall, dwall, z_first,
                      z_last, mu, rho_f, rho_p, displaced, g, points, u, grad_p, vorticity, eps, spin, fext,
                      torque_out, torque_scale, cx, cy, cz, zone_radius2, gain_per_diameter):
    """hydrodynamics._one_way, then :func:`_pull` into the same ``fext``: the zone's hook in one call.
    Returns (the largest drag coefficient, the spheres inside the zone)."""
    largest = _one_way(x, v, omega, radius, outlet_x, outlet_radius, nodes, z_lut, xi_lut, wall, dwall, z_first,
                       z_last, mu, rho_f, rho_p, displaced, g, points, u, grad_p, vorticity, eps, spin, fext,
                       torque_out, torque_scale)
    return largest, _pull(x, radius, cx, cy, cz, zone_radius2, gain_per_diameter, fext)


@njit(cache=True)
def _pull(x, radius, cx, cy, cz, zone_radius2, gain_per_diameter, force):
    """Add F_i = 3 pi mu d_i (x̄ - x_i) / t_f to ``force`` for the spheres inside the zone; return their count.

    x̄ is the mean of the spheres inside (a pull on fewer than two spheres is none).
    """
    n, sx, sy, sz = 0, 0.0, 0.0, 0.0
    for i in range(x.shape[0]):
        dx, dy, dz = x[i, 0] - cx, x[i, 1] - cy, x[i, 2] - cz
        if dx * dx + dy * dy + dz * dz < zone_radius2:
            n += 1
            sx += x[i, 0]
            sy += x[i, 1]
            sz += x[i, 2]
    if n < 2:
        return n
    mx, my, mz = sx / n, sy / n, sz / n
    for i in range(x.shape[0]):
        dx, dy, dz = x[i, 0] - cx, x[i, 1] - cy, x[i, 2] - cz
        if dx * dx + dy * dy + dz * dz < zone_radius2:
            gain = gain_per_diameter * 2 * radius[i]  # 3 pi mu d / t_f, N/m
            force[i, 0] += gain * (mx - x[i, 0])
            force[i, 1] += gain * (my - x[i, 1])
            force[i, 2] += gain * (mz - x[i, 2])
    return n
