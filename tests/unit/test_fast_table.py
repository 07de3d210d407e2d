"""The fast table of a gated hazard whose inputs bend along an axis (the drag viscosity): its band."""

import numpy as np
import pytest

from fiberdesign import Scene
from surrogate.features import physics_features
from surrogate.model import Surrogate
from surrogate.table import bending_axes, build_table, multilinear
from surrogate.training import CANDIDATES, feature_table, make_classifier
from surrogate.variables import VARIABLES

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


def test_the_refit_parts_bend_along_rate_and_viscosity_only(drag_model):
    """ln mu_d = ln mu + ln f(rho U d / mu): it bends along the rate and the viscosity, and every other input
    of the hazard is linear in its axis's log (or, for the cohesion, even) scale."""
    names = list(drag_model.ranges)
    bends = bending_axes(lambda v: np.concatenate(drag_model.member_gate_parts(v), axis=0), names,
                         drag_model.ranges)
    assert dict(zip(names, bends)) == {"loading": False, "stiffness": False, "rate": True, "viscosity": True,
                                       "cohesion": False}


def test_the_tables_band_follows_the_models_at_points_it_was_not_built_on(drag_model):
    """Reference: the model's own band (percentiles of its refits' P at the point). Tolerance: the band
    tolerance the table was built to (0.05) at 512 fresh points; corner values alone missed by 0.4 on the
    shipped data."""
    from scipy.stats import qmc

    table = build_table(drag_model, probes=1024)
    assert table.error["within_tolerance"] and table.error["band_max_abs"] <= 0.05
    shape = table.member_eta.shape[1:]
    assert shape[0] == shape[1] == shape[4] == 2 and shape[2] == shape[3] > 2  # nodes where the parts bend
    names = list(drag_model.ranges)
    unit = qmc.Sobol(len(names), seed=77).random(512)
    fresh = {k: VARIABLES[k].from_unit(*drag_model.ranges[k], unit[:, j]) for j, k in enumerate(names)}
    for got, want in zip(table.band(fresh), drag_model.band(fresh)):
        assert np.abs(got - want).max() <= 0.05


def test_multilinear_keeps_a_stack_of_grids_apart():
    rng = np.random.default_rng(3)
    stack = rng.uniform(size=(4, 3, 5))
    points = rng.uniform(0, 1, size=(50, 2)) * (np.array([3, 5]) - 1)
    together = multilinear(stack, points, leading=1)
    assert together.shape == (4, 50)
    for k in range(4):
        assert np.allclose(together[k], multilinear(stack[k], points), rtol=0, atol=1e-15)
