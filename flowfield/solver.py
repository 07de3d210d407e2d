"""Axisymmetric steady Navier-Stokes in the pipe with a restriction, on FiPy.

The only module of the project that imports ``fipy``.

Equations (r-z, velocity (u_r, u_z), pressure p, viscosity mu, density rho):

    rho div(u u_r) = -dp/dr + mu (lap u_r - u_r / r²) + f_r
    rho div(u u_z) = -dp/dz + mu lap u_z              + f_z
    div(u) = 0

with f a momentum source (two-way coupling).

Discretisation: finite volumes on a body-fitted axisymmetric FiPy mesh (x = r,
y = z): a structured (xi, z) grid with vertices at r = xi R(z), so the taper
and the throat walls are mesh faces; face areas and cell volumes carry r as in
FiPy's ``CylindricalGrid2D``. The three equations are coupled in one sparse
matrix and solved directly. Convection by central differences (implicit) or,
as a fallback, upwind plus a deferred central correction; Picard iterations
(under-relaxed) until the change falls below ``newton_switch``, then Newton's
linearisation. Collocated pressure-velocity coupling is stabilised by a
Rhie-Chow-type term tau (lap p - div(face average of grad p)), which vanishes
as h² for smooth p; both halves are implicit (the wide one is assembled with
scipy and added to FiPy's matrix), so Stokes flow is one linear solve.
Boundary fluxes are imposed explicitly (FiPy's own constraint handling of
convection terms averages cell and boundary values): uniform inflow at z = 0,
p = 0 and zero-gradient outflow at the outlet z = L, no slip on the wall,
symmetry on the axis (zero face area). The pressure gradient is built from
face values and the hoop term -p/r, never from ``CellVariable.grad`` (wrong on
cylindrical grids, FiPy issue #547).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np



def _fitted_mesh(xi_faces: np.ndarray, z_faces: np.ndarray, wall_radius: Callable):
    """An axisymmetric FiPy mesh whose vertices sit at r = xi R(z) (body-fitted to the wall).

    Built from a structured (xi, z) grid whose vertices are moved; face areas
    and cell volumes carry the factor r as in FiPy's CylindricalGrid2D
    (Pappus: a cell's volume per radian is its area times its centroid radius).
    """
    import fipy as fp
    from fipy.meshes.mesh2D import Mesh2D

    base = fp.Grid2D(dx=np.diff(xi_faces), dy=np.diff(z_faces))  # non-uniform when given arrays
    xy = np.array(base.vertexCoords)
    xy[0] = xy[0] * np.vectorize(wall_radius)(xy[1])

    class AxisymmetricMesh2D(Mesh2D):
        def __init__(self):
            super().__init__(vertexCoords=xy, faceVertexIDs=base.faceVertexIDs, cellFaceIDs=base.cellFaceIDs)
            self._faceAreas = self._faceAreas * np.asarray(self.faceCenters[0])
            self._scaledFaceAreas = self._scale["area"] * self._faceAreas
            self._areaProjections = self.faceNormals * self._faceAreas
            self._orientedAreaProjections = self._calcOrientedAreaProjections()
            self._faceAspectRatios = self._calcFaceAspectRatios()
            self._cellAreas = self._calcCellAreas()
            self._cellNormals = self._calcCellNormals()

        def _calcCellVolumes(self):
            return super()._calcCellVolumes() * self._calcCellCenters()[0]

    return AxisymmetricMesh2D()


def _direct_solver(extra):
    """A FiPy solver that adds ``extra()`` (a scipy sparse matrix) to the assembled
    coupled matrix and solves it with SuperLU (default partial pivoting).

    FiPy assembles the coupled matrix row by row in its own convention (each
    row is the cell integral of the equation's terms); the Rhie-Chow operator
    needs a wider stencil than FiPy's terms provide, so it is added here.
    FiPy's ``LinearLUSolver`` would also fail on this matrix: it sets the
    diagonal pivot threshold to the largest diagonal entry.
    """
    from fipy.solvers.scipy.linearLUSolver import LinearLUSolver
    from scipy.sparse.linalg import splu

    class DirectSolver(LinearLUSolver):
        def _solve_(self, L, x, b):
            x[:] = splu((L + extra()).tocsc(), permc_spec="COLAMD").solve(b)
            return x

    return DirectSolver()


def _rhie_chow_operator(mesh, rc, ncell, exterior, outlet):
    """Sparse pieces of V tau div(face average of grad p) on interior faces.

    Returns (C, B, interior_faces): the term is C diag(tau_f) B p, with B p
    the face-normal component of the face-averaged cell gradient times the
    face area, and C the +1/-1 incidence of faces on their two cells. The
    cell gradient is Gauss's: (1/V) sum_f p_f n_f A_f, with p_f the face mean
    on interior faces, the cell value on walls and inlet (zero normal
    gradient), 0 on the outlet, and the hoop term -p/r in the radial part.
    """
    import scipy.sparse as sp

    ids = np.asarray(mesh.faceCellIDs.filled(-1))
    areas = np.asarray(mesh._faceAreas)
    normals = np.asarray(mesh.faceNormals)
    volume = np.asarray(mesh.cellVolumes)
    nface = areas.size
    first, second = ids[0], ids[1]
    interior = ~exterior
    # face value operator P (nface x ncell)
    rows, cols, vals = [], [], []
    f_in = np.nonzero(interior)[0]
    rows += [f_in, f_in]
    cols += [first[f_in], second[f_in]]
    vals += [np.full(f_in.size, 0.5), np.full(f_in.size, 0.5)]
    f_zero_gradient = np.nonzero(exterior & ~outlet)[0]
    rows.append(f_zero_gradient)
    cols.append(first[f_zero_gradient])
    vals.append(np.ones(f_zero_gradient.size))
    P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(nface, ncell))
    # Gauss sums: S_k (ncell x nface) with entries n_k A / V for the cell on each side
    def gauss(k):
        r1 = first
        v1 = normals[k] * areas / volume[first]
        f2 = np.nonzero(second >= 0)[0]
        v2 = -normals[k, f2] * areas[f2] / volume[second[f2]]
        return sp.csr_matrix((np.concatenate([v1, v2]), (np.concatenate([r1, second[f2]]),
                              np.concatenate([np.arange(nface), f2]))), shape=(ncell, nface))
    G_r = gauss(0) @ P - sp.diags(1.0 / rc)
    G_z = gauss(1) @ P
    # face average of the cell gradient, normal component, times area, on interior faces
    avg = sp.csr_matrix((np.full(2 * f_in.size, 0.5), (np.tile(np.arange(f_in.size), 2),
                         np.concatenate([first[f_in], second[f_in]]))), shape=(f_in.size, ncell))
    B = (sp.diags(normals[0, f_in] * areas[f_in]) @ avg @ G_r
         + sp.diags(normals[1, f_in] * areas[f_in]) @ avg @ G_z)
    C = sp.csr_matrix((np.concatenate([np.ones(f_in.size), -np.ones(f_in.size)]),
                       (np.concatenate([first[f_in], second[f_in]]), np.tile(np.arange(f_in.size), 2))),
                      shape=(ncell, f_in.size))
    return C.tocsr(), B.tocsr(), f_in


class FlowSolveError(RuntimeError):
    """The flow solve did not converge; carries its residual history."""

    def __init__(self, message: str, residuals: list[float]):
        self.residuals = residuals
        super().__init__(f"{message}; residual history (first, last 5): {residuals[:1]} ... {residuals[-5:]}")


@dataclass
class RawSolution:
    """Cell-centred fields on the (nz, nr) grid, SI, and how they were obtained."""

    xi: np.ndarray  # (nr,) cell centres as fractions of the local wall radius
    z: np.ndarray  # (nz,) cell centres, m
    radius: np.ndarray  # (nz,) wall radius R(z) at the cell centres, m
    ur: np.ndarray  # (nz, nr) m/s
    uz: np.ndarray  # (nz, nr) m/s
    p: np.ndarray  # (nz, nr) Pa
    residuals: list[float] = field(default_factory=list)
    iterations: int = 0
    wall_time: float = 0.0
    inflow: float = 0.0  # m³/s through the inlet
    outflow: float = 0.0  # m³/s through the outlet (discrete fluxes)
    scheme: str = "central"  # convection scheme


def solve_pipe_flow(xi_faces: np.ndarray, z_faces: np.ndarray, wall_radius: Callable[[float], float],
                    viscosity: float, density: float, flow_rate: float,
                    *, inertia: bool = True, momentum_source=None,
                    initial: RawSolution | None = None, tolerance: float = 1e-9,
                    max_iterations: int = 300, relaxation: float = 0.7,
                    central_weight: float = 1.0, newton_switch: float = 1e-2) -> RawSolution:
    """Solve for the flow; return cell-centred fields.

    Parameters
    ----------
    xi_faces : array
        Cell faces across the pipe as fractions of the local wall radius,
        from 0 (axis) to 1 (wall); cells may be graded.
    z_faces : array
        Cell faces along the pipe from the inlet (0) to the outlet, m.
    wall_radius : callable
        R(z), m.
    viscosity, density : float
        Pa s, kg/m³.
    flow_rate : float
        Volumetric rate Q, m³/s, imposed as a uniform inflow.
    inertia : bool
        False solves Stokes flow (one linear solve).
    momentum_source : (2, nz, nr) array, optional
        f_r, f_z, N/m³.
    initial : RawSolution, optional
        Warm start (same grid).
    central_weight : float
        1 (default): implicit central differences for convection. Below 1:
        deferred correction, implicit first-order upwind plus ``central_weight``
        times (central - upwind) from the previous iterate (0 is pure upwind,
        whose numerical viscosity U h / 2 far exceeds mu / rho in the throat).
    newton_switch : float
        Picard iterations (under-relaxed by ``relaxation``) until the change
        falls below this, then Newton's linearisation of the convection.
    tolerance : float
        Converged when the relative change of the velocity field between
        iterations (Picard or Newton) falls below it.

    Raises
    ------
    FlowSolveError
        When the iterations do not converge.
    """
    from fipy import CellVariable, FaceVariable
    from fipy import CentralDifferenceConvectionTerm as Central
    from fipy import DiffusionTerm
    from fipy import UpwindConvectionTerm as Upwind

    start = time.perf_counter()
    xi_faces, z_faces = np.asarray(xi_faces, float), np.asarray(z_faces, float)
    nr, nz = xi_faces.size - 1, z_faces.size - 1
    length = z_faces[-1]
    mesh = _fitted_mesh(xi_faces, z_faces, wall_radius)
    ids = np.asarray(mesh.faceCellIDs.filled(-1))
    rc = np.asarray(mesh.cellCenters[0])
    zc = np.asarray(mesh.cellCenters[1])
    volume = np.asarray(mesh.cellVolumes)
    ncell = nr * nz
    mu, rho = viscosity, density

    face_centres = np.asarray(mesh.faceCenters)
    areas = np.asarray(mesh._faceAreas)
    exterior = np.asarray(mesh.exteriorFaces)
    interior = ~exterior
    normals = np.asarray(mesh.faceNormals)
    face_cells = ids[0]  # the (only) cell of an exterior face

    inlet = exterior & np.isclose(face_centres[1], 0.0)
    outlet = exterior & np.isclose(face_centres[1], length)
    axis = exterior & np.isclose(face_centres[0], 0.0)
    wall = exterior & ~inlet & ~outlet & ~axis

    def per_cell(face_mask, values=1.0):
        """Sum over a cell's faces in face_mask of values * area / volume, (ncell,)."""
        out = np.zeros(ncell)
        np.add.at(out, face_cells[face_mask], (np.broadcast_to(values, areas.shape) * areas)[face_mask])
        return out / volume

    inlet_area = per_cell(inlet)  # A/V of the inlet face of each cell, 1/m
    outlet_area = per_cell(outlet)
    wall_r = per_cell(wall, normals[0])  # sum of n_r A / V over a cell's wall faces
    wall_z = per_cell(wall, normals[1])
    U_in = flow_rate / (np.pi * wall_radius(0.0) ** 2)

    ur = CellVariable(mesh=mesh, name="u_r")
    uz = CellVariable(mesh=mesh, name="u_z")
    p = CellVariable(mesh=mesh, name="p")
    if initial is not None:
        ur.value, uz.value, p.value = initial.ur.ravel(), initial.uz.ravel(), initial.p.ravel()
    else:
        uz.value = flow_rate / (np.pi * np.vectorize(wall_radius)(zc) ** 2)  # plug flow at the local area
    # no slip on the wall r = R(z), no radial inflow; inflow and outflow fluxes are imposed below
    ur.constrain(0.0, wall | inlet)
    uz.constrain(0.0, wall)
    uz.constrain(U_in, inlet)

    e_r = FaceVariable(mesh=mesh, rank=1, value=np.vstack([interior * 1.0, np.zeros_like(areas)]))
    e_z = FaceVariable(mesh=mesh, rank=1, value=np.vstack([np.zeros_like(areas), interior * 1.0]))
    source_r = CellVariable(mesh=mesh, value=0.0)
    source_z = CellVariable(mesh=mesh, value=0.0)
    if momentum_source is not None:
        source_r.value = np.asarray(momentum_source[0]).ravel()
        source_z.value = np.asarray(momentum_source[1]).ravel()

    # squared length scale of each face: the mean cell area of its two cells
    cell_area = volume / rc  # planar (r-z) area of each cell
    h2 = 0.5 * (cell_area[ids[0]] + np.where(ids[1] >= 0, cell_area[ids[1]], cell_area[ids[0]]))
    mass_flux = FaceVariable(mesh=mesh, rank=1, value=0.0)  # rho u at faces (interior), for inertia
    tau_face = FaceVariable(mesh=mesh, value=0.25 * h2 / mu)

    # FiPy's terms: diffusion, the interior-face parts of the pressure gradient and of the
    # divergence, upwind convection, constant sources. Pressure gradient dp/dx_k on a cell is
    # (1/V) sum_f p_f n_k A_f (- p/r for k = r); FiPy's central term gives the interior faces.
    eq_r = DiffusionTerm(mu, var=ur) - Central(e_r, var=p) + source_r
    eq_z = DiffusionTerm(mu, var=uz) - Central(e_z, var=p) + source_z
    newton_r = CellVariable(mesh=mesh, value=0.0)  # + rho (u* . grad) u*: Newton's right-hand side
    newton_z = CellVariable(mesh=mesh, value=0.0)
    correction_r = CellVariable(mesh=mesh, value=0.0)  # deferred correction, upwind -> central
    correction_z = CellVariable(mesh=mesh, value=0.0)
    if inertia:
        convection = Central if central_weight == 1.0 else Upwind
        eq_r = eq_r - convection(mass_flux, var=ur) + correction_r + newton_r
        eq_z = eq_z + correction_z + newton_z
        # inflow momentum rho U² A / V enters the z equation of inlet cells
        eq_z = eq_z - convection(mass_flux, var=uz) + CellVariable(mesh=mesh, value=rho * U_in**2 * inlet_area)
    inflow_source = CellVariable(mesh=mesh, value=U_in * inlet_area)
    continuity = Central(e_r, var=ur) + Central(e_z, var=uz) - inflow_source - DiffusionTerm(tau_face, var=p)
    system = (eq_r == 0) & (eq_z == 0) & (continuity == 0)

    # Terms linear in the unknowns with a cell-diagonal stencil are assembled here, not with
    # FiPy's ImplicitSourceTerm: FiPy makes that term explicit (lagged) whenever its sign does
    # not match the diagonal's, which would turn the coupled solve into an iteration.
    # Row convention (FiPy's): each row is the cell integral of the equation's left side.
    import scipy.sparse as sp

    C, B, interior_faces = _rhie_chow_operator(mesh, rc, ncell, exterior, outlet)
    n3 = 3 * ncell
    I_r, I_z, I_p = 0, ncell, 2 * ncell  # unknowns (u_r, u_z, p); equations (r, z, continuity)
    cells = np.arange(ncell)
    static = {
        # -mu u_r / r² (hoop term of the vector Laplacian)
        (I_r, I_r): -(mu / rc**2) * volume,
        # -dp/dr: wall faces (p_f = p_P) and the hoop term +p/r
        (I_r, I_p): -(wall_r - 1.0 / rc) * volume,
        # -dp/dz: wall faces and inlet (p_f = p_P, n_z = -1)
        (I_z, I_p): -(wall_z - inlet_area) * volume,
        # outflow u_z A through the outlet
        (I_p, I_z): outlet_area * volume,
    }
    inertial = {"outflow": np.zeros(ncell), "divergence": np.zeros(ncell), "newton": None}

    def gradient(var):
        """Cell gradient (d/dr, d/dz) by Gauss from FiPy face values (constraints honoured)."""
        face = var.faceValue
        return (np.asarray((face * [[1.0], [0.0]]).divergence) - var.value / rc,
                np.asarray((face * [[0.0], [1.0]]).divergence))

    def block(row, col, diagonal):
        return sp.csr_matrix((diagonal, (cells + row, cells + col)), shape=(n3, n3))

    static_matrix = sum(block(r0, c0, d) for (r0, c0), d in static.items())

    def extra():
        rhie_chow = (C @ sp.diags(np.asarray(tau_face)[interior_faces]) @ B).tocoo()
        total = static_matrix + sp.csr_matrix((rhie_chow.data, (rhie_chow.row + I_p, rhie_chow.col + I_p)),
                                              shape=(n3, n3))
        if inertia:
            # outflow of momentum -rho u_z u A / V, and + u div(rho u) (convective form: the
            # face fluxes are not exactly solenoidal; removing their divergence keeps Picard stable)
            d = (-inertial["outflow"] + inertial["divergence"]) * volume
            total = total + block(I_r, I_r, d) + block(I_z, I_z, d)
            if inertial["newton"] is not None:
                # Newton part of the convection: -rho (u . grad) u*, u* the current iterate
                (drr, drz), (dzr, dzz) = inertial["newton"]
                total = (total + block(I_r, I_r, -rho * drr * volume) + block(I_r, I_z, -rho * drz * volume)
                         + block(I_z, I_r, -rho * dzr * volume) + block(I_z, I_z, -rho * dzz * volume))
        return total

    solver = _direct_solver(extra)

    residuals: list[float] = []
    for iteration in range(1, max_iterations + 1):
        if inertia:
            u_face = np.vstack([ur.arithmeticFaceValue.value, uz.arithmeticFaceValue.value])
            mass_flux.value = rho * u_face * interior
            inertial["outflow"] = rho * np.maximum(uz.value, 0.0) * outlet_area
            inertial["divergence"] = (np.asarray(mass_flux.divergence) + inertial["outflow"]
                                      - rho * U_in * inlet_area)
            flux = (mass_flux.value * normals).sum(axis=0) * areas  # kg/s through each face, first -> second
            inner = np.nonzero(interior)[0]
            a, b = ids[0, inner], ids[1, inner]
            for var, correction in ((ur, correction_r), (uz, correction_z)) if 0 < central_weight < 1 else ():
                values = var.value
                upwind_value = np.where(flux[inner] >= 0, values[a], values[b])
                excess = flux[inner] * (0.5 * (values[a] + values[b]) - upwind_value)
                net = np.zeros(ncell)
                np.add.at(net, a, excess)
                np.add.at(net, b, -excess)
                correction.value = -central_weight * net / volume  # -(div_central - div_upwind)
            if (residuals and residuals[-1] < newton_switch) or initial is not None:  # a warm start is close
                g_r, g_z = gradient(ur), gradient(uz)
                inertial["newton"] = (g_r, g_z)
                newton_r.value = rho * (ur.value * g_r[0] + uz.value * g_r[1])
                newton_z.value = rho * (ur.value * g_z[0] + uz.value * g_z[1])
            speed = np.sqrt(u_face[0] ** 2 + u_face[1] ** 2)
            tau_face.value = 1.0 / (rho * speed / np.sqrt(h2) + 4 * mu / h2)
        old = np.concatenate([ur.value, uz.value]).copy()
        system.sweep(solver=solver)
        new = np.concatenate([ur.value, uz.value])
        change = float(np.linalg.norm(new - old) / max(np.linalg.norm(new), 1e-300))
        residuals.append(change)
        if change < tolerance:
            break
        if inertia and relaxation < 1.0 and inertial["newton"] is None:
            blend = relaxation * new + (1 - relaxation) * old
            ur.value, uz.value = blend[:ncell], blend[ncell:]
        if not np.all(np.isfinite(new)):
            raise FlowSolveError("the flow solve produced non-finite values", residuals)
    else:
        raise FlowSolveError(f"no convergence to {tolerance:g} in {max_iterations} iterations", residuals)

    shape = (nz, nr)
    outflow = float(np.sum((uz.value * outlet_area * volume)[outlet_area > 0])) * 2 * np.pi
    inflow = float(np.sum(U_in * inlet_area * volume)) * 2 * np.pi
    z_centres = 0.5 * (z_faces[1:] + z_faces[:-1])
    return RawSolution(xi=0.5 * (xi_faces[1:] + xi_faces[:-1]), z=z_centres,
                       radius=np.vectorize(wall_radius)(z_centres), ur=ur.value.reshape(shape).copy(),
                       uz=uz.value.reshape(shape).copy(), p=p.value.reshape(shape).copy(),
                       residuals=residuals, iterations=iteration,
                       wall_time=time.perf_counter() - start, inflow=inflow, outflow=outflow,
                       scheme="central" if central_weight == 1.0 or not inertia else
                       f"deferred correction ({central_weight:g} central)")
