"""The compiled sampler against an independent interpolation (scipy), on a synthetic field.

Reference: scipy.interpolate.RegularGridInterpolator (linear) on the node
grid, at xi = r / R(x) with R linear between nodes; tolerance 1e-12 relative
(the two differ by round-off only).
"""

import numpy as np
import pytest
from scipy.interpolate import RegularGridInterpolator

from fiberdesign.flowfield.field import FlowField


@pytest.fixture(scope="module")
def field():
    rng = np.random.default_rng(7)
    nz, nr = 23, 9
    z_faces = np.cumsum(np.r_[0.0, rng.uniform(0.5, 2.0, nz)]) * 1e-3
    xi_faces = np.cumsum(np.r_[0.0, rng.uniform(0.5, 2.0, nr)])
    xi_faces /= xi_faces[-1]
    z, xi = 0.5 * (z_faces[1:] + z_faces[:-1]), 0.5 * (xi_faces[1:] + xi_faces[:-1])
    wall = 0.01 - 0.3 * z  # a taper
    Z, X = np.meshgrid(z, xi, indexing="ij")
    return FlowField(xi=xi, z=z, xi_faces=xi_faces, z_faces=z_faces, ur=np.sin(300 * Z) * X,
                     uz=1 + X**2 + Z, p=np.cos(200 * Z) + X, wall=wall)


def test_sampler_matches_scipy_interpolation(field):
    rng = np.random.default_rng(1)
    n = 5000
    x = rng.uniform(field.z_faces[0], field.z_faces[-1], n)
    R = np.interp(x, field._zn, field._wall_z)
    r = R * np.sqrt(rng.uniform(0, 1, n))
    theta = rng.uniform(0, 2 * np.pi, n)
    pts = np.column_stack([x, r * np.cos(theta), r * np.sin(theta)])
    u, g, w = field.evaluate(pts)
    ref = [RegularGridInterpolator((field._zn, field._xn), field._nodes[..., k])(np.column_stack([x, r / R]))
           for k in range(5)]
    c, s = np.cos(theta), np.sin(theta)
    expected = {
        "u": np.column_stack([ref[1], ref[0] * c, ref[0] * s]),
        "grad p": np.column_stack([ref[3], ref[2] * c, ref[2] * s]),
        "vorticity": np.column_stack([0 * x, -ref[4] * s, ref[4] * c]),
    }
    for name, got in zip(expected, (u, g, w)):
        scale = np.abs(expected[name]).max()
        assert np.abs(got - expected[name]).max() <= 1e-12 * scale, name


def test_sampler_is_zero_outside_and_rejects_bad_shapes(field):
    R0 = field._wall_z[1]
    outside = np.array([[-1e-3, 0, 0], [field.z_faces[-1] + 1e-3, 0, 0], [field.z[1], 1.01 * R0, 0.0]])
    for values in field.evaluate(outside):
        assert np.all(values == 0.0)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        field.evaluate(np.zeros((4, 2)))


def test_cell_values_match_scipy_interpolation_and_take_the_outside_value(field):
    """A cell scalar (a fluid fraction) is sampled on the same nodes as the flow: boundary nodes copy the
    nearest cells; reference scipy's linear interpolation, 1e-12 relative; beyond the fluid: ``outside``."""
    values = 0.5 + 0.4 * np.sin(np.add.outer(40 * field.z, 3 * field.xi))
    sampler = field.cell_values(values, outside=1.0)
    rng = np.random.default_rng(3)
    x = rng.uniform(field.z_faces[0], field.z_faces[-1], 2000)
    R = np.interp(x, field._zn, field._wall_z)
    r = R * np.sqrt(rng.uniform(0, 1, len(x)))
    pts = np.column_stack([x, r, np.zeros_like(x)])
    padded = np.pad(values, 1, mode="edge")
    ref = RegularGridInterpolator((field._zn, field._xn), padded)(np.column_stack([x, r / R]))
    assert np.abs(sampler.at(pts) - ref).max() <= 1e-12
    beyond = np.array([[-1e-3, 0, 0], [field.z_faces[-1] + 1e-3, 0, 0], [field.z[1], 1.01 * field.wall[1], 0.0]])
    assert np.all(sampler.at(beyond) == 1.0)
    with pytest.raises(ValueError, match="shape"):
        field.cell_values(values[:, :-1])
