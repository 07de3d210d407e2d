"""Grid independence of the Table 4 pressure drop (long: run with `make validate`).

Reference: the same solve on grids refined by sqrt(2) and 2 (22 100 and
44 160 cells) against the default grid (11 040 cells). Tolerance: the three
pressure drops agree within 0.5 % (measured here: 0.10 %). The increments do
not yet shrink with refinement, so no observed order is claimed.
"""

import warnings

import pytest

import flowfield
from fiberdesign import Scene
from flowfield.grid import GridSpec

pytestmark = pytest.mark.validation


def test_table_4_pressure_drop_is_grid_independent():
    scene = Scene()
    drops = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", flowfield.FlowRegimeWarning)
        for k in (2.0, 2.0 * 2**0.5, 4.0):
            field = flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate,
                                    resolution=GridSpec().refine(k), cache=False)
            drops.append(field.pressure_drop)
    assert max(drops) / min(drops) - 1 <= 0.005
    assert 600e3 < drops[0] < 800e3  # Bernoulli 538 kPa plus throat friction
