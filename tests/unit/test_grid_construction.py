"""Grid construction for the flow solver (pure numpy)."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from fiberdesign import Geometry
from fiberdesign.flowfield.grid import GridSpec, grid_faces, stretched


@given(n=st.integers(2, 400), frac=st.floats(0.05, 1.0))
def test_stretched_faces_span_and_end_cell(n, frac):
    faces = stretched(0.2, 1.7, n, frac * 1.5 / n)
    assert faces[0] == 0.2 and faces[-1] == 1.7 and faces.size == n + 1
    sizes = np.diff(faces)
    assert np.all(sizes > 0)
    assert sizes[-1] == pytest.approx(frac * 1.5 / n, rel=1e-6)
    assert np.all(np.diff(sizes) <= 1e-12)  # cells shrink towards the end


def test_grid_has_the_geometry_breaks_on_faces():
    g = Geometry()
    xi, z = grid_faces(g, GridSpec())
    assert xi[0] == 0 and xi[-1] == 1 and np.all(np.diff(xi) > 0)
    for x in (0.0, g.taper_start, g.throat_start, g.length):
        assert np.isclose(z, x).any()
    spec = GridSpec().refine(2)
    assert spec.cells == 4 * GridSpec().cells
    xi2, z2 = grid_faces(g, spec)
    assert xi2.size - 1 == 2 * (xi.size - 1) and z2.size - 1 == 2 * (z.size - 1)
