"""Two-way coupled forces: the fibers' drag goes back into the flow, which is re-solved as they plug.

:class:`TwoWayForces` is a force provider for ``fix hook`` (a ``fix external``
callback, :meth:`fiberdesign.engine.Engine.set_force_provider`). At every call
it gives each sphere (diameter d, standing for the volume V = fiber volume /
spheres)

    F = b (u - v) - V grad p + (rho_p - rho_f) V g,   T = 8 pi mu a³ (Omega / 2 - omega),

b the Di Felice coefficient at the local fluid fraction (:mod:`fiberdesign.coupling`),
u and eps gathered from the flow grid with the deposition kernel, grad p and
Omega from the field. Every ``exchange_every`` calls it deposits the spheres'
volume and drag on the grid, re-solves the volume-averaged flow warm-started
from the previous field (drag implicit), and records the exchange: time,
inlet-outlet pressure drop, the drag on the spheres and what the fluid
received (equal and opposite to round-off). In ``auto`` mode the exchanges
are only counted until the solid fraction of some cell passes
``solid_threshold``; until then the flow stays the one-way field.

Spheres outside the flow grid (past the outlet, where the jet carries them to
the sink) take the one-way forces of ``outside`` and deposit nothing.
"""

from __future__ import annotations

import numpy as np

from .coupling import (CouplingGrid, axial_radial, deposit, deposit_drag, drag_coefficient, gather, gather_velocity,
                       kernel_weights)
from .errors import InputError


MAX_SOLID_FRACTION = 0.6  # a cell holds no more (dense random packing of spheres 0.64; fiber plugs pack looser)
MAX_PRESSURE_RISE = 1e4  # a re-solved pressure drop beyond this many times the clean flow's is a diverged solve


