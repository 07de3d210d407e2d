"""Two-way coupled forces: the fibers' drag goes back into the flow, which is re-solved as they plug.

:class:`TwoWayForces` is a force provider for ``fix hook`` (a ``fix external``
callback, :meth:`fiberdesign.engine.Engine.set_force_provider`). It gives each
sphere (diameter d, standing for the volume V = fiber volume / spheres)

    F = b (u - v) - V grad p + (rho_p - rho_f) V g,   T = 8 pi mu a³ (Omega / 2 - omega),

b the Di Felice coefficient at the local fluid fraction eps (:mod:`fiberdesign.coupling`),
u, grad p and Omega from the current (re-solved) field.

Every ``exchange_every`` calls it checks the fibers' drag load on the fluid,

    L = sum_p b_p (U(x_p) - v_p,x) / A(x_p)   (Pa; A = pi R(x)², U = Q / A the section's mean speed),

the pressure their drag would carry at the mean speed of the flow, and
exchanges when L has moved by more than ``tolerance`` times the pressure
drop since the last exchange (every check at ``tolerance`` 0): the spheres'
volume and drag are deposited on the flow grid with the coupling kernel, u and
eps gathered at the spheres with the same weights (so the drag on them is
exactly minus what the fluid receives), the volume-averaged flow is re-solved
warm-started from the previous field (drag implicit), and the exchange is
recorded: time, inlet-outlet pressure drop, the drag on the spheres and what
the fluid received. Between exchanges the fluid's field and fluid fraction are
held and evaluated at the spheres bilinearly, as in a one-way run: one
compiled pass (:func:`fiberdesign.forces.sum_fluid_forces`), no kernel, no solve.
A plug that holds still, or fibers that cross the pipe without reaching the
taper, cost no re-solve; fibers arriving at or leaving a plug do.

With the compiled fix (:meth:`attach`, :class:`fiberdesign.plugin.FluidFix`) the per-sphere work moves into
LAMMPS, on each rank's own spheres: the fix computes the forces at every call and calls
:meth:`exchange_call` back at the exchange calls, which asks it for the deposits (summed over ranks),
re-solves here and hands the field back. The decisions and the record are this class's either way.

In ``auto`` mode the exchanges only measure the solid fraction until some
cell passes ``solid_threshold``; until then the flow stays the one-way field.
Spheres outside the flow grid (past the outlet, where the jet carries them to
the sink) take the outlet jet's forces and deposit nothing.
"""

from __future__ import annotations

import time

import numpy as np

from .coupling import (CouplingGrid, axial_radial, deposit, deposit_drag, drag_coefficients, gather, gather_velocity,
                       kernel_weights)
from .errors import InputError
from .forces import FluidForces, fluid_terms
from .hydrodynamics import OutletJet


MAX_SOLID_FRACTION = 0.6  # a cell holds no more (dense random packing of spheres 0.64; fiber plugs pack looser)
MAX_PRESSURE_RISE = 1e4  # a re-solved pressure drop beyond this many times the clean flow's is a diverged solve
MAX_SPEED_RISE = 20.0  # and so is a fluid speed beyond this many times the clean flow's largest
SOLVE_TOLERANCE = 1e-2  # a re-solve stops at this relative velocity change: Newton from the previous exchange's
# field takes 2 iterations (5-6 at 1e-5); the change the next one would make, the error left, was 3e-5 to 7e-4
# on the Table 4 zone scene's exchanges


