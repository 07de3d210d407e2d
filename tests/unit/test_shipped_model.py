"""The shipped model (data/bridging_model.skops): made from the shipped runs (the campaign and the exported
studies, data/studies), Table 3 everywhere.

Reference for the trends: the paper's Table 3 (loading, fiber stiffness and cohesion up => bridging up;
rate and viscosity up => bridging down). Tolerance: none -- P may not move against a sign by more than
round-off (1e-12) between neighbouring nodes of a 6-point-per-axis grid over the training ranges. P must
also rise (fall) somewhere along each variable that one-way runs resolve (loading, stiffness, rate,
viscosity: the "Bridging run" Table 3 sweeps). Cohesion was not resolved there (p = 0.18 and 0.23) nor in
the campaign (unconstrained logistic weight -0.19 per s.d., bootstrap 95 % -0.98 to 0.54), so the model
may be flat in it -- not fall.
"""

from pathlib import Path

import numpy as np
import pytest

from surrogate.dataset import dataset_hash, gather, training_rows
from surrogate.model import default_model_path, load_model
from surrogate.table import file_sha256, load_table, table_path
from surrogate.variables import VARIABLES

RESOLVED_IN_ONE_WAY_RUNS = ("loading", "stiffness", "rate", "viscosity")
DATA = Path(__file__).parents[2] / "data"
SHIPPED_RUNS = [DATA / "campaign", *sorted((DATA / "studies").glob("*"))]  # as `make model` trains it


@pytest.fixture(scope="module")
def shipped():
    path = default_model_path()
    assert path.is_file(), f"no shipped model at {path}: make model"
    return path, load_model(path)


def _grid(ranges, n=6):
    axes = [np.geomspace(lo, hi, n) if VARIABLES[k].log_axis and lo > 0 else np.linspace(lo, hi, n)
            for k, (lo, hi) in ranges.items()]
    return list(ranges), np.meshgrid(*axes, indexing="ij")


@pytest.mark.parametrize("source", ["model", "table"])
def test_all_five_table3_trends_hold_at_every_grid_point(shipped, source):
    path, model = shipped
    answer = model if source == "model" else load_table(table_path(path), file_sha256(path))
    assert {"loading", "stiffness", "rate", "viscosity", "cohesion"} <= set(model.ranges)
    names, mesh = _grid(model.ranges)
    p = answer.probability({k: m.ravel() for k, m in zip(names, mesh)}).reshape(mesh[0].shape)
    for axis, name in enumerate(names):
        step = VARIABLES[name].sign * np.diff(p, axis=axis)
        assert step.min() >= -1e-12, f"{source}: P falls against Table 3 along {name} by {-step.min():.3g}"
        if name in RESOLVED_IN_ONE_WAY_RUNS:
            assert step.max() > 0, f"{source}: P does not respond to {name} anywhere on the grid"


def test_shipped_model_is_made_from_the_shipped_runs(shipped):
    path, model = shipped
    table = gather(SHIPPED_RUNS).table
    assert model.card["training_data_sha256"] == dataset_hash(table), "data/ model is stale: make model"
    runs = training_rows(table)
    made_by = model.card["made_by"]
    assert model.card["runs"] == len(runs)
    assert made_by.startswith("fiberdesign train") or (made_by.startswith("fiberdesign sample") and "--adaptive" in made_by)
    share = model.card["bridged_share"]
    assert 0.25 <= share <= 0.75, f"bridged share {share:.2f}: each outcome must be at least a quarter"
    assert load_table(table_path(path), file_sha256(path)).error["max_abs"] <= 0.02


def test_the_fast_table_answers_as_the_model_on_ten_thousand_points_and_refuses_outside(shipped):
    """10⁴ Sobol points inside the training box: the table's P within its tolerance of the model's (it stores
    ln of the expected plugs, multilinear for the pairwise hazard, so the difference is float32 round-off);
    outside the box the table refuses and the CLI answers from the model (tests/unit/test_surrogate_workflow)."""
    from scipy.stats import qmc

    from fiberdesign import InputError

    path, model = shipped
    table = load_table(table_path(path), file_sha256(path))
    names = list(model.ranges)
    unit = qmc.Sobol(len(names), seed=2026).random(10_000)
    values = {n: VARIABLES[n].from_unit(*model.ranges[n], unit[:, j]) for j, n in enumerate(names)}
    difference = np.abs(table.probability(values) - model.probability(values))
    assert difference.max() <= table.error["bound"] <= table.error["tolerance"], difference.max()  # what it prints
    low, high = table.band(values)
    exact_low, exact_high = model.band(values)
    assert max(np.abs(low - exact_low).max(), np.abs(high - exact_high).max()) <= table.error["band_tolerance"]
    beyond = {**{n: v[:3] for n, v in values.items()}, "loading": np.array([40.0, 50.0, 60.0])}
    with pytest.raises(InputError, match="loading must be values inside the training range for the fast table"):
        table.probability(beyond)
