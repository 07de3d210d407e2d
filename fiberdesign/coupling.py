"""Two-way coupling between the spheres and the flow grid: deposition, interpolation, hindered drag.

The flow is axisymmetric on a body-fitted (z, r) grid (``flowfield``), the
spheres are Cartesian with the pipe axis along x (r = sqrt(y² + z²)). Each
sphere p is spread over the cells c near it with weights

    w_pc = V_c exp(-|s_c - s_p|² / (2 sigma²)) / sum_c' (same),   s = (x, r),

a Gaussian in the (axial, radial) half-plane, i.e. a ring around the axis once
averaged over the azimuth, normalised on the grid so that sum_c w_pc = 1
exactly (sigma = ``width`` / 2, ``width`` at least one sphere diameter). Then

    solid fraction    phi_c = sum_p w_pc V_p / V_c,
    momentum source   f_c   = -sum_p w_pc F_p / V_c       (N/m³, axial and radial),

so sum_c phi_c V_c = sum_p V_p and sum_c f_c V_c = -sum_p F_p to round-off
(the azimuthal part of F has no axisymmetric counterpart and cancels around
the ring). Fluid values at a sphere are gathered with the same weights,
u_p = sum_c w_pc u_c (the adjoint of the deposition).

Hindered drag (Di Felice 1994), with the fluid fraction eps at the sphere,
the superficial slip U_s = eps (u - v) and Re = rho d |U_s| / mu:

    F = 3 pi mu d U_s f(Re) eps^(-chi),   chi = 3.7 - 0.65 exp(-(1.5 - log10 Re)² / 2),

f the single-sphere correction of :mod:`fiberdesign.hydrodynamics`. At eps = 1
it is the single-sphere drag. With the pressure-gradient force -V grad p on
each sphere, a bed gives dp/dz = 18 mu U (1 - eps) eps^(-chi-1) / d² at low Re:
802 mu U / d² at eps = 0.4, against Ergun's 150 (1 - eps)² / eps³ = 844.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import InputError


@dataclass(frozen=True)
class CouplingGrid:
    """The flow grid as the coupling sees it: faces, wall radius R(z), cell centres and volumes (nz, nr)."""

    xi_faces: np.ndarray  # (nr + 1,) fractions of the local wall radius
    z_faces: np.ndarray  # (nz + 1,) m, along the pipe (the spheres' x)
    wall: np.ndarray  # (nz,) R at the cell rows, m
    r: np.ndarray  # (nz, nr) cell centres, m
    z: np.ndarray  # (nz, nr)
    volume: np.ndarray  # (nz, nr) ring volumes, m³

    @classmethod
    def build(cls, xi_faces, z_faces, wall_radius) -> "CouplingGrid":
        from flowfield.solver import cell_geometry

        r, z, volume = cell_geometry(xi_faces, z_faces, wall_radius)
        zc = 0.5 * (np.asarray(z_faces)[1:] + np.asarray(z_faces)[:-1])
        return cls(np.asarray(xi_faces, float), np.asarray(z_faces, float),
                   np.array([wall_radius(v) for v in zc]), r, z, volume)

    @property
    def shape(self) -> tuple[int, int]:
        return self.volume.shape


@njit(cache=True)
def _weights(x, r, z_faces, xi_faces, wall, rc, zc, volume, sigma, reach_z, reach_r, rows, cols, vals):
    """Fill (rows, cols, vals) with each point's normalised kernel weights; return how many were written."""
    nz, nr = volume.shape
    k = 0
    for p in range(x.shape[0]):
        i = min(max(np.searchsorted(z_faces, x[p]) - 1, 0), nz - 1)
        xi = r[p] / wall[i]
        j = min(max(np.searchsorted(xi_faces, xi) - 1, 0), nr - 1)
        start, total = k, 0.0
        for a in range(max(0, i - reach_z), min(nz, i + reach_z + 1)):
            for b in range(max(0, j - reach_r), min(nr, j + reach_r + 1)):
                dz, dr = zc[a, b] - x[p], rc[a, b] - r[p]
                w = volume[a, b] * np.exp(-(dz * dz + dr * dr) / (2.0 * sigma * sigma))
                rows[k], cols[k], vals[k] = p, a * nr + b, w
                total += w
                k += 1
        if total > 0.0:
            for m in range(start, k):
                vals[m] /= total
        else:  # far below the kernel's scale: all of it into the point's own cell
            k = start
            rows[k], cols[k], vals[k] = p, i * nr + j, 1.0
            k += 1
    return k


