"""The drag law of one sphere in the fluid, defined once for the engine, the coupling and the surrogate.

    F_d = 3 pi mu d (u - v) f(Re_p),   Re_p = rho_f ‖u - v‖ d / mu,
    f = 1 + 0.15 Re_p^0.687 (Re_p <= 1000),   0.44 Re_p / 24 above
    (Schiller & Naumann 1933; Clift, Grace & Weber 1978: the Newton regime's C_D = 0.44);

and the hindered-drag exponent of a sphere among others at fluid fraction eps (Di Felice 1994):

    F = 3 pi mu d U_s f(Re) eps^(-chi),   chi = 3.7 - 0.65 exp(-(1.5 - log10 Re)² / 2);

and the coefficient b of F = b (u - v) that both make together (:func:`drag_coefficient`).
All are plain arithmetic on numbers or numpy arrays: the coupling applies them to arrays and
the numba kernels of :mod:`fiberdesign.forces` compile these same functions (``forces.compiled_law``),
so the law has one definition; this module imports no numba, so the design check
can use it without the compiler's start-up time.
"""

from __future__ import annotations

import numpy as np

NEWTON_REYNOLDS = 1000.0  # Re_p above which the drag coefficient is constant (C_D = 0.44)


def drag_factor(reynolds):
    """f(Re_p) = F_d / (3 pi mu d ‖u - v‖), dimensionless; numbers or arrays (branch-free, so that numba
    compiles it for numbers and numpy applies it elementwise, bit-identical to the two-branch form)."""
    newton = reynolds > NEWTON_REYNOLDS
    return (1.0 + 0.15 * reynolds**0.687) * (1 - newton) + 0.44 * reynolds / 24.0 * newton


def di_felice_exponent(reynolds):
    """chi(Re) = 3.7 - 0.65 exp(-(1.5 - log10 Re)² / 2) (Di Felice 1994), Re of the superficial slip."""
    q = 1.5 - np.log10(np.maximum(reynolds, 1e-12))
    return 3.7 - 0.65 * np.exp(-0.5 * q * q)


def drag_coefficient(viscosity, fluid_density, diameter, slip_speed, fluid_fraction):
    """b = 3 pi mu d f(Re_p) eps^(1 - chi(Re_p)) (N s/m), the drag F = b (u - v) on a sphere of ``diameter``
    (m) with interstitial slip speed ‖u - v‖ (m/s) at fluid fraction eps, Re_p = rho_f eps ‖u - v‖ d / mu
    (the Reynolds number of the superficial slip, Di Felice 1994); numbers or arrays. At eps = 1 the
    hindrance eps^(1 - chi) is exactly 1 and b is the single sphere's 3 pi mu d f(Re_p)."""
    reynolds = fluid_density * fluid_fraction * slip_speed * diameter / viscosity
    return 3.0 * np.pi * viscosity * diameter * drag_factor(reynolds) * hindrance(fluid_fraction, reynolds)


def hindrance(fluid_fraction, reynolds):
    """eps^(1 - chi(Re)), the factor by which neighbours raise a sphere's drag coefficient (Di Felice 1994)."""
    return fluid_fraction ** (1.0 - di_felice_exponent(reynolds))
