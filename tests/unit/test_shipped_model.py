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

from fiberdesign.surrogate.dataset import dataset_hash, gather, shipped_run_roots, training_rows
from fiberdesign.surrogate.model import default_model_path, load_model
from fiberdesign.surrogate.table import file_sha256, load_table, table_path
from fiberdesign.surrogate.variables import VARIABLES

RESOLVED_IN_ONE_WAY_RUNS = ("loading", "stiffness", "rate", "viscosity")
GEOMETRY = ("fiber_length", "restriction_diameter")  # the geometry campaign's axes (issue 25, eq. 8's signs)
DATA = Path(__file__).parents[2] / "data"
SHIPPED_RUNS = shipped_run_roots(DATA)  # as `make model` trains it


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
    assert {"loading", "stiffness", "rate", "viscosity", "cohesion", *GEOMETRY} <= set(model.ranges)
    names, mesh = _grid(model.ranges)
    p = answer.probability({k: m.ravel() for k, m in zip(names, mesh)}).reshape(mesh[0].shape)
    for axis, name in enumerate(names):
        step = VARIABLES[name].sign * np.diff(p, axis=axis)
        assert step.min() >= -1e-12, f"{source}: P falls against Table 3 along {name} by {-step.min():.3g}"
        if name in RESOLVED_IN_ONE_WAY_RUNS + GEOMETRY:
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
    ln of the expected plugs, multilinear for the pairwise hazard, so the difference is float32 round-off: the
    geometry's two inputs share the fiber length's axis and are not paired, features.UNPAIRED);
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


@pytest.mark.parametrize("rate", [0.2, 0.4, 0.6])
def test_least_loading_is_where_p_first_reaches_0_9(shipped, rate):
    """Reference: P's own crossing. P rises with the loading by construction, so the least loading L has
    P(L) >= 0.9 > P(L (1 - 1e-6)); tolerance 1e-6 of L (the refined bracket is 3e-8 wide)."""
    from fiberdesign.surrogate.envelope import check_design

    _, model = shipped
    result = check_design(model, {"rate": rate, "viscosity": 0.06})
    least = result.least_loading_p90
    assert least is not None
    point = {k: [v] for k, v in result.values.items()}
    assert model.probability({**point, "loading": [least]})[0] >= 0.9
    assert model.probability({**point, "loading": [least * (1 - 1e-6)]})[0] < 0.9


def test_the_envelope_shows_the_fig14_seeds_beside_the_model(shipped):
    """The default plane (loading x rate at 60 cP) holds the Fig. 14 study's 12 cells, run with 12 or more
    seeds each (studies/results/fig14_zone): each is shown with k/n and its exact binomial interval (reference:
    scipy.stats.binomtest, to 1e-12) beside the model's P and band at the same values."""
    from scipy.stats import binomtest

    from fiberdesign.surrogate.envelope import envelope

    _, model = shipped
    env = envelope(model, "loading", "rate", {"viscosity": 0.06}, n=10)
    cells = {(round(r["loading"], 6), round(r["rate"], 6)) for r in env.seed_spread}
    assert {(l, r) for l in (5.0, 7.5, 10.0, 15.0, 20.0, 30.0) for r in (1.0, 2.0)} <= cells
    for row in env.seed_spread:
        assert row["n"] >= 2 and 0 <= row["k"] <= row["n"]
        exact = binomtest(row["k"], row["n"]).proportion_ci(0.95, method="exact")
        assert row["seeds_low"] == pytest.approx(exact.low, abs=1e-12)
        assert row["seeds_high"] == pytest.approx(exact.high, abs=1e-12)
        assert row["model_low"] <= row["model_p"] <= row["model_high"]
    fixed_cohesion = envelope(model, "loading", "rate", {"viscosity": 0.06, "cohesion": 50.0}, n=10)
    assert not {(round(r["loading"], 6), round(r["rate"], 6)) for r in fixed_cohesion.seed_spread} & cells


def test_a_check_at_a_0_40_in_perforation_with_a_10_mm_fiber_is_inside_the_training_ranges(shipped):
    """Issue 25: the geometry campaign spans 0.2-0.6 in and 6-20 mm, so a user with 0.40 in perforations or a
    shorter fiber gets an answer without an extrapolation warning, and the answer moves with them the way the
    paper's eq. 8 says (beta = D_floc / D_t: a larger hole bridges less, a longer fiber more)."""
    from fiberdesign.surrogate.envelope import check_design

    _, model = shipped
    point = {"loading": 15.0, "rate": 1.0, "viscosity": 0.06}
    at_040 = check_design(model, {**point, "restriction_diameter": 0.40 * 0.0254, "fiber_length": 0.010})
    assert not at_040.warnings, at_040.warnings
    at_025 = check_design(model, {**point, "restriction_diameter": 0.25 * 0.0254, "fiber_length": 0.010})
    longer = check_design(model, {**point, "restriction_diameter": 0.40 * 0.0254, "fiber_length": 0.018})
    assert at_040.probability < at_025.probability and at_040.probability < longer.probability
