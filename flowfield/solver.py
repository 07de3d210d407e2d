"""Axisymmetric steady Navier-Stokes in the pipe with a restriction, on FiPy.

The only module of the project that imports ``fipy``.

Equations (r-z, velocity (u_r, u_z), pressure p, viscosity mu, density rho,
fluid fraction eps = 1 - solid fraction; eps = 1 for a clear fluid):

    rho div(u u_r) = -dp/dr + mu (lap u_r - u_r / r²) - a u_r + f_r
    rho div(u u_z) = -dp/dz + mu lap u_z              - a u_z + f_z
    div(u) = 0

with a = mu / K a Brinkman penalty that is large (K tiny) in the cells
outside the wall profile R(z) (weighted by the cell's solid area fraction),
so that the taper and throat need no body-fitted mesh; f a momentum source
(two-way coupling). For the volume-averaged equations of the paper (eqs. 5-6)
the velocity is the superficial one and the drag is a momentum source.

Discretisation: finite volumes on a FiPy ``CylindricalGrid2D`` (x = r, y = z),
all three equations coupled in one sparse matrix and solved directly; inertia
by Picard iterations (face mass fluxes from the previous iterate, upwind);
collocated pressure-velocity coupling stabilised by a Rhie-Chow-type term
tau (lap p - div(face average of grad p)), which vanishes as h² for smooth p.
Boundary fluxes are imposed explicitly (FiPy's own constraint handling of
convection terms averages cell and boundary values): uniform inflow at z = 0,
p = 0 and zero-gradient outflow at the outlet z = L for r < R(L), no slip on
the walls, symmetry on the axis (zero face area). The pressure gradient is
built from face values and the hoop term -p/r, never from ``CellVariable.grad``
(wrong on cylindrical grids, FiPy issue #547).

Status (work in progress of the "Flow field" issue): Stokes flow is validated
against Hagen-Poiseuille (tests/validation/test_flow_solver.py). With inertia
the Picard iterations stall or diverge from a pipe Reynolds number of about
300, because the Rhie-Chow term is lagged; the next step is to assemble that
term implicitly. ``solve_pipe_flow`` is not yet wired into a public API.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

PENALTY_PERMEABILITY = 1e-12  # m², K of a fully solid cell (a = mu / K)


def _direct_solver():
    """FiPy's scipy LU solver with SuperLU's default partial pivoting.

    FiPy's own ``LinearLUSolver`` sets the diagonal pivot threshold to the
    largest diagonal entry, which fails ("exactly singular") on the coupled
    velocity-pressure matrix, whose pressure rows have small diagonals.
    """
    from fipy.solvers.scipy.linearLUSolver import LinearLUSolver
    from scipy.sparse.linalg import splu

    class DirectSolver(LinearLUSolver):
        def _solve_(self, L, x, b):
            x[:] = splu(L.asformat("csc"), permc_spec="COLAMD").solve(b)
            return x

    return DirectSolver()


class FlowSolveError(RuntimeError):
    """The flow solve did not converge; carries its residual history."""

    def __init__(self, message: str, residuals: list[float]):
        self.residuals = residuals
        super().__init__(f"{message}; residual history (first, last 5): {residuals[:1]} ... {residuals[-5:]}")


@dataclass
class RawSolution:
    """Cell-centred fields on the (nz, nr) grid, SI, and how they were obtained."""

    r: np.ndarray  # (nr,) cell centres, m
    z: np.ndarray  # (nz,) cell centres, m
    ur: np.ndarray  # (nz, nr) m/s
    uz: np.ndarray  # (nz, nr) m/s
    p: np.ndarray  # (nz, nr) Pa
    fluid: np.ndarray  # (nz, nr) fluid area fraction of each cell (1 = fluid)
    residuals: list[float] = field(default_factory=list)
    iterations: int = 0
    wall_time: float = 0.0
    inflow: float = 0.0  # m³/s through the inlet
    outflow: float = 0.0  # m³/s through the outlet (discrete fluxes)


def _solid_fraction(r_faces: np.ndarray, z_centres: np.ndarray, wall_radius: Callable) -> np.ndarray:
    """Area fraction (in r) of each cell beyond the wall radius R(z), (nz, nr)."""
    R = np.array([wall_radius(z) for z in z_centres])[:, None]
    lo, hi = r_faces[None, :-1], r_faces[None, 1:]
    return np.clip((hi - R) / (hi - lo), 0.0, 1.0)


def solve_pipe_flow(length: float, pipe_radius: float, wall_radius: Callable[[float], float],
                    outlet_radius: float, viscosity: float, density: float, flow_rate: float,
                    nr: int, nz: int, *, inertia: bool = True, momentum_source=None,
                    initial: RawSolution | None = None, tolerance: float = 1e-9,
                    max_iterations: int = 300, relaxation: float = 0.7) -> RawSolution:
    """Solve for the flow; return cell-centred fields.

    Parameters
    ----------
    length, pipe_radius : float
        Domain 0 <= z <= length, 0 <= r <= pipe_radius, m.
    wall_radius : callable
        R(z), m: the wall; cells beyond it are penalised (solid).
    outlet_radius : float
        Outlet faces at z = length with r < outlet_radius carry the outflow.
    viscosity, density : float
        Pa s, kg/m³.
    flow_rate : float
        Volumetric rate Q, m³/s, imposed as a uniform inflow.
    nr, nz : int
        Cells in r and z.
    inertia : bool
        False solves Stokes flow (one linear solve).
    momentum_source : (2, nz, nr) array, optional
        f_r, f_z, N/m³.
    initial : RawSolution, optional
        Warm start (same grid).
    tolerance : float
        Converged when the relative change of the velocity field between
        Picard iterations falls below it.

    Raises
    ------
    FlowSolveError
        When the iterations do not converge.
    """
    import fipy as fp
    from fipy import CellVariable, FaceVariable, ImplicitSourceTerm
    from fipy import CentralDifferenceConvectionTerm as Central
    from fipy import DiffusionTerm
    from fipy import UpwindConvectionTerm as Upwind

    start = time.perf_counter()
    dr, dz = pipe_radius / nr, length / nz
    mesh = fp.CylindricalGrid2D(nx=nr, ny=nz, dx=dr, dy=dz)
    rc = np.asarray(mesh.cellCenters[0])
    zc = np.asarray(mesh.cellCenters[1])
    volume = np.asarray(mesh.cellVolumes)
    ncell = nr * nz
    r_faces = np.arange(nr + 1) * dr
    z_cells = (np.arange(nz) + 0.5) * dz
    solid = _solid_fraction(r_faces, z_cells, wall_radius).ravel()
    mu, rho = viscosity, density

    face_centres = np.asarray(mesh.faceCenters)
    areas = np.asarray(mesh._faceAreas)
    exterior = np.asarray(mesh.exteriorFaces)
    interior = ~exterior
    normals = np.asarray(mesh.faceNormals)
    face_cells = np.asarray(mesh.faceCellIDs.filled(-1))[0]  # the (only) cell of an exterior face

    inlet = exterior & np.isclose(face_centres[1], 0.0)
    outlet_all = exterior & np.isclose(face_centres[1], length)
    outlet = outlet_all & (face_centres[0] < outlet_radius)
    wall = exterior & np.isclose(face_centres[0], pipe_radius)

    def per_cell(face_mask, values=1.0):
        """Sum over a cell's faces in face_mask of values * area / volume, (ncell,)."""
        out = np.zeros(ncell)
        np.add.at(out, face_cells[face_mask], (np.broadcast_to(values, areas.shape) * areas)[face_mask])
        return out / volume

    inlet_area = per_cell(inlet)  # A/V of the inlet face of each cell
    outlet_area = per_cell(outlet)
    wall_area = per_cell(wall)
    U_in = flow_rate / (np.pi * pipe_radius**2)

    ur = CellVariable(mesh=mesh, name="u_r")
    uz = CellVariable(mesh=mesh, name="u_z")
    p = CellVariable(mesh=mesh, name="p")
    if initial is not None:
        ur.value, uz.value, p.value = initial.ur.ravel(), initial.uz.ravel(), initial.p.ravel()
    else:
        uz.value = U_in * (1 - solid)
    # no slip on the pipe wall r = R and on the inlet for u_r; inflow and outflow are imposed below
    ur.constrain(0.0, wall | inlet | (outlet_all & ~outlet))
    uz.constrain(0.0, wall | (outlet_all & ~outlet))
    uz.constrain(U_in, inlet)

    e_r = FaceVariable(mesh=mesh, rank=1, value=np.vstack([interior * 1.0, np.zeros_like(areas)]))
    e_z = FaceVariable(mesh=mesh, rank=1, value=np.vstack([np.zeros_like(areas), interior * 1.0]))
    penalty = CellVariable(mesh=mesh, value=mu / PENALTY_PERMEABILITY * solid)
    hoop = CellVariable(mesh=mesh, value=mu / rc**2)
    inv_r = CellVariable(mesh=mesh, value=1.0 / rc)

    # pressure gradient from face values: interior faces by the central term; boundary faces
    # take the cell value (zero normal gradient) except the outlet, where p = 0
    dpdr_boundary = CellVariable(mesh=mesh, value=wall_area)  # n_r = +1 on the pipe wall
    dpdz_boundary = CellVariable(mesh=mesh, value=per_cell(outlet_all & ~outlet) - inlet_area)  # n_z = -1 inlet

    source_r = CellVariable(mesh=mesh, value=0.0)
    source_z = CellVariable(mesh=mesh, value=0.0)
    if momentum_source is not None:
        source_r.value = np.asarray(momentum_source[0]).ravel()
        source_z.value = np.asarray(momentum_source[1]).ravel()

    h2 = dr * dz
    mass_flux = FaceVariable(mesh=mesh, rank=1, value=0.0)  # rho u at faces (interior), for inertia
    outflow_momentum = CellVariable(mesh=mesh, value=0.0)  # rho u_z A / V on outlet cells
    flux_divergence = CellVariable(mesh=mesh, value=0.0)  # discrete div(rho u), boundary fluxes included
    stab = CellVariable(mesh=mesh, value=0.0)
    tau_face = FaceVariable(mesh=mesh, value=0.25 * h2 / mu)

    def momentum(var, component):
        dpd = (Central(e_r, var=p) - ImplicitSourceTerm(inv_r, var=p) + ImplicitSourceTerm(dpdr_boundary, var=p)
               if component == 0 else Central(e_z, var=p) + ImplicitSourceTerm(dpdz_boundary, var=p))
        eq = DiffusionTerm(mu, var=var) - dpd - ImplicitSourceTerm(penalty, var=var)
        eq = eq + (source_r if component == 0 else source_z)
        if component == 0:
            eq = eq - ImplicitSourceTerm(hoop, var=var)
        if inertia:
            # convective form rho u . grad(u): the divergence of the (not exactly solenoidal)
            # face fluxes is taken out, which keeps the Picard iterations stable
            eq = (eq - Upwind(mass_flux, var=var) - ImplicitSourceTerm(outflow_momentum, var=var)
                  + ImplicitSourceTerm(flux_divergence, var=var))
        return eq

    inflow_source = CellVariable(mesh=mesh, value=U_in * inlet_area)
    outflow_sink = CellVariable(mesh=mesh, value=outlet_area)
    continuity = (Central(e_r, var=ur) + Central(e_z, var=uz) + ImplicitSourceTerm(outflow_sink, var=uz)
                  - inflow_source - DiffusionTerm(tau_face, var=p) + stab)
    # inflow momentum rho U² A / V enters the z equation of inlet cells as a source
    inflow_momentum = CellVariable(mesh=mesh, value=(rho * U_in * U_in * inlet_area) if inertia else 0.0)
    eq_z = momentum(uz, 1) + inflow_momentum
    system = (momentum(ur, 0) == 0) & (eq_z == 0) & (continuity == 0)
    solver = _direct_solver()

    residuals: list[float] = []
    for iteration in range(1, max_iterations + 1):
        # explicit half of the stabilisation: tau div(face average of the cell pressure gradient)
        grad_r = np.asarray((p.faceValue * [[1.0], [0.0]]).divergence) - p.value / rc
        grad_z = np.asarray((p.faceValue * [[0.0], [1.0]]).divergence)
        g = np.vstack([CellVariable(mesh=mesh, value=grad_r).arithmeticFaceValue.value,
                       CellVariable(mesh=mesh, value=grad_z).arithmeticFaceValue.value])
        g[:, exterior] = np.asarray(p.faceGrad)[:, exterior]
        stab.value = np.asarray((FaceVariable(mesh=mesh, rank=1, value=g) * tau_face).divergence)
        if inertia:
            u_face = np.vstack([ur.arithmeticFaceValue.value, uz.arithmeticFaceValue.value])
            mass_flux.value = rho * u_face * interior
            outflow_momentum.value = rho * np.maximum(uz.value, 0.0) * outlet_area
            flux_divergence.value = (np.asarray(mass_flux.divergence) + outflow_momentum.value
                                     - rho * U_in * inlet_area)
            speed = np.sqrt(u_face[0] ** 2 + u_face[1] ** 2)
            tau_face.value = 1.0 / (rho * speed / np.sqrt(h2) + 4 * mu / h2)
        old = np.concatenate([ur.value, uz.value]).copy()
        system.sweep(solver=solver)
        new = np.concatenate([ur.value, uz.value])
        change = float(np.linalg.norm(new - old) / max(np.linalg.norm(new), 1e-300))
        residuals.append(change)
        if change < tolerance:
            break
        if inertia and relaxation < 1.0:
            blend = relaxation * new + (1 - relaxation) * old
            ur.value, uz.value = blend[:ncell], blend[ncell:]
        if not np.all(np.isfinite(new)):
            raise FlowSolveError("the flow solve produced non-finite values", residuals)
    else:
        raise FlowSolveError(f"no convergence to {tolerance:g} in {max_iterations} iterations", residuals)

    shape = (nz, nr)
    outflow = float(np.sum((uz.value * outlet_area * volume)[outlet_area > 0])) * 2 * np.pi
    inflow = float(np.sum(U_in * inlet_area * volume)) * 2 * np.pi
    return RawSolution(r=rc[:nr].copy(), z=zc[::nr].copy(), ur=ur.value.reshape(shape).copy(),
                       uz=uz.value.reshape(shape).copy(), p=p.value.reshape(shape).copy(),
                       fluid=(1 - solid).reshape(shape), residuals=residuals, iterations=iteration,
                       wall_time=time.perf_counter() - start, inflow=inflow, outflow=outflow)
