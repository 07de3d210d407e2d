"""Jeffery orbit: the tumbling period of a stiff fiber in simple shear.

A rigid axisymmetric particle of equivalent aspect ratio r_e in the shear
u = (shear_rate y, 0, 0) tumbles in the flow-gradient plane with period
(Jeffery 1922)

    T = 2 pi (r_e + 1/r_e) / shear_rate.

For a chain of N touching beads with independent Stokes drag, r_e =
sqrt((N² + 1) / 2) (the validation suite's reference). The measurement here
times two flips (one period) of the engine's chain, so that the time-against-
error benchmark can compare numerical settings on any fiber.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .scene import Scene


def bead_chain_period(beads: int, shear_rate: float) -> float:
    """Jeffery period of N touching beads, s: 2 pi (r_e + 1/r_e) / shear rate, r_e = sqrt((N² + 1)/2)."""
    r_e = math.sqrt((beads**2 + 1) / 2)
    return 2 * math.pi * (r_e + 1 / r_e) / shear_rate


def measure_period(scene: Scene, shear_rate: float, folder: str | Path, *, expected: float,
                   hook_every: int | None = None, samples_per_period: int = 400) -> float:
    """Measured tumbling period (s) of one fiber of ``scene`` in simple shear in the scene's fluid.

    The fiber starts at -80 degrees to the flow in the flow-gradient plane and is timed between
    the first and third crossings of the gradient direction (two flips = one period), each
    interpolated between the samples (``samples_per_period`` a period) around it.
    ``expected`` (s) sets the sampling and the time limit (two periods); ``hook_every`` defaults to
    the scene's ``Numerics.drag_interval``.

    Raises
    ------
    RuntimeError
        When fewer than three crossings happen within twice ``expected``.
    """
    from .engine import Engine, build_fiber_system
    from .forces import FluidForces, fluid_terms
    from .hydrodynamics import SimpleShear

    fiber = scene.fiber
    every = scene.numerics.drag_interval if hook_every is None else hook_every
    with Engine(folder) as engine:
        system = build_fiber_system(engine, scene, walls=False, max_speed=shear_rate * fiber.length,
                                    hook_every=every)
        phi0 = math.radians(-80)
        engine.add_fibers([[0.07, 0, 0]], [[math.cos(phi0), math.sin(phi0), 0]])
        engine.set_force_provider(FluidForces(SimpleShear(shear_rate), fluid_terms(scene)))
        engine.scale_rotational_inertia(scene.numerics.rotational_inertia)  # (the hook's forces: an analytic flow)
        chunk = max(every, int(expected / samples_per_period / system.timestep) // every * every)
        crossings, previous, t = [], None, 0.0
        while len(crossings) < 3 and t < 2 * expected:
            engine.run(chunk, chunk=chunk)
            t += chunk * system.timestep
            x = engine.positions()[np.argsort(engine.ids())]
            d = x[-1] - x[0]
            angle = math.atan2(d[1], d[0]) % math.pi  # orientation of the chain, in [0, pi)
            # the chain turns clockwise (angle decreasing); it crosses pi/2 (across the flow) once a flip,
            # timed by linear interpolation between the two samples around it
            if previous is not None and previous > math.pi / 2 >= angle and previous - angle < math.pi / 2:
                step = chunk * system.timestep
                crossings.append(t - step + step * (previous - math.pi / 2) / (previous - angle))
            previous = angle
    if len(crossings) < 3:
        raise RuntimeError(f"fewer than three flips in {t:.3g} s (expected period {expected:.3g} s)")
    return crossings[2] - crossings[0]
