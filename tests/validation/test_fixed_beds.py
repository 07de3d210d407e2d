"""Two-way coupling on fixed particles in a straight pipe: a packed bed against Ergun, a fiber plug
against Jackson & James.

The exchange of :func:`fiberdesign.coupling.fixed_bed` (kernel deposition, Di Felice drag, the
volume-averaged flow with the drag implicit) on 23 000 spheres of 1 mm on a cubic lattice whose
deposited solid fraction is 0.6 (porosity 0.40; overlapping spheres, volumes as deposited) filling a
1-in pipe over 40 mm, 60 cP.

Reference: Ergun (1952), dp/dz = 150 mu U (1 - eps)² / (eps³ d²) + 1.75 rho U² (1 - eps) / (eps³ d), eps
the bed's mean fluid fraction between the gauges. Tolerance: within 15 % (the issue's bound) at each of
three superficial velocities over a decade (particle Re 0.03-0.3). Di Felice's law itself sits 5-7 %
below Ergun there at eps = 0.4 (18 (1 - eps) eps^(-chi-1) against 150 (1 - eps)² / eps³); the wall's
looser packing takes a few per cent more.

The fiber plug: the package's fibers (Table 4: 15 mm, 1.6 mm, 10 spheres, each standing for a tenth of
the fiber's volume) at random positions and isotropic orientations in a 40-mm-radius pipe over 60 mm,
cut at the plug's faces and the wall so that the plug is uniform up to them. Reference: Jackson & James
(1986), random 3-D fiber arrays, k / a² = 3 / (20 phi) (-ln phi - 0.931), a the fiber radius, k = mu U /
(-dp/dz) between gauges 15 mm inside the plug. Tolerance: within 30 % (the issue's bound) at solid
fractions 0.10, 0.15, 0.20. Measured there (two seeds): 0.84, 0.93-0.95, 1.00-1.01. Outside that range
(not asserted): 0.69 at 0.05, where the fibers' spacing is a few kernel widths and the deposit is
patchy; 1.31-1.43 at 0.30, beyond the dilute arrays the correlation was derived for.
"""

import numpy as np
import pytest

from fiberdesign import Scene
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


def _fiber_plug(fraction, rng, radius, start, end):
    """Sphere centres of random isotropic fibers filling the pipe between ``start`` and ``end`` at solid
    fraction ``fraction``: centres drawn over the region grown by half a fiber, spheres outside it dropped."""
    fiber = Scene().fiber
    grow = fiber.length / 2
    count = int(fraction * np.pi * (radius + grow) ** 2 * (end - start + 2 * grow) / fiber.volume)
    r = (radius + grow) * np.sqrt(rng.uniform(size=count))
    angle = rng.uniform(0, 2 * np.pi, count)
    centres = np.column_stack([rng.uniform(start - grow, end + grow, count), r * np.cos(angle), r * np.sin(angle)])
    axes = rng.normal(size=(count, 3))
    axes /= np.linalg.norm(axes, axis=1)[:, None]
    along = np.linspace(-(fiber.length - fiber.diameter) / 2, (fiber.length - fiber.diameter) / 2, fiber.spheres)
    points = (centres[:, None, :] + along[None, :, None] * axes[:, None, :]).reshape(-1, 3)
    keep = (np.hypot(points[:, 1], points[:, 2]) < radius) & (points[:, 0] > start) & (points[:, 0] < end)
    return fiber, points[keep]


@pytest.mark.parametrize("fraction", [0.10, 0.15, 0.20])
def test_fiber_plug_permeability_is_jackson_james_within_30_percent(fraction):
    radius, length, start, end, velocity = 0.04, 0.14, 0.04, 0.10, 1e-3
    fiber, points = _fiber_plug(fraction, np.random.default_rng(3), radius, start, end)
    out = fixed_bed(points, fiber.diameter, fiber.volume / fiber.spheres, radius, length, MU, RHO, velocity,
                    radial_cells=20, axial_cells=90)
    sol, grid, eps = out["solution"], out["grid"], out["fluid_fraction"]
    mean_p = (sol.p * grid.volume[0] / grid.volume[0].sum()).sum(axis=1)
    i, j = np.searchsorted(sol.z, start + 0.015), np.searchsorted(sol.z, end - 0.015)
    permeability = MU * velocity * (sol.z[j] - sol.z[i]) / (mean_p[i] - mean_p[j])
    solid = 1 - (eps[i:j] * grid.volume[i:j]).sum() / grid.volume[i:j].sum()
    assert solid == pytest.approx(fraction, rel=0.05)
    a = fiber.diameter / 2
    jackson_james = a**2 * 3 / (20 * solid) * (-np.log(solid) - 0.931)
    assert permeability == pytest.approx(jackson_james, rel=0.30), permeability / jackson_james
