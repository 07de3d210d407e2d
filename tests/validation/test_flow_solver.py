"""The FiPy flow solver against Hagen-Poiseuille (REFERENCES.md).

Reference: fully developed laminar pipe flow, u_z = 2U(1 - r²/R²),
dp/dz = -8 mu U / R², vorticity 4 U r / R². Tolerances: centreline 2U
within 1 %, profile L2 error <= 1 %, axial pressure gradient within 1 %,
outflow = inflow within 0.1 % (the flow-field issue's acceptance bounds).
Stokes flow in a straight pipe, 20 x 100 cells; and the same through the
FlowField's 3D evaluation.
"""

import numpy as np
import pytest

from fiberdesign.flowfield.field import FlowField
from fiberdesign.flowfield.solver import solve_pipe_flow

R, L, MU, RHO, Q = 0.0127, 0.1, 0.06, 923.0, 1.0 / 923.0
U = Q / (np.pi * R * R)


XI, Z = np.linspace(0, 1, 21), np.linspace(0, L, 101)


@pytest.fixture(scope="module")
def pipe():
    sol = solve_pipe_flow(XI, Z, lambda z: R, MU, RHO, Q, inertia=False, tolerance=1e-8)
    sol.r = sol.xi * R
    return sol


@pytest.fixture(scope="module")
def pipe_field(pipe):
    return FlowField(xi=pipe.xi, z=pipe.z, xi_faces=XI, z_faces=Z, ur=pipe.ur, uz=pipe.uz, p=pipe.p,
                     wall=pipe.radius)


def test_stokes_is_one_linear_solve(pipe):
    assert pipe.iterations <= 2 and pipe.residuals[-1] < 1e-10


def test_developed_profile_is_poiseuille(pipe):
    row = int(0.8 * len(pipe.z))
    exact = 2 * U * (1 - (pipe.r / R) ** 2)
    assert pipe.uz[row, 0] / U == pytest.approx(2 * (1 - (pipe.r[0] / R) ** 2), rel=0.01)
    l2 = np.sqrt(np.sum((pipe.uz[row] - exact) ** 2 * pipe.r) / np.sum(exact**2 * pipe.r))
    assert l2 <= 0.01
    assert np.abs(pipe.ur[row]).max() <= 1e-3 * U


def test_pressure_gradient_is_hagen_poiseuille(pipe):
    i, j = int(0.75 * len(pipe.z)), int(0.85 * len(pipe.z))
    gradient = (pipe.p[j, 0] - pipe.p[i, 0]) / (pipe.z[j] - pipe.z[i])
    assert gradient == pytest.approx(-8 * MU * U / R**2, rel=0.01)


def test_mass_balance(pipe):
    assert pipe.inflow == pytest.approx(Q, rel=1e-12)
    assert pipe.outflow == pytest.approx(pipe.inflow, rel=1e-3)


def test_field_in_3d_is_poiseuille(pipe_field):
    """Velocity, pressure gradient and vorticity at Cartesian points, any azimuth."""
    rng = np.random.default_rng(3)
    r = rng.uniform(0, 0.9 * R, 200)
    theta = rng.uniform(0, 2 * np.pi, 200)
    x = rng.uniform(0.7 * L, 0.9 * L, 200)
    pts = np.column_stack([x, r * np.cos(theta), r * np.sin(theta)])
    u, g, w = pipe_field.evaluate(pts)
    scale = 2 * U
    assert np.abs(u[:, 0] - 2 * U * (1 - (r / R) ** 2)).max() <= 0.01 * scale
    assert np.abs(u[:, 1:]).max() <= 1e-3 * scale
    assert np.abs(g[:, 0] / (-8 * MU * U / R**2) - 1).max() <= 0.01
    omega = 4 * U * r / R**2  # omega_theta = -du_x/dr
    expected = np.column_stack([np.zeros_like(r), -omega * np.sin(theta), omega * np.cos(theta)])
    assert np.abs(w - expected).max() <= 0.02 * 4 * U / R


