"""Two-way coupling on fixed particles in a straight pipe: a packed bed of spheres against Ergun.

The exchange of :func:`fiberdesign.coupling.fixed_bed` (kernel deposition, Di Felice drag, the
volume-averaged flow with the drag implicit) on 23 000 spheres of 1 mm on a cubic lattice whose
deposited solid fraction is 0.6 (porosity 0.40; overlapping spheres, volumes as deposited) filling a
1-in pipe over 40 mm, 60 cP.

Reference: Ergun (1952), dp/dz = 150 mu U (1 - eps)² / (eps³ d²) + 1.75 rho U² (1 - eps) / (eps³ d), eps
the bed's mean fluid fraction between the gauges. Tolerance: within 15 % (the issue's bound) at each of
three superficial velocities over a decade (particle Re 0.03-0.3). Di Felice's law itself sits 5-7 %
below Ergun there at eps = 0.4 (18 (1 - eps) eps^(-chi-1) against 150 (1 - eps)² / eps³); the wall's
looser packing takes a few per cent more.
"""

import numpy as np
import pytest

from fiberdesign.coupling import fixed_bed

D, R, L, MU, RHO = 1e-3, 0.0127, 0.08, 0.06, 1000.0


@pytest.fixture(scope="module")
def bed():
    spacing = D * (np.pi / (6 * 0.6)) ** (1 / 3)  # solid fraction 0.6 on a cubic lattice
    axis = np.arange(-R, R + spacing, spacing)
    yy, zz = np.meshgrid(axis, axis)
    inside = yy**2 + zz**2 < R**2
    return np.array([[x, y, z] for x in np.arange(0.02, 0.06, spacing) for y, z in zip(yy[inside], zz[inside])])


@pytest.mark.parametrize("velocity", [2e-3, 6e-3, 2e-2])
def test_packed_bed_pressure_gradient_is_ergun_within_15_percent(bed, velocity):
    out = fixed_bed(bed, D, np.pi * D**3 / 6, R, L, MU, RHO, velocity)
    sol, grid, eps = out["solution"], out["grid"], out["fluid_fraction"]
    weights = grid.volume[0] / grid.volume[0].sum()  # area weights of a cross-section
    mean_p = (sol.p * weights).sum(axis=1)
    i, j = np.searchsorted(sol.z, 0.03), np.searchsorted(sol.z, 0.05)  # gauges 10 mm inside the bed's ends
    gradient = -(mean_p[j] - mean_p[i]) / (sol.z[j] - sol.z[i])
    porosity = (eps[i:j] * grid.volume[i:j]).sum() / grid.volume[i:j].sum()
    assert porosity == pytest.approx(0.40, abs=0.01)
    ergun = (150 * MU * velocity * (1 - porosity) ** 2 / (porosity**3 * D**2)
             + 1.75 * RHO * velocity**2 * (1 - porosity) / (porosity**3 * D))
    assert gradient == pytest.approx(ergun, rel=0.15), gradient / ergun  # measured 0.900, 0.898, 0.882
    # the exchange: the drag on the spheres is what the fluid received, with the sign reversed
    assert out["force"][:, 0].sum() == pytest.approx(-out["fluid_force_axial_radial"][0], rel=1e-10)
    assert out["exchanges"] <= 10
