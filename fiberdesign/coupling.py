"""Two-way coupling between the spheres and the flow grid: deposition, interpolation, hindered drag.

The flow is axisymmetric on a body-fitted (z, r) grid (``flowfield``), the
spheres are Cartesian with the pipe axis along x (r = sqrt(y² + z²)). Each
sphere p is spread over the cells c near it by a 3-D Gaussian of standard
deviation sigma = ``width`` / 2 (``width`` at least one sphere diameter)
averaged over the azimuth:

    w_pc = V_c exp(-((x_c - x_p)² + (r_c - r_p)²) / (2 sigma²)) i0e(r_c r_p / sigma²) / sum_c' (same),

i0e(q) = exp(-q) I0(q) (I0 the modified Bessel function), normalised on the
grid so that sum_c w_pc = 1 exactly. Far from the axis it is a Gaussian ring;
near it the Bessel factor keeps a uniform cloud of spheres a uniform solid
fraction (a plain ring Gaussian in r leaves the axis cells short). Then

    solid fraction    phi_c = sum_p w_pc V_p / V_c,
    momentum source   f_c   = -sum_p w_pc F_p / V_c       (N/m³, axial and radial),

so sum_c phi_c V_c = sum_p V_p and sum_c f_c V_c = -sum_p F_p to round-off
(the azimuthal part of F has no axisymmetric counterpart and cancels around
the ring). Fluid values at a sphere are gathered with the same weights,
u_p = sum_c w_pc u_c (the adjoint of the deposition).

Hindered drag (Di Felice 1994), with the fluid fraction eps at the sphere,
the superficial slip U_s = eps (u - v) and Re = rho d ‖U_s‖ / mu:

    F = 3 pi mu d U_s f(Re) eps^(-chi),   chi = 3.7 - 0.65 exp(-(1.5 - log10 Re)² / 2),

f the single-sphere correction (both in :mod:`fiberdesign.drag`). At eps = 1
it is the single-sphere drag. With the pressure-gradient force -V grad p on
each sphere, a bed gives dp/dz = 18 mu U (1 - eps) eps^(-chi-1) / d² at low Re:
802 mu U / d² at eps = 0.4, against Ergun's 150 (1 - eps)² / eps³ = 844.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .drag import drag_coefficient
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
        from fiberdesign.flowfield.solver import cell_geometry

        r, z, volume = cell_geometry(xi_faces, z_faces, wall_radius)
        zc = 0.5 * (np.asarray(z_faces)[1:] + np.asarray(z_faces)[:-1])
        return cls(np.asarray(xi_faces, float), np.asarray(z_faces, float),
                   np.array([wall_radius(v) for v in zc]), r, z, volume)

    @property
    def shape(self) -> tuple[int, int]:
        return self.volume.shape


@njit(cache=True)
def _i0e(q):
    """exp(-q) I0(q) for q >= 0 (Abramowitz & Stegun 9.8.1-9.8.2, relative error < 2e-7)."""
    if q < 3.75:
        t = (q / 3.75) ** 2
        return np.exp(-q) * (1.0 + t * (3.5156229 + t * (3.0899424 + t * (1.2067492 + t * (
            0.2659732 + t * (0.0360768 + t * 0.0045813))))))
    t = 3.75 / q
    return (0.39894228 + t * (0.01328592 + t * (0.00225319 + t * (-0.00157565 + t * (0.00916281 + t * (
        -0.02057706 + t * (0.02635537 + t * (-0.01647633 + t * 0.00392377)))))))) / np.sqrt(q)


@njit(cache=True)
def _weights(x, r, z_faces, xi_faces, wall, rc, zc, volume, sigma, rows, cols, vals):
    """Fill (rows, cols, vals) with each point's normalised kernel weights over the cells within 3 sigma
    (at least its own cell and their neighbours); return how many were written."""
    nz, nr = volume.shape
    k = 0
    reach = 3.0 * sigma
    for p in range(x.shape[0]):
        i = min(max(np.searchsorted(z_faces, x[p]) - 1, 0), nz - 1)
        xi = r[p] / wall[i]
        j = min(max(np.searchsorted(xi_faces, xi) - 1, 0), nr - 1)
        a0 = min(max(np.searchsorted(z_faces, x[p] - reach) - 1, 0), max(i - 1, 0))
        a1 = max(min(np.searchsorted(z_faces, x[p] + reach), nz), min(i + 2, nz))
        narrow = wall[a0:a1].min()
        b0 = min(max(np.searchsorted(xi_faces, (r[p] - reach) / wall[a0:a1].max()) - 1, 0), max(j - 1, 0))
        b1 = max(min(np.searchsorted(xi_faces, (r[p] + reach) / narrow), nr), min(j + 2, nr))
        start, total = k, 0.0
        for a in range(a0, a1):
            for b in range(b0, b1):
                dz, dr = zc[a, b] - x[p], rc[a, b] - r[p]
                w = volume[a, b] * np.exp(-(dz * dz + dr * dr) / (2.0 * sigma * sigma)) * _i0e(
                    rc[a, b] * r[p] / (sigma * sigma))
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
    # room for every point's window: the most rows and radial cells that 6 sigma (or 3 cells) can span
    dz, dxi = np.diff(grid.z_faces), np.diff(grid.xi_faces)
    span_z = 3 + int(np.ceil(6 * sigma / dz.min()))
    span_r = min(len(dxi), 3 + int(np.ceil(6 * sigma / (dxi.min() * grid.wall.min()))))
    size = len(x) * min(span_z, len(dz)) * span_r
    rows, cols, vals = np.empty(size, np.int64), np.empty(size, np.int64), np.empty(size)
    k = _weights(x, r, grid.z_faces, grid.xi_faces, grid.wall, grid.r, grid.z, grid.volume, sigma,
                 rows, cols, vals)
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


def gather_velocity(weights, points, ur, uz) -> np.ndarray:
    """Cartesian fluid velocity (N, 3) at the spheres from the grid's (u_r, u_z) (nz, nr), kernel-averaged."""
    radial, axial = gather(weights, np.stack([ur, uz])).T
    r = np.hypot(points[:, 1], points[:, 2])
    safe = np.where(r > 0, r, 1.0)
    return np.column_stack([axial, radial * points[:, 1] / safe, radial * points[:, 2] / safe])


