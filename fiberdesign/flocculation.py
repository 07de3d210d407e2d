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

from .forces import ZonePull, add_zone_pull, one_way_step_with_pull, plain


class FlocculationZone:
    """Wraps a force provider (an object with ``apply``, :class:`fiberdesign.forces.FluidForces` or the
    two-way exchange) and adds the zone's pull (:class:`fiberdesign.forces.ZonePull`)."""

    def __init__(self, provider, centre, zone_radius: float, viscosity: float, time: float):
        self.provider = provider
        self.centre = np.asarray(centre, dtype=float)
        self.zone_radius, self.viscosity, self.time = float(zone_radius), float(viscosity), float(time)
        self.inside_last = 0  # spheres in the zone at the last call
        c = self.centre
        self.pull = ZonePull(c[0], c[1], c[2], self.zone_radius**2, 3 * math.pi * self.viscosity / self.time)
        self.plain_pull = plain(self.pull)  # for the compiled call

    @classmethod
    def for_scene(cls, scene, provider) -> "FlocculationZone":
        """The zone of ``scene``: the sphere inscribed in the pipe at the start of the simulated pipe."""
        radius = scene.geometry.pipe_diameter / 2
        return cls(provider, (scene.domain_start + radius, 0.0, 0.0), radius, scene.fluid.viscosity,
                   scene.operation.flocculation_time)

    def __getattr__(self, name):  # the wrapped provider's diagnostics (largest_coefficient, ...)
        return getattr(self.provider, name)

    def apply(self, x, v, omega, radius, fext, torque, torque_scale: float) -> None:
        """In place, as :meth:`fiberdesign.forces.FluidForces.apply`: the wrapped provider's forces, then the
        pull (in one compiled call when the provider makes one)."""
        jet = getattr(self.provider, "compiled_jet", None)
        if jet is None:
            self.provider.apply(x, v, omega, radius, fext, torque, torque_scale)
            self.inside_last = add_zone_pull(self.pull, np.ascontiguousarray(x), np.ascontiguousarray(radius), fext)
            return
        self.provider.largest_coefficient, self.inside_last = one_way_step_with_pull(
            (x, v, omega, radius), jet, self.provider.plain_terms, self.provider.work(len(x)),
            (fext, torque, float(torque_scale)), self.plain_pull)