def kernel_weights(grid: CouplingGrid, points: np.ndarray, width: float, diameter: float):
    """Sparse (N, nz * nr) matrix of the weights w_pc; every row sums to 1.

    ``width`` (m) is the kernel's width 2 sigma, at least the sphere ``diameter``; cells out to 3 sigma
    (at least the neighbouring cells) take part.
    """
    import scipy.sparse as sp

    if not (np.isfinite(width) and width >= diameter > 0):
        raise InputError("coupling.kernel_width", f">= the sphere diameter {diameter:.3g} m", float(width))
    points = np.ascontiguousarray(points, dtype=float)
    x, r = points[:, 0].copy(), np.hypot(points[:, 1], points[:, 2])
    sigma = 0.5 * width
    dz = np.min(np.diff(grid.z_faces))
    dr = np.min(np.diff(grid.xi_faces)) * np.min(grid.wall)
    reach_z, reach_r = max(1, int(np.ceil(3 * sigma / dz))), max(1, int(np.ceil(3 * sigma / dr)))
    size = len(x) * (2 * reach_z + 1) * (2 * reach_r + 1)
    rows, cols, vals = np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size)
    k = _weights(x, r, grid.z_faces, grid.xi_faces, grid.wall, grid.r, grid.z, grid.volume, sigma,
                 reach_z, reach_r, rows, cols, vals)
    return sp.csr_matrix((vals[:k], (rows[:k], cols[:k])), shape=(len(x), grid.volume.size))


def axial_radial(points: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """(N, 2) axial and radial components of Cartesian vectors at points (axis along x)."""
    points, vectors = np.asarray(points, float), np.asarray(vectors, float)
    r = np.hypot(points[:, 1], points[:, 2])
    safe = np.where(r > 0, r, 1.0)
    radial = np.where(r > 0, (vectors[:, 1] * points[:, 1] + vectors[:, 2] * points[:, 2]) / safe, 0.0)
    return np.column_stack([vectors[:, 0], radial])


def deposit(grid: CouplingGrid, weights, points, volumes, forces) -> tuple[np.ndarray, np.ndarray]:
    """Solid fraction phi (nz, nr) and the fluid's momentum source f = (f_r, f_z) (2, nz, nr), N/m³, from the
    spheres' volumes (N,) m³ and the hydrodynamic forces on them (N, 3) N: f is minus their reaction."""
    volume = grid.volume.ravel()
    phi = (weights.T @ np.asarray(volumes, float)) / volume
    axial, radial = axial_radial(points, forces).T
    source = np.stack([-(weights.T @ radial) / volume, -(weights.T @ axial) / volume])
    return phi.reshape(grid.shape), source.reshape(2, *grid.shape)


def gather(weights, values: np.ndarray) -> np.ndarray:
    """Kernel average at the spheres of a cell field (nz, nr) or (k, nz, nr): (N,) or (N, k)."""
    values = np.asarray(values, float)
    if values.ndim == 2:
        return weights @ values.ravel()
    return np.column_stack([weights @ v.ravel() for v in values])


def di_felice_exponent(reynolds) -> np.ndarray:
    """chi(Re) = 3.7 - 0.65 exp(-(1.5 - log10 Re)² / 2) (Di Felice 1994), Re of the superficial slip."""
    re = np.maximum(np.asarray(reynolds, float), 1e-12)
    return 3.7 - 0.65 * np.exp(-0.5 * (1.5 - np.log10(re)) ** 2)


def hindered_drag(slip, fluid_fraction, diameter, viscosity, density) -> np.ndarray:
    """Di Felice drag (N, 3), N, on spheres of ``diameter`` (m) with interstitial slip u - v (N, 3) m/s at
    fluid fraction eps (N,): 3 pi mu d U_s f(Re) eps^-chi, U_s = eps (u - v)."""
    slip = np.asarray(slip, float)
    eps = np.asarray(fluid_fraction, float)[:, None]
    superficial = eps * slip
    re = density * diameter * np.linalg.norm(superficial, axis=1) / viscosity
    f = np.where(re <= 1000.0, 1.0 + 0.15 * re**0.687, 0.44 * re / 24.0)
    factor = 3 * np.pi * viscosity * diameter * f * eps[:, 0] ** (-di_felice_exponent(re))
    return factor[:, None] * superficial
