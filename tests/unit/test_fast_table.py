"""The fast table of the drag candidate, whose input mu_d(rate, mu) combines two variables: exact, band too."""

import numpy as np
import pytest

from fiberdesign import Scene
from fiberdesign.surrogate.features import physics_features
from fiberdesign.surrogate.model import Surrogate
from fiberdesign.surrogate.table import build_table, multilinear
from fiberdesign.surrogate.training import CANDIDATES, feature_table, make_classifier
from fiberdesign.surrogate.variables import VARIABLES

RANGES = {"loading": (2.0, 30.0), "stiffness": (1e6, 20e6), "rate": (0.3, 3.0), "viscosity": (0.005, 0.2),
          "cohesion": (0.0, 0.1)}


@pytest.fixture(scope="module")
def drag_model():
    """The candidate hazard-gated/drag fitted, with 24 bootstrap refits, to outcomes drawn from a gated hazard
    in the drag viscosity (400 design points of the box)."""
    base = Scene()
    rng = np.random.default_rng(21)
    u = rng.uniform(size=(400, len(RANGES)))
    values = {k: VARIABLES[k].from_unit(*RANGES[k], u[:, j]) for j, k in enumerate(RANGES)}
    table = physics_features(values, base)
    eta = 0.8 * (table.log_loading - np.log(10)) - 0.9 * (table.log_drag_viscosity - np.log(0.06))
    p = 0.9 * (1 - np.exp(-np.exp(eta)))
    y = (rng.uniform(size=len(p)) < p).astype(int)
    spec = CANDIDATES["hazard-gated/drag"]
    X = feature_table(table, spec["features"])
    members = []
    for _ in range(24):
        rows = rng.integers(0, len(y), len(y))
        members.append(make_classifier(spec).fit(X.iloc[rows], y[rows]))
    return Surrogate(make_classifier(spec).fit(X, y), spec["features"], base,
                     card={"variable_ranges": {k: list(v) for k, v in RANGES.items()}}, members=members)


def test_the_table_is_exact_on_the_drag_viscositys_axis(drag_model):
    """The viscosity's axis is indexed by mu_d (features.AXIS_QUANTITIES), in whose log every input is linear:
    the table answers as the model to float32 round-off at 10^4 points it was not built on, within the bound it
    records, and its band (the refits' corners) as the model's band to 1e-9. Reference: the model itself."""
    from scipy.stats import qmc

    table = build_table(drag_model, probes=1024)
    assert table.axis_quantities == {"viscosity": "drag_viscosity"} and table.error["within_tolerance"]
    assert table.nodes[3][0] > drag_model.ranges["viscosity"][0]  # mu_d = mu f(Re_p) > mu (f > 1)
    assert table.member_eta.shape[1:] == (2,) * 5
    names = list(drag_model.ranges)
    unit = qmc.Sobol(len(names), seed=77).random(10_000)
    fresh = {k: VARIABLES[k].from_unit(*drag_model.ranges[k], unit[:, j]) for j, k in enumerate(names)}
    gap = np.abs(table.probability(fresh) - drag_model.probability(fresh)).max()
    assert gap <= table.error["bound"] and table.error["bound"] <= 1e-5
    for got, want in zip(table.band(fresh), drag_model.band(fresh)):
        assert np.abs(got - want).max() <= 1e-9
    beyond = {"viscosity": np.array([0.3])}  # outside the training range: refused, as on any axis
    assert table.outside(beyond) == ["viscosity"]


def test_multilinear_keeps_a_stack_of_grids_apart():
    rng = np.random.default_rng(3)
    stack = rng.uniform(size=(4, 3, 5))
    points = rng.uniform(0, 1, size=(50, 2)) * (np.array([3, 5]) - 1)
    together = multilinear(stack, points, leading=1)
    assert together.shape == (4, 50)
    for k in range(4):
        assert np.allclose(together[k], multilinear(stack[k], points), rtol=0, atol=1e-15)
