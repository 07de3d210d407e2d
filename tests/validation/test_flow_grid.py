"""Grid independence of the Table 4 pressure drop (long: run with `make validate`).

Reference: the same solve on grids refined by sqrt(2) and 2 (22 100 and
44 160 cells) against the default grid (11 040 cells). Tolerance: the three
pressure drops agree within 0.5 % (measured here: 0.10 %). The increments do
not yet shrink with refinement, so no observed order is claimed.
"""

import warnings

import pytest

from fiberdesign import flowfield
from fiberdesign import Scene
from fiberdesign.flowfield.grid import GridSpec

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


def test_radial_refinement_has_an_order_and_the_default_grid_is_within_2_percent():
    """Cells across the pipe refined by 2 and 4 (the axial ones fixed): Richardson extrapolation.

    Reference: Roache (1998), f_R = f3 + (f3 - f2) / (2^p - 1). Tolerance: an
    observed order p in [0.5, 2.5] (measured 0.87) and the default grid within
    2 % of f_R (measured -0.36 %).
    """
    import math
    from dataclasses import replace

    from fiberdesign.flowfield.api import DEFAULT_GRID

    scene = Scene()
    drops = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", flowfield.FlowRegimeWarning)
        for k in (1, 2, 4):
            spec = replace(DEFAULT_GRID, radial=DEFAULT_GRID.radial * k)
            drops.append(flowfield.solve(scene.geometry, scene.fluid, scene.operation.mass_flow_rate,
                                         resolution=spec, cache=False).pressure_drop)
    f1, f2, f3 = drops
    order = math.log((f1 - f2) / (f2 - f3)) / math.log(2)
    richardson = f3 + (f3 - f2) / (2**order - 1)
    assert 0.5 <= order <= 2.5
    assert abs(f1 / richardson - 1) <= 0.02