def drag_coefficients(slip, fluid_fraction, diameter, viscosity, density) -> np.ndarray:
    """b (N,), N s/m, of :func:`fiberdesign.drag.drag_coefficient` for the interstitial slips u - v (N, 3)
    m/s at fluid fractions eps (N,)."""
    speed = np.linalg.norm(np.asarray(slip, float), axis=1)
    return drag_coefficient(viscosity, density, diameter, speed, np.asarray(fluid_fraction, float))


def hindered_drag(slip, fluid_fraction, diameter, viscosity, density) -> np.ndarray:
    """Di Felice drag (N, 3), N, on spheres of ``diameter`` (m) with interstitial slip u - v (N, 3) m/s at
    fluid fraction eps (N,): 3 pi mu d U_s f(Re) eps^-chi, U_s = eps (u - v)."""
    b = drag_coefficients(slip, fluid_fraction, diameter, viscosity, density)
    return b[:, None] * np.asarray(slip, float)


def deposit_drag(grid: CouplingGrid, weights, points, coefficients, velocities) -> tuple[np.ndarray, np.ndarray]:
    """The drag on the fluid, -sum_p w_pc b_p (u_c - v_p) / V_c, split for the flow solver's implicit
    treatment: beta_c = sum_p w_pc b_p / V_c (N s/m⁴; the source -beta u) and the explicit part
    sum_p w_pc b_p v_p / V_c (2, nz, nr) (radial, axial). With u_p gathered by the same weights the fluid
    then receives exactly -sum_p b_p (u_p - v_p), minus the drag on the spheres."""
    volume = grid.volume.ravel()
    b = np.asarray(coefficients, float)
    beta = (weights.T @ b) / volume
    axial, radial = axial_radial(points, velocities).T
    explicit = np.stack([(weights.T @ (b * radial)) / volume, (weights.T @ (b * axial)) / volume])
    return beta.reshape(grid.shape), explicit.reshape(2, *grid.shape)


def fixed_bed(points, diameter: float, sphere_volume: float, radius: float, length: float, viscosity: float,
              density: float, superficial_velocity: float, *, radial_cells: int = 16, axial_cells: int = 80,
              kernel_width: float | None = None, tolerance: float = 1e-6, max_exchanges: int = 50) -> dict:
    """Steady flow through fixed spheres (centres ``points`` (N, 3), axis along x) in a straight pipe of
    ``radius`` and ``length`` (m) at ``superficial_velocity`` (m/s): the two-way exchange repeated
    (gather u and eps, Di Felice coefficients, deposit, re-solve warm-started) until the pressure field
    changes by less than ``tolerance`` (relative). Returns the solution (``fiberdesign.flowfield.solver.RawSolution``),
    the fluid fraction (nz, nr), the force on the spheres (N, 3), the fluid's received force, exchanges."""
    from fiberdesign.flowfield.solver import solve_pipe_flow

    xi_faces = np.linspace(0.0, 1.0, radial_cells + 1)
    z_faces = np.linspace(0.0, length, axial_cells + 1)
    grid = CouplingGrid.build(xi_faces, z_faces, lambda z: radius)
    weights = kernel_weights(grid, points, kernel_width or 2 * diameter, diameter)
    phi, _ = deposit(grid, weights, points, np.full(len(points), sphere_volume), np.zeros((len(points), 3)))
    if phi.max() >= 1:
        raise InputError("fixed_bed.points", "a solid fraction below 1 in every cell", f"max {phi.max():.3g}")
    eps = 1.0 - phi
    eps_p = gather(weights, eps)
    flow_rate = superficial_velocity * np.pi * radius**2
    solution, still = None, np.zeros((len(points), 3))
    for exchange in range(1, max_exchanges + 1):
        if solution is None:
            slip = np.zeros((len(points), 3))
            slip[:, 0] = superficial_velocity / eps_p
        else:
            slip = gather_velocity(weights, points, solution.ur, solution.uz)
        b = drag_coefficients(slip, eps_p, diameter, viscosity, density)
        beta, explicit = deposit_drag(grid, weights, points, b, still)
        previous = solution
        solution = solve_pipe_flow(xi_faces, z_faces, lambda z: radius, viscosity, density, flow_rate,
                                   fluid_fraction=eps, drag_coefficient=beta, momentum_source=explicit,
                                   initial=previous)
        if previous is not None and np.abs(solution.p - previous.p).max() <= tolerance * np.abs(solution.p).max():
            break
    # with the last coefficients: the drag the fluid received
    force = b[:, None] * gather_velocity(weights, points, solution.ur, solution.uz)
    received = -np.array([(grid.volume * beta * solution.uz).sum(), (grid.volume * beta * solution.ur).sum()])
    return {"solution": solution, "fluid_fraction": eps, "grid": grid, "force": force,
            "fluid_force_axial_radial": received, "exchanges": exchange}