class HookSpheres:
    """The spheres on the coupling grid at one of the hook's exchange calls, asked what the compiled fix is
    asked (:class:`fiberdesign.plugin.FluidFix`: count_on_grid, drag_load, deposit_volume, deposit_drag,
    exchange_drag, in that order) and answering with :mod:`fiberdesign.coupling`'s numpy kernels on this
    process's spheres: one set of decisions, :meth:`TwoWayForces._exchange_with`, for both paths. After
    exchange_drag, ``drag`` (N, 3) is the exchange's drag on the spheres ``x`` (those ``inside``)."""

    def __init__(self, provider: TwoWayForces, x, v):
        self.provider = provider
        self.inside = provider.on_grid(x)
        self.x, self.v = x[self.inside], v[self.inside]
        self.weights = self.coefficients = self.drag = None

    def count_on_grid(self) -> int:
        return int(self.inside.sum())

    def drag_load(self) -> float:
        return self.provider.drag_load(self.x, self.v)

    def deposit_volume(self) -> np.ndarray:
        p = self.provider
        self.weights = kernel_weights(p.grid, self.x, p.kernel_width, p.diameter)
        phi, _ = deposit(p.grid, self.weights, self.x, np.full(len(self.x), p.volume), np.zeros_like(self.x))
        return phi

    def deposit_drag(self, ur, uz, eps) -> tuple[np.ndarray, np.ndarray, float]:
        p = self.provider
        slip = gather_velocity(self.weights, self.x, ur, uz) - self.v
        self.coefficients = drag_coefficients(slip, gather(self.weights, eps), p.diameter, p.mu, p.rho)
        beta, explicit = deposit_drag(p.grid, self.weights, self.x, self.coefficients, self.v)
        return beta, explicit, float(self.coefficients.max())

    def exchange_drag(self, ur, uz) -> np.ndarray:
        """The deposited coefficients on the new field's velocity, which is what the fluid received (implicit
        -beta u); the calls until the next exchange use their own."""
        self.drag = self.coefficients[:, None] * (gather_velocity(self.weights, self.x, ur, uz) - self.v)
        return axial_radial(self.x, self.drag).sum(axis=0)