class TwoWayForces:
    def __init__(self, scene, field, outside, *, gravity=(0.0, 0.0, 0.0), exchange_every: int = 100,
                 mode: str = "two-way", solid_threshold: float = 0.3, kernel_width: float | None = None):
        from flowfield import GridSpec

        if mode not in ("two-way", "auto"):
            raise InputError("Numerics.coupling", "'two-way' or 'auto' for TwoWayForces", mode)
        if not (0 < solid_threshold <= 1):
            raise InputError("Numerics.coupling_solid_fraction", "in (0, 1] (1: never couple)", solid_threshold)
        self.scene, self.field, self.outside, self.mode = scene, field, outside, mode
        self.exchange_every, self.solid_threshold = int(exchange_every), float(solid_threshold)
        fiber, fluid, g = scene.fiber, scene.fluid, scene.geometry
        self.diameter, self.volume = fiber.diameter, fiber.volume / fiber.spheres
        self.kernel_width = kernel_width or 2 * fiber.diameter
        if self.kernel_width < fiber.diameter:
            raise InputError("coupling.kernel_width", f">= Fiber.diameter = {fiber.diameter:g} m", self.kernel_width)
        self.mu, self.rho, self.rho_p = fluid.viscosity, fluid.density, fiber.density
        self.gravity = np.asarray(gravity, float)
        self.spec = GridSpec(**field.metadata["grid"])  # re-solves on the grid of the field given
        self.grid = CouplingGrid.build(field.xi_faces, field.z_faces, g.radius_at)
        self.eps = np.ones(self.grid.shape)
        self.calls, self.active, self.switched_on_at = 0, mode == "two-way", None
        self.baseline = field.pressure_drop  # the clean flow's, Pa
        self.time = 0.0  # s, set by the run before each chunk (for the record)
        self.exchanges: list[dict] = []
        self.sphere_mass = fiber.mass / fiber.spheres
        self.step_time = None  # s the held force acts (time step x drag interval), set by the run
        self.step = 0  # the engine's step counter, set by the run (for the report)
        self.unstable = None  # a SimulationUnstable seen in a call, for the run to raise

    def _inside(self, x):
        return (x[:, 0] >= self.grid.z_faces[0]) & (x[:, 0] <= self.grid.z_faces[-1])

    def __call__(self, x, v, omega, radius):
        x, v, omega = (np.ascontiguousarray(a, dtype=float) for a in (x, v, omega))
        force, torque = self.outside(x, v, omega, radius)  # one-way forces: kept outside the grid
        inside = self._inside(x)
        self.calls += 1
        exchange = (self.calls - 1) % self.exchange_every == 0
        if not inside.any() and not (exchange and self.active):
            return force, torque  # (an exchange with no sphere on the grid restores the clean flow)
        xi, vi = x[inside], v[inside]
        weights = kernel_weights(self.grid, xi, self.kernel_width, self.diameter)
        drag = None
        if exchange:
            phi, _ = deposit(self.grid, weights, xi, np.full(len(xi), self.volume), np.zeros_like(xi))
            if not self.active and phi.max() >= self.solid_threshold:
                self.active, self.switched_on_at = True, self.time
            if self.active:
                exchanged = self._exchange(weights, xi, vi, phi)
                if exchanged is None:
                    return force, torque  # the re-solve diverged: the run raises it after this chunk
                drag, b = exchanged
        if not self.active:
            return force, torque
        if drag is None:
            b, slip = self._coefficients(weights, xi, vi)
            drag = b[:, None] * slip
        self._check_drag_step(b)
        _, grad_p, _ = self.field.evaluate(xi)
        buoyant = (self.rho_p - self.rho) * self.volume * self.gravity
        force[inside] = drag - self.volume * grad_p + buoyant
        return force, torque

    def _check_drag_step(self, b):
        """An explicit drag b (u - v) held for dt is stable only while b dt / m < 1: the hindered drag in a
        dense plug (b ~ eps^(1 - chi), 500 x at eps = 0.1) can pass it at a step set for the dilute flow."""
        if self.step_time is None or len(b) == 0 or self.unstable is not None:
            return
        ratio = float(b.max()) * self.step_time / self.sphere_mass
        if ratio > 1.0:  # kept, and raised by the run after the chunk (not through LAMMPS's callback)
            from .errors import SimulationUnstable

            self.unstable = SimulationUnstable(
                self.step, f"the hindered drag at the plug's fluid fraction {float(self.eps.min()):.2g} makes "
                f"b dt / m = {ratio:.3g} > 1 (explicit drag unstable)",
                "reduce Numerics.timestep_safety or Numerics.drag_interval by that factor")

    def _coefficients(self, weights, x, v):
        """Di Felice coefficients b (N,) and the slip u - v (N, 3), u and eps gathered from the grid."""
        eps = gather(weights, self.eps)
        slip = gather_velocity(weights, x, self.field.ur, self.field.uz) - v
        return drag_coefficient(slip, eps, self.diameter, self.mu, self.rho), slip

    def _exchange(self, weights, x, v, phi):
        """Deposit, re-solve, record; returns the exchange's drag on the spheres (N, 3) and the coefficients
        deposited (N,), or None when the re-solve diverged (``self.unstable`` then says so)."""
        import flowfield

        phi = np.minimum(phi, MAX_SOLID_FRACTION)
        self.eps = 1.0 - phi
        b, _ = self._coefficients(weights, x, v)
        beta, explicit = deposit_drag(self.grid, weights, x, b, v)
        op = self.scene.operation
        field = flowfield.solve(self.scene.geometry, self.scene.fluid, op.mass_flow_rate, self.spec,
                                solid_fraction=phi, drag_coefficient=beta, momentum_source=explicit,
                                initial=self.field, cache=False)
        dp = field.pressure_drop
        if not (np.isfinite(dp) and np.all(np.isfinite(field.uz)) and dp < MAX_PRESSURE_RISE * self.baseline):
            from .errors import SimulationUnstable

            self.unstable = SimulationUnstable(
                self.step, f"the flow re-solve diverged (pressure drop {dp:.3g} Pa, {dp / self.baseline:.3g} x the "
                f"clean flow's) at a largest solid fraction {float(phi.max()):.2g}",
                "exchange more often (Numerics.coupling_interval), so that the plug's drag grows in smaller steps")
            return None
        self.field = field
        # the exchange's drag on the spheres: the deposited coefficients on the new field's velocity, which
        # is what the fluid received (implicit -beta u); later calls use each step's own coefficients
        drag = b[:, None] * (gather_velocity(weights, x, self.field.ur, self.field.uz) - v)
        on_spheres = axial_radial(x, drag).sum(axis=0)
        received = -np.array([(self.grid.volume * (beta * self.field.uz - explicit[1])).sum(),
                              (self.grid.volume * (beta * self.field.ur - explicit[0])).sum()])
        self.exchanges.append({"time": self.time, "pressure_drop_Pa": dp,
                               "max_solid_fraction": float(phi.max()), "drag_axial_N": float(on_spheres[0]),
                               "drag_radial_N": float(on_spheres[1]), "fluid_received_axial_N": float(received[0]),
                               "fluid_received_radial_N": float(received[1]),
                               "flow_iterations": int(self.field.metadata.get("iterations", 0))})
        return drag, b
