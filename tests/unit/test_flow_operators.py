"""The solver's own sparse face operators against FiPy's terms on a body-fitted mesh.

The flow solver assembles the parts of the system that change between
iterations (convection, the Rhie-Chow Laplacian) with scipy; these must be
FiPy's operators exactly. Reference: FiPy's CentralDifferenceConvectionTerm
and DiffusionTerm on the same mesh; tolerance: round-off (1e-12 relative).
"""

import numpy as np
import pytest
import scipy.sparse as sp

from fiberdesign import Geometry
from fiberdesign.flowfield import solver
from fiberdesign.flowfield.grid import GridSpec, grid_faces

fp = pytest.importorskip("fipy")


@pytest.fixture(scope="module")
def mesh():
    xi, z = grid_faces(Geometry(), GridSpec(radial=6, upstream=4, taper=6, throat=4))
    return solver._fitted_mesh(xi, z, Geometry().radius_at)


def _operators(mesh):
    return solver._face_operators(mesh, mesh.numberOfCells)


def test_diffusion_operator_is_fipys(mesh):
    faces, incidence, _, _, difference, geometry = _operators(mesh)
    phi = fp.CellVariable(mesh=mesh, value=0.0)
    tau = np.random.default_rng(1).uniform(1.0, 2.0, mesh.numberOfFaces)
    L, _ = solver._assemble(fp.DiffusionTerm(fp.FaceVariable(mesh=mesh, value=tau), var=phi) == 0, (phi,))
    mine = incidence @ sp.diags(tau[faces] * geometry) @ difference
    assert abs(L - mine).max() <= 1e-12 * abs(L).max()


def test_central_convection_operator_is_fipys(mesh):
    faces, incidence, average, _, _, _ = _operators(mesh)
    phi = fp.CellVariable(mesh=mesh, value=0.0)
    velocity = np.random.default_rng(2).normal(size=(2, mesh.numberOfFaces)) * np.asarray(mesh.interiorFaces)
    coefficient = fp.FaceVariable(mesh=mesh, rank=1, value=velocity)
    L, _ = solver._assemble(fp.CentralDifferenceConvectionTerm(coefficient, var=phi) == 0, (phi,))
    normals, areas = np.asarray(mesh.faceNormals), np.asarray(mesh._faceAreas)
    flux = (velocity[:, faces] * normals[:, faces]).sum(axis=0) * areas[faces]
    mine = incidence @ sp.diags(flux) @ average
    assert abs(L - mine).max() <= 1e-12 * abs(L).max()


def test_interpolation_is_fipys_arithmetic_face_value(mesh):
    faces, _, _, interpolate, _, _ = _operators(mesh)
    values = np.random.default_rng(3).normal(size=mesh.numberOfCells)
    phi = fp.CellVariable(mesh=mesh, value=values)
    assert np.allclose(interpolate @ values, np.asarray(phi.arithmeticFaceValue)[faces], rtol=1e-13, atol=0)


def test_sources_enter_the_right_side_with_opposite_sign(mesh):
    phi = fp.CellVariable(mesh=mesh, value=0.0)
    _, b = solver._assemble((fp.DiffusionTerm(1.0, var=phi) + fp.CellVariable(mesh=mesh, value=2.0)) == 0, (phi,))
    assert np.allclose(b, -2.0 * np.asarray(mesh.cellVolumes), rtol=1e-13)


def test_kept_system_at_any_fluid_fraction_is_fipys_assembly():
    """The constant system kept per grid (FiPy's at eps = 1 plus the change, linear in the faces' eps) equals
    FiPy's own assembly at a random fluid fraction and momentum source, to round-off (1e-12 relative); a
    second solve on the grid reuses the kept parts."""
    geometry = Geometry()
    xi, z = grid_faces(geometry, GridSpec(radial=6, upstream=4, taper=6, throat=4))
    st = solver._static(xi, z, geometry.radius_at, 0.06, 923.0, 2.0, True)
    rng = np.random.default_rng(4)
    eps = 1.0 - 0.6 * rng.uniform(0, 1, st.ncell)
    source = rng.normal(0, 1e4, (2, st.ncell))
    L, b, _ = st.system(eps, source)
    L_ref, b_ref = st.fipy_system(eps, source)
    assert abs(L - L_ref).max() <= 1e-12 * abs(L_ref).max()
    assert np.abs(b - b_ref).max() <= 1e-12 * np.abs(b_ref).max()
    assert solver._static(xi, z, geometry.radius_at, 0.06, 923.0, 2.0, True) is st
    assert solver._static(xi, z, geometry.radius_at, 0.07, 923.0, 2.0, True) is not st