class TwoWayForces:
    def __init__(self, scene, field, *, gravity=(0.0, 0.0, 0.0), exchange_every: int = 100,
                 mode: str = "two-way", solid_threshold: float = 0.3, tolerance: float = 0.0,
                 resolution: float | None = None, kernel_width: float | None = None):
        from fiberdesign import flowfield
        from fiberdesign.flowfield import DEFAULT_GRID, GridSpec
        from fiberdesign.flowfield.solver import FlowSolveError

        if mode not in ("two-way", "auto"):
            raise InputError("Numerics.coupling", "'two-way' or 'auto' for TwoWayForces", mode)
        if not (0 < solid_threshold <= 1):
            raise InputError("Numerics.coupling_solid_fraction", "in (0, 1] (1: never couple)", solid_threshold)
        if not (0 <= tolerance <= 1):
            raise InputError("Numerics.coupling_tolerance", "in [0, 1] (0: re-solve at every exchange)", tolerance)
        self.scene, self.mode = scene, mode
        self.exchange_every, self.solid_threshold = int(exchange_every), float(solid_threshold)
        self.tolerance = float(tolerance)
        fiber, fluid, g = scene.fiber, scene.fluid, scene.geometry
        self.diameter, self.volume = fiber.diameter, fiber.volume / fiber.spheres
        self.kernel_width = kernel_width or 2 * fiber.diameter
        if self.kernel_width < fiber.diameter:
            raise InputError("coupling.kernel_width", f">= Fiber.diameter = {fiber.diameter:g} m", self.kernel_width)
        self.mu, self.rho, self.rho_p = fluid.viscosity, fluid.density, fiber.density
        self.gravity = np.asarray(gravity, float)
        if resolution is not None and not (np.isfinite(resolution) and resolution > 0):
            raise InputError("Numerics.coupling_resolution", "a finite number > 0", resolution)
        self.clean = field  # the one-way field: before coupling, and again when no sphere is left on the grid
        # the coupled flow's grid: the field's own, or the default refined by ``resolution`` (its clean flow
        # solved there once, cached); coupled cells hold a sphere or more, the one-way field keeps its detail
        own = GridSpec(**field.metadata["grid"])
        self.spec = own if resolution is None else DEFAULT_GRID.refine(resolution)
        if self.spec == own:
            self.coupled_clean = field
        else:
            try:
                self.coupled_clean = flowfield.solve(g, fluid, scene.operation.mass_flow_rate, self.spec)
            except FlowSolveError as err:  # name the knob that chose the grid
                raise FlowSolveError(f"{err.reason}, on the coupling grid of Numerics.coupling_resolution = "
                                     f"{resolution:g} (1: the one-way field's grid)", err.residuals) from err
        coarse = self.coupled_clean
        self.grid = CouplingGrid.build(coarse.xi_faces, coarse.z_faces, g.radius_at)
        self.baseline = coarse.pressure_drop  # the clean flow's on the coupled grid, Pa
        self.clean_speed = float(max(np.abs(coarse.uz).max(), np.abs(coarse.ur).max()))  # m/s
        self.cold_solves = 0  # re-solves that diverged warm and were solved again from the plug flow
        self.fix = None  # the compiled fix doing the per-sphere work (attach), or None: the hook's calls
        self._set_field(field, None)
        self.calls, self.active, self.switched_on_at = 0, mode == "two-way", None
        self.checks = 0  # exchange calls with spheres on the grid while coupled (each one re-solves or skips)
        self._load = None  # the drag load L (Pa) on the field held, as the spheres felt it after its solve
        self.time = 0.0  # s at the start of the chunk, set by the run (for the record)
        self._chunk_calls = 0
        self.exchanges: list[dict] = []
        self.sphere_mass = fiber.mass / fiber.spheres
        self.step_time = None  # s the held force acts (time step x drag interval), set by the run
        self.step = 0  # the engine's step counter, set by the run (for the report)
        self.unstable = None  # a SimulationUnstable seen in a call, for the run to raise
        self.timestep = None  # s, with the fix: the engine's step (the time of an exchange from its step)
        self._call_step = 0  # the step of the exchange call in progress (with the fix)

    def begin_chunk(self, time: float, step: int) -> None:
        """The run's time (s) and step at the start of the next chunk of steps."""
        self.time, self.step, self._chunk_calls = time, step, self.calls

    @property
    def now(self) -> float:
        """s: the time of the current call (the chunk's start plus the calls since, one force interval each;
        with the fix, the steps since)."""
        if self.fix is not None:
            return self.time + (self._call_step - self.step) * self.timestep
        return self.time + (self.calls - 1 - self._chunk_calls) * (self.step_time or 0.0)

    def _set_field(self, field, eps):
        """Hold ``field`` and the fluid fraction ``eps`` (nz, nr; None: 1) for the calls until the next exchange
        (and hand both to the fix, when there is one)."""
        g = self.scene.geometry
        self.field, self.eps = field, np.ones(self.grid.shape) if eps is None else eps
        fraction = None if eps is None else field.cell_values(eps, outside=1.0)
        self.forces = FluidForces(OutletJet(field, g.length, g.restriction_diameter / 2),
                                  fluid_terms(self.scene, self.gravity), fluid_fraction=fraction)
        if self.fix is not None:
            self._hand_over()

    # ------------------------------------------------------------ with the compiled fix
    def attach(self, fix, timestep: float) -> None:
        """Do the per-sphere work in ``fix`` (a :class:`fiberdesign.plugin.FluidFix` whose calls are this
        provider's): the terms, the coupling grid and the held field handed over, :meth:`exchange_call`
        called back at every ``exchange_every``-th call. ``timestep``: the engine's, s."""
        self.fix, self.timestep = fix, float(timestep)
        fix.set_terms(self.forces.terms)
        fix.set_coupling(self.grid, self.scene.geometry, self.scene.volumetric_flow_rate, self.kernel_width / 2,
                         self.volume, self.diameter)
        self._hand_over()
        fix.set_exchange(self.exchange_call, self.exchange_every)

    def _hand_over(self) -> None:
        jet = self.forces.flow.sampling_tables()  # (outlet x, outlet radius, the field's tables)
        self.fix.set_field((jet[2], jet[0], jet[1]))
        fraction = self.forces.fluid_fraction
        self.fix.set_fraction(None if fraction is None else fraction.nodes)

    def exchange_call(self, step: int) -> None:
        """The fix's exchange call at ``step`` (on every rank): :meth:`_exchange_with` the fix, which deposits
        and gathers over every rank's spheres. Whatever it raises is kept for the run (an exception cannot
        cross LAMMPS)."""
        self.calls += self.exchange_every
        self._call_step = int(step)
        try:
            self._exchange_with(self.fix)
        except Exception as err:  # kept: raised by the run after the chunk
            self.unstable = self.unstable or err

    def _exchange_with(self, spheres) -> bool:
        """One exchange call, the same decisions for the compiled fix and the hook (``spheres``: the
        :class:`fiberdesign.plugin.FluidFix`, or :class:`HookSpheres`, which answer the same questions): no
        sphere on the grid, the clean flow; coupled and the drag load within the tolerance, nothing; not yet
        coupled, couple once the solid fraction reaches the threshold; then deposit, re-solve, hand the new
        field over, give the spheres the exchange's drag and record it. Returns whether the flow was
        exchanged (not when the re-solve diverged: ``self.unstable`` says so)."""
        if spheres.count_on_grid() == 0:
            if self.field is not self.clean:
                self._set_field(self.clean, None)  # the grid emptied: the clean flow, no solve needed
                self._load = None
            return False
        if self.active:
            self.checks += 1
            if self.tolerance > 0 and self._load is not None and abs(
                    spheres.drag_load() - self._load) <= self.tolerance * abs(self.field.pressure_drop):
                return False  # the fibers' load has not moved enough to change the flow
        phi = spheres.deposit_volume()
        if not self.active and phi.max() >= self.solid_threshold:
            self.active, self.switched_on_at = True, self.now
            self.checks += 1
        if not self.active:
            return False
        start = time.perf_counter()
        eps = 1.0 - np.minimum(phi, MAX_SOLID_FRACTION)
        previous = self.field if self.field is not self.clean else self.coupled_clean
        beta, explicit, largest = spheres.deposit_drag(previous.ur, previous.uz, eps)
        field = self._resolve(eps, beta, explicit, previous, phi)
        if field is None:
            return False
        self._set_field(field, eps)
        on_spheres = spheres.exchange_drag(field.ur, field.uz)
        self._record(start, field, phi, beta, explicit, on_spheres)
        self._load = spheres.drag_load()
        self._check_drag_step(largest)
        return True

    def end_chunk(self) -> None:
        """After a chunk of steps (on every rank): the stability check of the drag the fix applied in it."""
        if self.fix is not None and self.active:
            self._check_drag_step(self.fix.largest_since_read())

    def on_grid(self, x):
        """Which of the points x (N, 3) lie along the coupling grid."""
        return (x[:, 0] >= self.grid.z_faces[0]) & (x[:, 0] <= self.grid.z_faces[-1])

    def apply(self, x, v, omega, radius, fext, torque, torque_scale: float) -> None:
        """The engine's hook (as :meth:`fiberdesign.forces.FluidForces.apply`): :meth:`evaluate` written in."""
        force, spin = self.evaluate(x, v, omega, radius)
        fext[:] = force
        torque += spin * torque_scale

    def evaluate(self, x, v, omega, radius):
        """(force, torque) on the spheres, the flow exchanged with them every ``exchange_every`` calls
        (:meth:`_exchange_with`); at an exchange the spheres on the grid feel the exchange's drag."""
        self.calls += 1
        exchanged = False
        if (self.calls - 1) % self.exchange_every == 0:
            x, v = np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(v, dtype=float)
            spheres = HookSpheres(self, x, v)
            exchanged = self._exchange_with(spheres)
        force, torque = self.forces.evaluate(x, v, omega, radius)  # on the held (or new) field
        if not exchanged:
            if self.active:
                self._check_drag_step(self.forces.largest_coefficient)
            return force, torque
        _, grad_p, _ = self.field.evaluate(spheres.x)
        terms = self.forces.terms  # the pressure and weight terms, as between exchanges (the drag: the kernel's)
        buoyant = terms.weight.buoyant_density * terms.weight.volume * terms.weight.gravity
        force[spheres.inside] = spheres.drag - terms.pressure.volume * grad_p + buoyant
        return force, torque

    def drag_load(self, x, v):
        """L = sum_p b_p (U(x_p) - v_p,x) / A(x_p), Pa: the drag the spheres at x (N, 3) with velocities v
        would carry at the section's mean speed U = Q / A, b their Di Felice coefficient at the held fluid
        fraction. It does not use the held field's local velocity, which is slow where the plug was: when
        the plug moves on, L falls with it and the flow is re-solved."""
        area = np.pi * self.scene.geometry.radius_at(x[:, 0]) ** 2
        slip = -np.asarray(v, float)
        slip[:, 0] += self.scene.volumetric_flow_rate / area
        fraction = self.forces.fluid_fraction
        eps = np.ones(len(x)) if fraction is None else fraction.at(x)
        b = drag_coefficients(slip, eps, self.diameter, self.mu, self.rho)
        return float(np.sum(b * slip[:, 0] / area))

    def _check_drag_step(self, b):
        """An explicit drag b (u - v) held for dt is stable only while b dt / m < 1: the hindered drag in a
        dense plug (b ~ eps^(1 - chi), 500 x at eps = 0.1) can pass it at a step set for the dilute flow."""
        if self.step_time is None or self.unstable is not None:
            return
        ratio = b * self.step_time / self.sphere_mass
        if ratio > 1.0:  # kept, and raised by the run after the chunk (not through LAMMPS's callback)
            from .errors import SimulationUnstable

            self.unstable = SimulationUnstable(
                self.step, f"the hindered drag at the plug's fluid fraction {float(self.eps.min()):.2g} makes "
                f"b dt / m = {ratio:.3g} > 1 (explicit drag unstable)",
                "reduce Numerics.timestep_safety or Numerics.drag_interval by that factor")

    def _solve(self, eps, beta, explicit, initial):
        """The re-solved field, or None and why when it diverged: no convergence, or a field that is not
        finite, has a pressure drop beyond MAX_PRESSURE_RISE x the clean flow's either way, or speeds above
        MAX_SPEED_RISE x the clean flow's largest."""
        from fiberdesign import flowfield
        from fiberdesign.flowfield.solver import FlowSolveError

        op = self.scene.operation
        try:
            field = flowfield.solve(self.scene.geometry, self.scene.fluid, op.mass_flow_rate, self.spec,
                                    solid_fraction=1.0 - eps, drag_coefficient=beta, momentum_source=explicit,
                                    initial=initial, cache=False, tolerance=SOLVE_TOLERANCE)
        except FlowSolveError as err:
            return None, str(err).split(";")[0]
        dp = field.pressure_drop
        speed = max(np.abs(field.uz).max(), np.abs(field.ur).max())
        if not (np.isfinite(dp) and np.isfinite(speed)):
            return None, "not finite"
        if not abs(dp) < MAX_PRESSURE_RISE * self.baseline:  # (spheres faster than the fluid may pull it along)
            return None, f"pressure drop {dp:.3g} Pa, {dp / self.baseline:.3g} x the clean flow's"
        if speed > MAX_SPEED_RISE * self.clean_speed:
            return None, f"largest speed {speed:.3g} m/s, {speed / self.clean_speed:.3g} x the clean flow's"
        return field, ""

    def _resolve(self, eps, beta, explicit, previous, phi):
        """The flow re-solved with the deposits, warm from ``previous`` and else cold; None when both diverged
        (``self.unstable`` then says why)."""
        field, why = self._solve(eps, beta, explicit, previous)  # warm: Newton from the previous field
        if field is None:  # diverged: again from the plug flow, Picard iterations first
            self.cold_solves += 1
            field, why = self._solve(eps, beta, explicit, None)
        if field is None:
            from .errors import SimulationUnstable

            re = self.clean.metadata.get("reynolds_throat", float("nan"))
            self.unstable = SimulationUnstable(
                self.step, f"the flow re-solve diverged, warm and cold ({why}) at a largest solid fraction "
                f"{float(phi.max()):.2g}, throat Reynolds number {re:.3g}",
                "exchange more often (Numerics.coupling_interval, Numerics.coupling_tolerance), so that the "
                "plug's drag grows in smaller steps; above a throat Re of about 1e4 the steady laminar flow "
                "model itself is outside its range")
            return None
        return field

    def _record(self, start: float, field, phi, beta, explicit, on_spheres) -> None:
        """The exchange's record: the drag on the spheres (``on_spheres``: axial, radial, N) beside what the
        fluid received, -sum_c V_c (beta_c u_c - explicit_c)."""
        dp = field.pressure_drop
        received = -np.array([(self.grid.volume * (beta * field.uz - explicit[1])).sum(),
                              (self.grid.volume * (beta * field.ur - explicit[0])).sum()])
        self.exchanges.append({"time": self.now, "pressure_drop_Pa": dp,
                               "max_solid_fraction": float(phi.max()), "drag_axial_N": float(on_spheres[0]),
                               "drag_radial_N": float(on_spheres[1]), "fluid_received_axial_N": float(received[0]),
                               "fluid_received_radial_N": float(received[1]),
                               "flow_iterations": int(field.metadata.get("iterations", 0)),
                               "solve_time_s": time.perf_counter() - start})
