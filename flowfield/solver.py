"""Axisymmetric steady Navier-Stokes in the pipe with a restriction, on FiPy.

The only module of the project that imports ``fipy``.

Equations (r-z, velocity (u_r, u_z), pressure p, viscosity mu, density rho,
fluid fraction eps, 1 unless given; the paper's eqs. 5-6 volume averaged):

    rho div(eps u u_r) = -eps dp/dr + div(eps mu grad u_r) - eps mu u_r / r² + f_r
    rho div(eps u u_z) = -eps dp/dz + div(eps mu grad u_z)                 + f_z
    div(eps u) = 0

with f a momentum source (two-way coupling).

Discretisation: finite volumes on a body-fitted axisymmetric FiPy mesh (x = r,
y = z): a structured (xi, z) grid with vertices at r = xi R(z), so the taper
and the throat walls are mesh faces; face areas and cell volumes carry r as in
FiPy's ``CylindricalGrid2D``. The three equations are coupled in one sparse
matrix. FiPy assembles its constant part (diffusion, pressure gradient and
divergence on interior faces, sources) once per grid at a fluid fraction of 1,
kept in memory with the mesh (:class:`_Static`); the fluid fraction's share is
added through the face operators, so a two-way re-solve assembles nothing
through FiPy. The parts that change
between iterations (central convection, the Rhie-Chow coefficient, Newton's
terms) are sparse products on the interior faces in FiPy's conventions
(checked against FiPy's own terms in tests/unit/test_flow_operators.py), which
is 3-4x faster than letting FiPy rebuild everything each iteration.
Convection by central differences (implicit) or, as a fallback, upwind plus a
deferred central correction; Picard iterations (under-relaxed) until the
change falls below ``newton_switch``, then Newton's linearisation. Linear
solves: SuperLU, or, in Newton iterations and warm starts, GMRES
preconditioned by a kept factorisation (accepted when the true residual is
below 1e-9 of the right side, else factorised again). Collocated
pressure-velocity coupling is stabilised by a Rhie-Chow-type term
tau (lap p - div(face average of grad p)), which vanishes as h² for smooth p;
both halves are implicit, so Stokes flow is one linear solve. Boundary fluxes
are imposed explicitly (FiPy's own constraint handling of convection terms
averages cell and boundary values): uniform inflow at z = 0, p = 0 and
zero-gradient outflow at the outlet z = L, no slip on the wall, symmetry on the
axis (zero face area). The pressure gradient is built from face values and the
hoop term -p/r, never from ``CellVariable.grad`` (wrong on cylindrical grids,
FiPy issue #547).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fiberdesign.errors import FiberDesignError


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


def cell_geometry(xi_faces: np.ndarray, z_faces: np.ndarray, wall_radius: Callable[[float], float]):
    """(r, z, volume) of each cell of the body-fitted mesh, each (nz, nr): the cell centres (m) and the
    full ring volumes (m³, 2 pi times FiPy's volume per radian), exactly those the solver integrates a
    momentum source over, so that sum(f * volume) is the force the fluid receives."""
    mesh = _fitted_mesh(np.asarray(xi_faces, float), np.asarray(z_faces, float), wall_radius)
    shape = (len(z_faces) - 1, len(xi_faces) - 1)
    centres = np.asarray(mesh.cellCenters)
    return (centres[0].reshape(shape), centres[1].reshape(shape),
            2 * np.pi * np.asarray(mesh.cellVolumes).reshape(shape))


def _assemble(system, variables):
    """FiPy's matrix L and right side b of ``system`` (L x = b), variables left unchanged.

    FiPy assembles a coupled system row by row in its own convention (each row
    is the cell integral of the equation's left side; explicit sources move to
    b with the opposite sign).
    """
    from fipy.solvers.scipy.linearLUSolver import LinearLUSolver

    captured = {}

    class Capture(LinearLUSolver):
        def _solve_(self, L, x, b):
            captured["L"], captured["b"] = L.tocsr(), np.array(b, dtype=float)
            return x  # unchanged: the values are restored below anyway

    saved = [np.array(v.value) for v in variables]
    system.sweep(solver=Capture())
    for v, value in zip(variables, saved):
        v.value = value
    return captured["L"], captured["b"]


def _face_operators(mesh, ncell):
    """Sparse operators on the interior faces, in FiPy's conventions.

    Returns (faces, incidence, average, interpolate, difference, geometry):
    for the interior faces f with cells a (first) and b (second),
    ``incidence`` (ncell x nf) is +1 at a and -1 at b, ``average`` (nf x
    ncell) the mean (phi_a + phi_b) / 2 (FiPy's central scheme),
    ``interpolate`` the distance-weighted face value (FiPy's
    arithmeticFaceValue), ``difference`` phi_b - phi_a, and ``geometry``
    A_f / d_ab, the two-point diffusion factor.
    """
    import scipy.sparse as sp

    ids = np.asarray(mesh.faceCellIDs.filled(-1))
    faces = np.nonzero(np.asarray(mesh.interiorFaces))[0]
    a, b = ids[0, faces], ids[1, faces]
    nf = faces.size
    k = np.arange(nf)
    incidence = sp.csr_matrix((np.r_[np.ones(nf), -np.ones(nf)], (np.r_[a, b], np.r_[k, k])), shape=(ncell, nf))
    average = sp.csr_matrix((np.full(2 * nf, 0.5), (np.r_[k, k], np.r_[a, b])), shape=(nf, ncell))
    alpha = np.asarray(mesh._faceToCellDistanceRatio)[faces]
    interpolate = sp.csr_matrix((np.r_[1 - alpha, alpha], (np.r_[k, k], np.r_[a, b])), shape=(nf, ncell))
    difference = sp.csr_matrix((np.r_[-np.ones(nf), np.ones(nf)], (np.r_[k, k], np.r_[a, b])), shape=(nf, ncell))
    geometry = np.asarray(mesh._faceAspectRatios)[faces]  # A / d: FiPy's diffusion geometry
    return faces, incidence, average, interpolate, difference, geometry


class _LinearSolver:
    """Direct solves of the coupled system (SuperLU), or GMRES preconditioned by a kept factorisation.

    Newton iterations change the matrix little, so a factorisation from an
    earlier iteration (or an earlier solve: warm starts) preconditions GMRES
    to convergence in a few steps at a fraction of a new factorisation's
    cost; when it does not, the matrix is factorised again.
    """

    def __init__(self, factorization=None, residual_tolerance: float = 1e-9):
        self.factorization = factorization
        self.residual_tolerance = residual_tolerance  # relative, ||A x - b|| / ||b||
        self.factorizations = 0
        self.krylov_solves = 0

    def solve(self, A, b, x0, reuse: bool) -> np.ndarray:
        from scipy.sparse.linalg import LinearOperator, gmres, splu

        if reuse and self.factorization is not None and self.factorization.shape == A.shape:
            lu = self.factorization
            M = LinearOperator(A.shape, matvec=lu.solve, dtype=float)
            goal = self.residual_tolerance * np.linalg.norm(b)
            x = x0
            for _ in range(2):  # scipy judges convergence in the preconditioned norm; the true residual decides
                x, _ = gmres(A, b, x0=x, M=M, rtol=0.1 * self.residual_tolerance, atol=0.0, restart=20, maxiter=1)
                residual = np.linalg.norm(A @ x - b)
                if residual <= goal:
                    self.krylov_solves += 1
                    return x
                if residual > 1e3 * goal:
                    break  # the kept factorisation is too far from this matrix: a second cycle would not do
        self.factorization = splu(A.tocsc(), permc_spec="COLAMD")
        self.factorizations += 1
        return self.factorization.solve(b)


def _rhie_chow_gradient(mesh, rc, ncell, exterior, outlet, faces, average):
    """B, the face-normal component of the face-averaged cell pressure gradient times the area,
    on the interior ``faces`` (nf x ncell): the wide half of the Rhie-Chow term is
    incidence diag(tau_f) B p.

    The cell gradient is Gauss's: (1/V) sum_f p_f n_f A_f, with p_f the face mean
    on interior faces, the cell value on walls and inlet (zero normal
    gradient), 0 on the outlet, and the hoop term -p/r in the radial part;
    ``average`` is the face mean of :func:`_face_operators`.
    """
    import scipy.sparse as sp

    ids = np.asarray(mesh.faceCellIDs.filled(-1))
    areas = np.asarray(mesh._faceAreas)
    normals = np.asarray(mesh.faceNormals)
    volume = np.asarray(mesh.cellVolumes)
    nface = areas.size
    first, second = ids[0], ids[1]
    # face value operator P (nface x ncell)
    f_zero_gradient = np.nonzero(exterior & ~outlet)[0]
    rows = np.concatenate([faces, faces, f_zero_gradient])
    cols = np.concatenate([first[faces], second[faces], first[f_zero_gradient]])
    vals = np.concatenate([np.full(2 * faces.size, 0.5), np.ones(f_zero_gradient.size)])
    P = sp.csr_matrix((vals, (rows, cols)), shape=(nface, ncell))

    def gauss(k):  # S_k (ncell x nface): n_k A / V for the cell on each side
        f2 = np.nonzero(second >= 0)[0]
        v1 = normals[k] * areas / volume[first]
        v2 = -normals[k, f2] * areas[f2] / volume[second[f2]]
        return sp.csr_matrix((np.concatenate([v1, v2]), (np.concatenate([first, second[f2]]),
                              np.concatenate([np.arange(nface), f2]))), shape=(ncell, nface))

    G_r = gauss(0) @ P - sp.diags(1.0 / rc)
    G_z = gauss(1) @ P
    B = (sp.diags(normals[0, faces] * areas[faces]) @ average @ G_r
         + sp.diags(normals[1, faces] * areas[faces]) @ average @ G_z)
    return B.tocsr()


_STATIC_KEPT = 4  # grids whose static parts are kept in memory (a two-way run re-solves on one)
_static_cache: dict = {}


def _static(xi_faces, z_faces, wall_radius, mu, rho, U_in, inertia) -> "_Static":
    """The parts of a solve that only the grid, the fluid and the inflow set, kept between solves.

    A two-way run re-solves on the same grid at every exchange; building the
    mesh, the face operators and FiPy's assembly each time cost about half of a
    warm re-solve. Keyed by the faces, the wall radius at the axial faces, mu,
    rho, the inflow speed and whether inertia is solved.
    """
    walls = np.array([wall_radius(v) for v in z_faces], dtype=float)
    key = (xi_faces.tobytes(), z_faces.tobytes(), walls.tobytes(), float(mu), float(rho), float(U_in), bool(inertia))
    st = _static_cache.pop(key, None)
    if st is None:
        st = _Static(xi_faces, z_faces, wall_radius, mu, rho, U_in, inertia)
    _static_cache[key] = st  # most recently used last
    while len(_static_cache) > _STATIC_KEPT:
        _static_cache.pop(next(iter(_static_cache)))
    return st


class _Static:
    """Mesh, boundary masks, face operators and the constant system at a fluid fraction of 1.

    The constant system L0 (diffusion, pressure gradient, divergence, constant
    sources) is linear in the face values of the fluid fraction eps: FiPy
    assembles it once at eps = 1 (and its wall and inlet diffusion on their
    own), and :meth:`system` adds eps - 1 through the interior-face operators
    (diffusion mu eps_f A / d, divergence eps_f n A) and the cell's eps on the
    boundary faces. :meth:`fipy_system` assembles it with FiPy at any eps,
    for the tests.
    """

    def __init__(self, xi_faces, z_faces, wall_radius, mu, rho, U_in, inertia):
        from fipy import CellVariable

        nr, nz = xi_faces.size - 1, z_faces.size - 1
        self.mu, self.rho, self.U_in, self.inertia = mu, rho, U_in, inertia
        self.mesh = mesh = _fitted_mesh(xi_faces, z_faces, wall_radius)
        self.ids = ids = np.asarray(mesh.faceCellIDs.filled(-1))
        self.rc = np.asarray(mesh.cellCenters[0])
        self.zc = np.asarray(mesh.cellCenters[1])
        self.volume = volume = np.asarray(mesh.cellVolumes)
        self.ncell = ncell = nr * nz
        face_centres = np.asarray(mesh.faceCenters)
        self.areas = areas = np.asarray(mesh._faceAreas)
        self.exterior = exterior = np.asarray(mesh.exteriorFaces)
        self.interior = ~exterior
        self.normals = normals = np.asarray(mesh.faceNormals)
        face_cells = ids[0]  # the (only) cell of an exterior face
        inlet = exterior & np.isclose(face_centres[1], 0.0)
        outlet = exterior & np.isclose(face_centres[1], z_faces[-1])
        axis = exterior & np.isclose(face_centres[0], 0.0)
        wall = exterior & ~inlet & ~outlet & ~axis

        def per_cell(face_mask, values=1.0):
            """Sum over a cell's faces in face_mask of values * area / volume, (ncell,)."""
            out = np.zeros(ncell)
            np.add.at(out, face_cells[face_mask], (np.broadcast_to(values, areas.shape) * areas)[face_mask])
            return out / volume

        self.inlet_area = per_cell(inlet)  # A/V of the inlet face of each cell, 1/m
        self.outlet_area = per_cell(outlet)
        self.wall_r = per_cell(wall, normals[0])  # sum of n_r A / V over a cell's wall faces
        self.wall_z = per_cell(wall, normals[1])
        self.ur = CellVariable(mesh=mesh, name="u_r")
        self.uz = CellVariable(mesh=mesh, name="u_z")
        self.p = CellVariable(mesh=mesh, name="p")
        # no slip on the wall r = R(z), no radial inflow; inflow and outflow fluxes are imposed in the solve
        self.ur.constrain(0.0, wall | inlet)
        self.uz.constrain(0.0, wall)
        self.uz.constrain(U_in, inlet)
        self.operators = _face_operators(mesh, ncell)
        faces, average = self.operators[0], self.operators[2]
        self.B = _rhie_chow_gradient(mesh, self.rc, ncell, exterior, outlet, faces, average)
        cell_area = volume / self.rc  # planar (r-z) area of each cell
        h2 = 0.5 * (cell_area[ids[0]] + np.where(ids[1] >= 0, cell_area[ids[1]], cell_area[ids[0]]))
        self.h2_in = h2[faces]  # squared length scale of each interior face: the mean area of its cells
        self.L1, self.b1 = self.fipy_system(np.ones(ncell), np.zeros((2, ncell)), scale_pressure=False)
        # the boundary faces' diffusion at eps = 1: cell-diagonal rows (and the inlet's value in b)
        self.boundary_L, self.boundary_b = self._boundary_diffusion()

    def _boundary_diffusion(self):
        from fipy import DiffusionTerm, FaceVariable, ImplicitSourceTerm

        mesh = self.mesh
        coefficient = FaceVariable(mesh=mesh, value=self.mu * self.exterior)
        system = ((DiffusionTerm(coefficient, var=self.ur) == 0) & (DiffusionTerm(coefficient, var=self.uz) == 0)
                  & (ImplicitSourceTerm(0.0, var=self.p) == 0))
        L, b = _assemble(system, (self.ur, self.uz, self.p))
        return L, b

    def face_fraction(self, eps):
        """eps on the faces as FiPy's arithmeticFaceValue: distance-weighted inside, the cell's on the boundary."""
        faces, interpolate = self.operators[0], self.operators[3]
        out = np.empty(self.areas.size)
        out[self.exterior] = eps[self.ids[0, self.exterior]]
        out[faces] = interpolate @ eps
        return out

    def fipy_system(self, eps, source, scale_pressure=True):
        """L0, b0 assembled by FiPy at fluid fraction eps (ncell,) and momentum source (2, ncell), N/m³."""
        from fipy import CellVariable, FaceVariable
        from fipy import CentralDifferenceConvectionTerm as Central
        from fipy import DiffusionTerm

        mesh, areas, interior = self.mesh, self.areas, self.interior
        eps_face = self.face_fraction(eps)
        e_r = FaceVariable(mesh=mesh, rank=1, value=np.vstack([interior * eps_face, np.zeros_like(areas)]))
        e_z = FaceVariable(mesh=mesh, rank=1, value=np.vstack([np.zeros_like(areas), interior * eps_face]))
        unit_r = FaceVariable(mesh=mesh, rank=1, value=np.vstack([interior * 1.0, np.zeros_like(areas)]))
        unit_z = FaceVariable(mesh=mesh, rank=1, value=np.vstack([np.zeros_like(areas), interior * 1.0]))
        source_r = CellVariable(mesh=mesh, value=source[0])
        source_z = CellVariable(mesh=mesh, value=source[1])
        # Pressure gradient dp/dx_k on a cell is (1/V) sum_f p_f n_k A_f (- p/r for k = r); FiPy's central
        # term gives the interior faces, the solve adds the wall, inlet and hoop parts.
        mu_face = FaceVariable(mesh=mesh, value=self.mu * eps_face)
        eq_r = DiffusionTerm(mu_face, var=self.ur) - Central(unit_r, var=self.p) + source_r
        eq_z = DiffusionTerm(mu_face, var=self.uz) - Central(unit_z, var=self.p) + source_z
        if self.inertia:  # inflow momentum rho U² A / V enters the z equation of inlet cells
            eq_z = eq_z + CellVariable(mesh=mesh, value=self.rho * self.U_in**2 * self.inlet_area)
        continuity = (Central(e_r, var=self.ur) + Central(e_z, var=self.uz)
                      - CellVariable(mesh=mesh, value=self.U_in * self.inlet_area))
        L0, b0 = _assemble((eq_r == 0) & (eq_z == 0) & (continuity == 0), (self.ur, self.uz, self.p))
        return (self._scale_pressure(L0, eps) if scale_pressure else L0), b0

    def _scale_pressure(self, L0, eps):
        """-eps grad p: the momentum rows' pressure columns times the cell's eps."""
        import scipy.sparse as sp

        n = self.ncell
        rows = sp.diags(np.r_[eps, eps, np.ones(n)])
        p_columns = sp.diags(np.r_[np.zeros(2 * n), np.ones(n)])
        return (L0 @ (sp.identity(3 * n) - p_columns) + rows @ L0 @ p_columns).tocsr()

    def system(self, eps, source):
        """L0, b0 at fluid fraction eps (ncell,) and momentum source (2, ncell), and eps on the faces: the
        FiPy system at eps = 1 plus the change (linear in eps_f), without assembling again."""
        import scipy.sparse as sp

        n, faces = self.ncell, self.operators[0]
        eps_face = self.face_fraction(eps)
        b0 = self.b1.copy()
        b0[:2 * n] -= (source * self.volume).ravel()  # explicit sources go to b with the opposite sign
        if np.all(eps == 1.0):
            return self.L1, b0, eps_face
        delta = eps_face[faces] - 1.0
        incidence, average, difference = self.operators[1], self.operators[2], self.operators[4]
        diffusion = incidence @ sp.diags(self.mu * delta * self.operators[5]) @ difference
        cont_r = incidence @ sp.diags(delta * self.normals[0, faces] * self.areas[faces]) @ average
        cont_z = incidence @ sp.diags(delta * self.normals[1, faces] * self.areas[faces]) @ average
        boundary = sp.diags(np.r_[eps - 1.0, eps - 1.0, np.zeros(n)])
        empty = sp.csr_matrix((n, n))
        change = sp.bmat([[diffusion, empty, empty], [empty, diffusion, empty], [cont_r, cont_z, empty]],
                         format="csr")
        L0 = self.L1 + change + boundary @ self.boundary_L
        b0 += (np.r_[eps, eps, np.ones(n)] - 1.0) * self.boundary_b
        return self._scale_pressure(L0, eps), b0, eps_face


class FlowSolveError(FiberDesignError, RuntimeError):
    """The flow solve did not converge; carries its residual history (a failure of this geometry and rate,
    reported as such, not as a fault of the program)."""

    def __init__(self, message: str, residuals: list[float]):
        self.residuals, self.reason = residuals, message
        last = ", ".join(f"{r:.3g}" for r in residuals[-3:])
        super().__init__(f"the flow solve failed: {message}; residuals (first, last 3): "
                         f"{residuals[0] if residuals else float('nan'):.3g} ... {last} (a taper much shorter than "
                         "the radius it closes, or a rate far from the flow model's range, can do this)")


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
    factorizations: int = 0  # LU factorisations made
    krylov_solves: int = 0  # linear solves by GMRES preconditioned with a kept factorisation
    factorization: object = field(default=None, repr=False, compare=False)  # kept LU, for warm starts


def solve_pipe_flow(xi_faces: np.ndarray, z_faces: np.ndarray, wall_radius: Callable[[float], float],
                    viscosity: float, density: float, flow_rate: float,
                    *, inertia: bool = True, momentum_source=None, fluid_fraction=None,
                    drag_coefficient=None, initial: RawSolution | None = None, tolerance: float = 1e-9,
                    max_iterations: int = 300, relaxation: float = 0.7,
                    central_weight: float = 1.0, newton_switch: float = 1e-2) -> RawSolution:
    """Solve the module's equations for the flow; return cell-centred fields.

    Parameters
    ----------
    xi_faces, z_faces : arrays
        Cell faces across the pipe as fractions of the local wall radius, from 0 (axis) to 1 (wall), and
        along it from the inlet (0) to the outlet, m; cells may be graded.
    wall_radius : callable
        R(z), m.
    viscosity, density, flow_rate : float
        Pa s, kg/m³, and the volumetric rate Q, m³/s, imposed as a uniform inflow.
    inertia : bool
        False solves Stokes flow (one linear solve). ``initial``: a warm start (a RawSolution, same grid).
    fluid_fraction : (nz, nr) array, optional
        eps (1 - solid fraction) in (0, 1] in each cell: the volume-averaged equations, the viscous stress
        averaged as eps tau ("model A" of CFD-DEM); inflow and outflow are superficial (eps = 1 at the ends).
    momentum_source : (2, nz, nr) array, optional
        f_r, f_z, N/m³.
    drag_coefficient : (nz, nr) array, optional
        beta >= 0, N s/m⁴: the implicit source -beta u in both momentum equations (the particles' drag on the
        fluid; their velocity's share, beta v, goes in ``momentum_source``). Implicit, so a packed bed's
        resistance, far above the viscous terms, does not make the coupling iterate.
    tolerance, max_iterations, relaxation, newton_switch : float, int, float, float
        Converged when the relative change of the velocity field between iterations falls below
        ``tolerance``; Picard iterations, under-relaxed by ``relaxation``, until it falls below
        ``newton_switch``, then Newton's linearisation of the convection.
    central_weight : float
        1 (default): implicit central differences for convection. Below 1: deferred correction, implicit
        first-order upwind plus ``central_weight`` times (central - upwind) from the previous iterate (0 is
        pure upwind, whose numerical viscosity U h / 2 far exceeds mu / rho in the throat).

    Raises :class:`FlowSolveError` when the iterations do not converge.
    """
    start = time.perf_counter()
    xi_faces, z_faces = np.asarray(xi_faces, float), np.asarray(z_faces, float)
    U_in = flow_rate / (np.pi * wall_radius(0.0) ** 2)
    st = _static(xi_faces, z_faces, wall_radius, viscosity, density, U_in, inertia)
    if initial is not None:
        st.ur.value, st.uz.value, st.p.value = initial.ur.ravel(), initial.uz.ravel(), initial.p.ravel()
    else:
        st.ur.value, st.p.value = 0.0, 0.0
        st.uz.value = flow_rate / (np.pi * np.vectorize(wall_radius)(st.zc) ** 2)  # plug flow at the local area
    equations = _Equations(st, fluid_fraction, drag_coefficient, momentum_source)
    # linear solves to 1e-4 of the iteration tolerance, at least 1e-9 (a two-way re-solve to 1e-3 stops GMRES
    # after a few steps; the default 1e-5 keeps 1e-9)
    linear = _LinearSolver(factorization=getattr(initial, "factorization", None),
                           residual_tolerance=min(1e-6, max(1e-9, 1e-4 * tolerance)))
    residuals, iterations = _iterate(equations, linear, inertia=inertia, warm=initial is not None,
                                     tolerance=tolerance, max_iterations=max_iterations, relaxation=relaxation,
                                     newton_switch=newton_switch, central_weight=central_weight)
    scheme = "central" if central_weight == 1.0 or not inertia else f"deferred correction ({central_weight:g} central)"
    return equations.solution(xi_faces, z_faces, wall_radius, residuals=residuals, iterations=iterations,
                              wall_time=time.perf_counter() - start, scheme=scheme, linear=linear)


def _iterate(equations: "_Equations", linear: _LinearSolver, *, inertia: bool, warm: bool, tolerance: float,
             max_iterations: int, relaxation: float, newton_switch: float, central_weight: float):
    """Picard, then Newton, iterations of ``equations`` until the velocity changes by less than ``tolerance``
    (relative); the fields are updated in place. Returns the residual history and the iteration count."""
    st = equations.st
    ur, uz, p, ncell = st.ur, st.uz, st.p, st.ncell
    residuals: list[float] = []
    newton = False
    for iteration in range(1, max_iterations + 1):
        if inertia:
            newton = newton or bool(residuals and residuals[-1] < newton_switch) or warm
        A, rhs = equations.linearised(inertia, central_weight, newton)
        old = np.concatenate([ur.value, uz.value])
        try:
            x = linear.solve(A.tocsr(), rhs, np.concatenate([ur.value, uz.value, p.value]), reuse=newton)
        except RuntimeError as error:  # SuperLU: "Factor is exactly singular"
            raise FlowSolveError(f"the linearised flow equations are singular ({error})", residuals) from error
        ur.value, uz.value, p.value = x[:ncell], x[ncell:2 * ncell], x[2 * ncell:]
        new = x[:2 * ncell]
        change = float(np.linalg.norm(new - old) / max(np.linalg.norm(new), 1e-300))
        residuals.append(change)
        if not np.all(np.isfinite(x)):
            raise FlowSolveError("the flow solve produced non-finite values", residuals)
        if newton and change > 1.0:  # Newton steps more than double the field: diverging, not converging
            raise FlowSolveError("Newton's iterations diverge", residuals)
        if change < tolerance:
            return residuals, iteration
        if inertia and relaxation < 1.0 and not newton:
            blend = relaxation * new + (1 - relaxation) * old
            ur.value, uz.value = blend[:ncell], blend[ncell:]
    raise FlowSolveError(f"no convergence to {tolerance:g} in {max_iterations} iterations", residuals)


class _Equations:
    """The coupled sparse system of one solve: unknowns (u_r, u_z, p) and rows (r, z, continuity), each a
    block of ncell. Its constant part (FiPy's assembly at this fluid fraction plus the hoop, drag, boundary
    pressure and outflow diagonals) is built once; each iteration adds the Rhie-Chow continuity rows and the
    convection's Picard or Newton linearisation at the current fields (:meth:`linearised`)."""

    def __init__(self, st: _Static, fluid_fraction, drag_coefficient, momentum_source):
        ncell, mu, volume, rc = st.ncell, st.mu, st.volume, st.rc
        self.st, self.n3, self.cells = st, 3 * ncell, np.arange(ncell)
        self.rows = I_r, I_z, I_p = 0, ncell, 2 * ncell
        self.eps = eps = np.ones(ncell) if fluid_fraction is None else np.asarray(fluid_fraction, float).ravel()
        beta = np.zeros(ncell) if drag_coefficient is None else np.asarray(drag_coefficient, float).ravel()
        source = (np.zeros((2, ncell)) if momentum_source is None
                  else np.asarray(momentum_source, float).reshape(2, ncell))
        L0, self.b0, self.eps_face = st.system(eps, source)
        static = {
            # -mu u_r / r² (hoop term of the vector Laplacian), -beta u_r (particle drag)
            (I_r, I_r): -(eps * mu / rc**2 + beta) * volume,
            (I_z, I_z): -beta * volume,  # -beta u_z
            # -eps dp/dr: wall faces (p_f = p_P) and the hoop term +p/r
            (I_r, I_p): -eps * (st.wall_r - 1.0 / rc) * volume,
            # -eps dp/dz: wall faces and inlet (p_f = p_P, n_z = -1)
            (I_z, I_p): -eps * (st.wall_z - st.inlet_area) * volume,
            # outflow eps u_z A through the outlet
            (I_p, I_z): eps * st.outlet_area * volume,
        }
        self.base_matrix = (L0 + sum(self.diagonal(r0, c0, d) for (r0, c0), d in static.items())).tocsr()
        faces = st.operators[0]
        self.normal_area = st.normals[:, faces] * st.areas[faces] * self.eps_face[faces]  # eps n A, interior

    def block(self, row: int, col: int, matrix):
        import scipy.sparse as sp

        m = sp.coo_matrix(matrix)
        return sp.csr_matrix((m.data, (m.row + row, m.col + col)), shape=(self.n3, self.n3))

    def diagonal(self, row: int, col: int, values):
        import scipy.sparse as sp

        return sp.csr_matrix((values, (self.cells + row, self.cells + col)), shape=(self.n3, self.n3))

    def gradient(self, var):
        """Cell gradient (d/dr, d/dz) by Gauss from FiPy face values (constraints honoured)."""
        face = var.faceValue
        return (np.asarray((face * [[1.0], [0.0]]).divergence) - var.value / self.st.rc,
                np.asarray((face * [[0.0], [1.0]]).divergence))

    def rhie_chow(self, tau):
        """Continuity rows: -eps tau (lap p - div(face average of grad p)), both halves implicit."""
        import scipy.sparse as sp

        faces, incidence, _, _, difference, face_geometry = self.st.operators
        laplacian = incidence @ sp.diags(self.eps_face[faces] * tau * face_geometry) @ difference  # DiffusionTerm
        wide = incidence @ sp.diags(self.eps_face[faces] * tau) @ self.st.B
        return self.block(self.rows[2], self.rows[2], -laplacian + wide)

    def linearised(self, inertia: bool, central_weight: float, newton: bool):
        """The matrix and right side at the current fields: Stokes, or with the convection (Picard's, plus
        Newton's terms when ``newton``)."""
        st = self.st
        tau = 0.25 * st.h2_in / st.mu
        if inertia:
            interpolate = st.operators[3]
            face_r, face_z = interpolate @ st.ur.value, interpolate @ st.uz.value
            tau = 1.0 / (st.rho * np.hypot(face_r, face_z) / np.sqrt(st.h2_in) + 4 * st.mu / st.h2_in)
        A = self.base_matrix + self.rhie_chow(tau)
        rhs = self.b0.copy()
        if inertia:
            A = self.with_convection(A, rhs, face_r, face_z, central_weight)
            if newton:
                A = self.with_newton(A, rhs)
        return A, rhs

    def with_convection(self, A, rhs, face_r, face_z, central_weight: float):
        """``A`` plus the central convection int div(rho u phi) dV of both velocity components (deferred
        correction below a ``central_weight`` of 1, its explicit part taken from ``rhs``)."""
        import scipy.sparse as sp

        st, eps, (I_r, I_z, _) = self.st, self.eps, self.rows
        rho, volume, ncell = st.rho, st.volume, st.ncell
        _, incidence, average, _, difference, _ = st.operators
        u_r, u_z = st.ur.value, st.uz.value
        flux = rho * (self.normal_area[0] * face_r + self.normal_area[1] * face_z)  # kg/s through each face, a -> b
        convection = incidence @ sp.diags(flux) @ average  # int div(rho u phi) dV, central
        outflow = rho * eps * np.maximum(u_z, 0.0) * st.outlet_area
        # outflow of momentum -rho u_z u A / V, and + u div(rho u) (convective form: the face
        # fluxes are not exactly solenoidal; removing their divergence keeps Picard stable)
        divergence = (incidence @ flux) / volume + outflow - rho * st.U_in * st.inlet_area
        d = (-outflow + divergence) * volume
        A = A + self.block(I_r, I_r, -convection) + self.block(I_z, I_z, -convection)
        A = A + self.diagonal(I_r, I_r, d) + self.diagonal(I_z, I_z, d)
        if 0 < central_weight < 1:  # deferred correction: implicit upwind, explicit (central - upwind)
            # upwind face value = mean + sign(F)/2 (phi_a - phi_b), so F phi_f gains |F|/2 (phi_a - phi_b)
            dissipation = incidence @ sp.diags(-np.abs(flux) / 2) @ difference  # int div(rho u phi): upwind - central
            A = A - self.block(I_r, I_r, dissipation) - self.block(I_z, I_z, dissipation)
            for row, values in ((I_r, u_r), (I_z, u_z)):
                rhs[row:row + ncell] -= central_weight * (dissipation @ values)
        return A

    def with_newton(self, A, rhs):
        """``A`` plus Newton's part of the convection, -eps rho (u . grad) u* + eps rho (u* . grad) u* (its
        explicit half taken from ``rhs``)."""
        st, (I_r, I_z, _), ncell = self.st, self.rows, self.st.ncell
        u_r, u_z = st.ur.value, st.uz.value
        (drr, drz), (dzr, dzz) = self.gradient(st.ur), self.gradient(st.uz)
        w = self.eps * st.rho * st.volume
        A = (A + self.diagonal(I_r, I_r, -w * drr) + self.diagonal(I_r, I_z, -w * drz)
             + self.diagonal(I_z, I_r, -w * dzr) + self.diagonal(I_z, I_z, -w * dzz))
        rhs[I_r:I_r + ncell] -= w * (u_r * drr + u_z * drz)
        rhs[I_z:I_z + ncell] -= w * (u_r * dzr + u_z * dzz)
        return A

    def solution(self, xi_faces, z_faces, wall_radius, *, residuals: list[float], iterations: int,
                 wall_time: float, scheme: str, linear: _LinearSolver) -> RawSolution:
        """The converged fields as a :class:`RawSolution` with the discrete inflow and outflow, m³/s."""
        st = self.st
        shape = (z_faces.size - 1, xi_faces.size - 1)
        outflow = float(np.sum((self.eps * st.uz.value * st.outlet_area * st.volume)[st.outlet_area > 0])) * 2 * np.pi
        inflow = float(np.sum(st.U_in * st.inlet_area * st.volume)) * 2 * np.pi
        z_centres = 0.5 * (z_faces[1:] + z_faces[:-1])
        return RawSolution(xi=0.5 * (xi_faces[1:] + xi_faces[:-1]), z=z_centres,
                           radius=np.vectorize(wall_radius)(z_centres), ur=st.ur.value.reshape(shape).copy(),
                           uz=st.uz.value.reshape(shape).copy(), p=st.p.value.reshape(shape).copy(),
                           residuals=residuals, iterations=iterations, wall_time=wall_time, inflow=inflow,
                           outflow=outflow, scheme=scheme, factorization=linear.factorization,
                           factorizations=linear.factorizations, krylov_solves=linear.krylov_solves)
