"""The FiPy flow core against Hagen-Poiseuille (REFERENCES.md).

Reference: fully developed laminar pipe flow, u_z = 2U(1 - r²/R²),
dp/dz = -8 mu U / R². Tolerances: centreline 2U within 1 %, profile L2
error <= 1 %, axial pressure gradient within 1 %, outflow = inflow within
0.1 % (the flow-field issue's acceptance bounds). Stokes flow (no inertia).
"""

import numpy as np
import pytest

from flowfield.solver import solve_pipe_flow

R, L, MU, RHO, Q = 0.0127, 0.1, 0.06, 923.0, 1.0 / 923.0


@pytest.fixture(scope="module")
def pipe():
    return solve_pipe_flow(L, R, lambda z: R, R, MU, RHO, Q, nr=20, nz=100, inertia=False, tolerance=1e-8)


def test_developed_profile_is_poiseuille(pipe):
    U = Q / (np.pi * R * R)
    row = int(0.8 * len(pipe.z))
    exact = 2 * U * (1 - (pipe.r / R) ** 2)
    assert pipe.uz[row, 0] / U == pytest.approx(2 * (1 - (pipe.r[0] / R) ** 2), rel=0.01)
    l2 = np.sqrt(np.sum((pipe.uz[row] - exact) ** 2 * pipe.r) / np.sum(exact**2 * pipe.r))
    assert l2 <= 0.01
    assert np.abs(pipe.ur[row]).max() <= 1e-3 * U


def test_pressure_gradient_is_hagen_poiseuille(pipe):
    U = Q / (np.pi * R * R)
    i, j = int(0.75 * len(pipe.z)), int(0.85 * len(pipe.z))
    gradient = (pipe.p[j, 0] - pipe.p[i, 0]) / (pipe.z[j] - pipe.z[i])
    assert gradient == pytest.approx(-8 * MU * U / R**2, rel=0.01)


def test_mass_balance(pipe):
    assert pipe.inflow == pytest.approx(Q, rel=1e-12)
    assert pipe.outflow == pytest.approx(pipe.inflow, rel=1e-3)


def test_penalised_cells_carry_no_flow():
    """A restriction by Brinkman penalty: the solid cells are at rest, mass still balances."""
    def wall(z):
        return R if z < 0.05 else R / 2

    sol = solve_pipe_flow(L, R, wall, R / 2, MU, RHO, Q, nr=16, nz=60, inertia=False, tolerance=1e-8)
    solid = sol.fluid < 1e-9
    U = Q / (np.pi * R * R)
    assert np.abs(sol.uz[solid]).max() <= 1e-4 * U  # Darcy leakage ~ K grad p / mu
    assert sol.outflow == pytest.approx(sol.inflow, rel=1e-3)
    assert sol.p[0, 0] > sol.p[-1, 0]
