"""Dimensionless groups and regime limits: each formula and each limit written once.

The scene (:class:`fiberdesign.scene.Scene`), the surrogate's features
(:mod:`fiberdesign.surrogate.features`), the flow model (:mod:`fiberdesign.flowfield.api`)
and the time step use these. Every function takes SI numbers or numpy arrays
(broadcast alike) and returns the same.

* crowding number N = 2/3 phi c² (Kerekes; the paper's eq. 8), phi the fiber
  volume fraction, c = L/d the aspect ratio;
* floc diameter D_floc = L/2 (1 + N/c), m (Switzer 2002; the paper's eq. 8);
* mean speed U = m_dot / (rho A), A = pi D²/4, m/s;
* Reynolds number of a pipe section of diameter D: Re = rho U D / mu = 4 m_dot / (pi D mu);
* particle Reynolds number Re_p = rho ‖u‖ d / mu (the drag law's argument, :mod:`fiberdesign.drag`);
* elastoviscous number S = E_b I / (mu U L³), I = pi d⁴/64 (bending against viscous stress);
* cohesion number Co = w / (mu U) (work of cohesion against viscous stress times length).
"""

from __future__ import annotations

import math

# pipe-flow transition: above it in the throat the steady laminar flow model is a laminar estimate only (warned)
TRANSITION_REYNOLDS = 2300.0
# throat Re up to which the surrogate answers: the shipped campaign kept its runs to it (data/campaign/plan.toml,
# max_throat_reynolds; a test checks the two agree), and beyond it the model has no runs to stand on
ANSWER_THROAT_REYNOLDS = 15000.0
# throat Re above which the steady flow solve is refused before it starts: on the Table 4 pipe it converged at
# 2.5e4 (177 iterations) and failed at 5e4, 1e5 and 2e6 (the last after 300 iterations and 5 minutes)
MAX_THROAT_REYNOLDS = 3.0e4
# throat Re below which one Stokes solve is scaled with the rate: inertia then changes the pressure drop by
# < 0.5 % (measured: +1.5 % per unit Re)
STOKES_REYNOLDS = 0.3


def section_area(diameter):
    """A = pi D²/4, m²."""
    return math.pi * diameter**2 / 4


def mean_speed(mass_rate, density, diameter):
    """U = m_dot / (rho pi D²/4), m/s (the volume rate over the section)."""
    return mass_rate / density / section_area(diameter)


def reynolds(mass_rate, diameter, viscosity):
    """Re = rho U D / mu = 4 m_dot / (pi D mu) of a section of diameter D (the pipe's, the throat's)."""
    return 4 * mass_rate / (math.pi * diameter * viscosity)


def particle_reynolds(density, speed, diameter, viscosity):
    """Re_p = rho |u| d / mu of a sphere of diameter d moving at ``speed`` through the fluid."""
    return density * speed * diameter / viscosity


def crowding_number(volume_fraction, aspect_ratio):
    """N = 2/3 phi c² (Kerekes; the paper's eq. 8)."""
    return 2 / 3 * volume_fraction * aspect_ratio**2


def floc_diameter(length, volume_fraction, aspect_ratio):
    """D_floc = L/2 (1 + N/c), m (Switzer 2002; the paper's eq. 8), N the crowding number."""
    return length / 2 * (1 + crowding_number(volume_fraction, aspect_ratio) / aspect_ratio)


def elastoviscous_number(bond_modulus, fiber_diameter, viscosity, speed, length):
    """S = E_b I / (mu U L³), I = pi d⁴/64: bending stiffness against the viscous load on a fiber."""
    return bond_modulus * (math.pi * fiber_diameter**4 / 64) / (viscosity * speed * length**3)


def cohesion_number(work_of_cohesion, viscosity, speed):
    """Co = w / (mu U): work of cohesion (J/m²) against viscous stress times length."""
    return work_of_cohesion / (viscosity * speed)