def test_stokes_pressure_drop_converges_at_second_order():
    """The taper and throat of the Table 4 pipe, Stokes flow, body-fitted grids refined by 2.

    Reference: the Richardson extrapolate of the three grids (Roache 1998);
    tolerance: observed order within [1.5, 2.5] and the finest grid within
    0.5 % of the extrapolate.
    """
    from fiberdesign import Geometry
    from fiberdesign.flowfield.grid import GridSpec, grid_faces

    g = Geometry()
    drops = []
    for k in (0.5, 1.0, 2.0):
        xi, z = grid_faces(g, GridSpec().refine(k))
        sol = solve_pipe_flow(xi, z, g.radius_at, MU, RHO, Q, inertia=False)
        assert sol.outflow == pytest.approx(sol.inflow, rel=1e-9)
        w = sol.xi * np.diff(xi)
        drops.append(np.sum(sol.p[0] * w) / np.sum(w))
    f1, f2, f3 = drops
    order = np.log((f1 - f2) / (f2 - f3)) / np.log(2)
    richardson = f3 + (f3 - f2) / (2**order - 1)
    assert 1.5 <= order <= 2.5
    assert abs(f3 / richardson - 1) <= 0.005


def test_volume_averaged_band_conserves_superficial_flux_and_scales_the_gradient():
    """Volume-averaged equations (paper eqs. 5-6) in a straight pipe with a band of fluid fraction eps.

    Reference: in the band, div(eps u) = 0 and eps(-grad p + mu lap u) = 0 with
    eps uniform give Poiseuille flow at the interstitial speed U/eps, so
    dp/dz = -8 mu U / (eps R²). Tolerances: the discrete outflow equals Q
    within 0.1 %; the cell-centre estimate of the superficial flux eps u_z
    through every cross section beyond the inlet within 0.5 % (it is O(h²)
    off across the band's edges, which span 2 cells here); the band's
    gradient within 1 %; eps = 1 reproduces the plain equations to round-off.
    """
    eps_band = 0.6
    z = 0.5 * (Z[1:] + Z[:-1])
    edge = 0.02 * L  # smooth edges, as a deposit through a smoothing kernel has
    band = 0.5 * (np.tanh((z - 0.3 * L) / edge) - np.tanh((z - 0.9 * L) / edge))
    fraction = np.repeat((1 - (1 - eps_band) * band)[:, None], XI.size - 1, axis=1)
    sol = solve_pipe_flow(XI, Z, lambda z: R, MU, RHO, Q, inertia=False, fluid_fraction=fraction)
    r = 0.5 * (XI[1:] + XI[:-1]) * R
    area = np.pi * np.diff((XI * R) ** 2)
    flux = (fraction * sol.uz * area).sum(axis=1)  # cell-centre estimate of the superficial flux
    assert sol.outflow == pytest.approx(Q, rel=1e-3)
    assert np.abs(flux[z > 0.05 * L] / Q - 1).max() <= 5e-3  # beyond the inlet's corner singularity
    i, j, k = np.searchsorted(z, 0.5 * L), np.searchsorted(z, 0.7 * L), np.searchsorted(z, 0.6 * L)
    gradient = (sol.p[j, 0] - sol.p[i, 0]) / (z[j] - z[i])  # > 1.5 R from the band's edges
    assert gradient == pytest.approx(-8 * MU * U / (eps_band * R**2), rel=0.01)
    assert np.abs(sol.uz[k] - 2 * U / eps_band * (1 - (r / R) ** 2)).max() <= 0.01 * 2 * U / eps_band
    plain = solve_pipe_flow(XI, Z, lambda z: R, MU, RHO, Q, inertia=False)
    ones = solve_pipe_flow(XI, Z, lambda z: R, MU, RHO, Q, inertia=False, fluid_fraction=np.ones_like(fraction))
    assert np.abs(ones.p - plain.p).max() <= 1e-9 * np.abs(plain.p).max()
