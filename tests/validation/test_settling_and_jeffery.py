"""Hydrodynamic forces through the engine against analytic references.

* A sphere settling in quiescent fluid (REFERENCES: Stokes' law, Schiller &
  Naumann 1933): terminal speed within 1 % of Stokes, v = (rho_p - rho_f) g d²
  / (18 mu), at Re_p < 0.1, and within 3 % of the Schiller-Naumann balance
  (rho_p - rho_f) V g = 3 pi mu d v (1 + 0.15 Re^0.687) at Re_p = 10.
* A stiff chain of N touching beads in simple shear (Jeffery 1922, with the
  bead-chain aspect ratio r_e = sqrt((N² + 1) / 2)): tumbling period
  T = 2 pi (r_e + 1/r_e) / shear rate within 5 % for N = 5 and 10
  (measured +0.96 % and +1.22 %, about 10 s together).
"""

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from fiberdesign import Fiber, Fluid, Scene
from fiberdesign.engine import Engine, build_fiber_system
from fiberdesign.forces import FluidForces, fluid_terms
from fiberdesign.hydrodynamics import Quiescent
from fiberdesign.scene import STANDARD_GRAVITY as GRAVITY

pytestmark = pytest.mark.engine

D, RHO_P, RHO_F = 1.6e-3, 1400.0, 923.0
VOLUME = math.pi * D**3 / 6


def _settle(viscosity: float, tmp_path) -> tuple[float, float]:
    """Terminal speed (m/s) and particle Re of one sphere after 12 relaxation times."""
    scene = Scene(fiber=Fiber(spheres=1, length=D, diameter=D, density=RHO_P),
                  fluid=Fluid(viscosity=viscosity, density=RHO_F))
    g = np.array([0.0, 0.0, -GRAVITY])
    stokes = (RHO_P - RHO_F) * GRAVITY * D**2 / (18 * viscosity)
    with Engine(tmp_path) as engine:
        system = build_fiber_system(engine, scene, walls=False, max_speed=2 * stokes)
        engine.add_fibers([[0.07, 0, 0]], [[1, 0, 0]])
        provider = FluidForces(Quiescent(), fluid_terms(scene, g))
        engine.set_force_provider(provider)
        tau = RHO_P * VOLUME / (3 * math.pi * viscosity * D)  # Stokes relaxation time (longest)
        engine.run(int(12 * tau / system.timestep) + 1, chunk=5000)
        speed = -engine.velocities()[0, 2]
    return speed, RHO_F * speed * D / viscosity


def test_stokes_settling(tmp_path):
    viscosity = 1.0  # Re_p ~ 6e-4
    speed, re = _settle(viscosity, tmp_path)
    assert re < 0.1
    # the drag law's own correction at this Re is 0.15 Re^0.687 ~ 1e-3, inside the 1 % bound
    assert speed == pytest.approx((RHO_P - RHO_F) * GRAVITY * D**2 / (18 * viscosity), rel=0.01)


def test_schiller_naumann_settling_at_re_10(tmp_path):
    f10 = 1 + 0.15 * 10**0.687
    viscosity = math.sqrt((RHO_P - RHO_F) * VOLUME * GRAVITY * RHO_F / (30 * math.pi * f10))  # Re_t = 10
    speed, re = _settle(viscosity, tmp_path)
    expected = brentq(lambda v: (RHO_P - RHO_F) * VOLUME * GRAVITY
                      - 3 * math.pi * viscosity * D * v * (1 + 0.15 * (RHO_F * v * D / viscosity) ** 0.687), 1e-6, 10)
    assert re == pytest.approx(10, rel=0.05)
    assert speed == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize("beads, inertia", [(5, 1.0), (10, 1.0), (5, 4.0)])
def test_jeffery_period_of_a_stiff_bead_chain(beads, inertia, tmp_path):
    """Reference: Jeffery's period for the chain's equivalent aspect ratio (jeffery.bead_chain_period);
    tolerance 5 %. With the spheres' rotational inertia scaled by 4 (Numerics.rotational_inertia, the hook's
    forces beside the fix's torque scaling), the same: the fiber turns with the viscous torques, not its inertia."""
    from fiberdesign.jeffery import bead_chain_period, measure_period
    from fiberdesign.scene import Numerics

    shear_rate, viscosity = 20.0, 0.1
    # touching beads (centres one diameter apart), neutrally buoyant; stiff against the shear:
    # E I / (mu shear L⁴) = 146 (N = 5) and 9 (N = 10); Stokes number tau_p shear = 0.03
    scene = Scene(fiber=Fiber(spheres=beads, length=beads * D, diameter=D, density=RHO_F),
                  fluid=Fluid(viscosity=viscosity, density=RHO_F), numerics=Numerics(rotational_inertia=inertia))
    period = bead_chain_period(beads, shear_rate)
    # the drag relaxes in ~1e-4 s, 40 steps: calling the provider every 10 steps is exact enough
    measured = measure_period(scene, shear_rate, tmp_path, expected=period, hook_every=10)
    print(f"Jeffery N={beads}, inertia {inertia:g}: period {measured:.4f} s, expected {period:.4f} s ({measured / period - 1:+.2%})")
    assert measured == pytest.approx(period, rel=0.05)
