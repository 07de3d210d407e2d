"""A campaign over the fiber length and the restriction diameter, and a surrogate trained over them (issue 25,
item 3), on synthetic run folders drawn from a known rule: training offers only the forms with the geometry's
groups (ln L/D_t, ln L/d), the model is monotone in both as beta is (longer fibers and smaller holes bridge
more), and its answers follow the rule."""

import numpy as np
import pandas as pd
import pytest

from fiberdesign import Scene
from fiberdesign.surrogate.dataset import gather
from fiberdesign.surrogate.envelope import check_design
from fiberdesign.surrogate.plan import SamplingPlan
from fiberdesign.surrogate.training import monotone_violations, train

BASE = Scene().replace(fiber__stiffness_calibration=59.5, operation__fiber_loading=15.0)
RANGES = {"loading": {"low": "7.5 g/L", "high": "30 g/L"}, "stiffness": {"low": "2 MPa", "high": "6 MPa"},
          "rate": {"low": "0.5 kg/s", "high": "2 kg/s"}, "viscosity": {"low": "12 cP", "high": "200 cP"},
          "restriction_diameter": {"low": "0.2 in", "high": "0.6 in"},
          "fiber_length": {"low": "6 mm", "high": "20 mm"}}


def truth(loading, length, hole):
    """logit = 2 ln(loading / 15 g/L) + 4 ln((L / D_t) / 1.5): bridging rises with L/D_t and the loading."""
    return 1 / (1 + np.exp(-(2 * np.log(loading / 15.0) + 4.0 * np.log(length / hole / 1.5))))


@pytest.fixture(scope="module")
def campaign(tmp_path_factory, save_synthetic_run):
    folder = tmp_path_factory.mktemp("geometry")
    root = folder / "runs"
    BASE.to_toml(folder / "base.toml")
    plan = SamplingPlan.from_dict({"plan": {"base": "base.toml", "points": 256, "sampler_seed": 5},
                                   "variables": RANGES}, root=folder)
    rng = np.random.default_rng(2)
    design = plan.design()
    for i, _, scene in plan.scenes():
        assert scene.fiber.length == pytest.approx(design.fiber_length[i])  # the plan moves the geometry
        assert scene.geometry.restriction_diameter == pytest.approx(design.restriction_diameter[i])
        p = truth(design.loading[i], design.fiber_length[i], design.restriction_diameter[i])
        save_synthetic_run(root / f"run{i:03d}", scene, "permanent" if rng.uniform() < p else "none")
    return root


@pytest.fixture(scope="module")
def trained(campaign):
    gathered = gather([campaign])
    return train(gathered.table, gathered.base, repeats=1, bootstrap_draws=20, noise_draws=0)[:2]


def test_a_model_trained_over_the_geometry_is_monotone_in_it_and_follows_the_rule(trained):
    model, comparison = trained
    forms = comparison[comparison.family != "threshold"].candidate
    assert model.feature_set.endswith("+geometry") and forms.str.endswith("+geometry").all()
    assert {"fiber_length", "restriction_diameter"} <= set(model.ranges)
    ranges = {k: model.ranges[k] for k in ("fiber_length", "restriction_diameter", "loading")}
    assert max(monotone_violations(model, ranges).values()) <= 1e-9  # beta's signs on a Sobol grid
    inside = {"loading": 15.0, "stiffness": 3.7e6, "rate": 1.0, "viscosity": 0.06}
    lengths, holes = (0.008, 0.012, 0.018), (0.014, 0.0095, 0.006)
    p_length = [check_design(model, {**inside, "fiber_length": L, "restriction_diameter": 0.0095}).probability
                for L in lengths]
    p_hole = [check_design(model, {**inside, "fiber_length": 0.012, "restriction_diameter": D}).probability
              for D in holes]
    assert p_length[0] < p_length[1] < p_length[2] and p_hole[0] < p_hole[1] < p_hole[2]
    want = [truth(15.0, L, 0.0095) for L in lengths] + [truth(15.0, 0.012, D) for D in holes]
    assert np.abs(np.subtract(p_length + p_hole, want)).max() < 0.2, (p_length, p_hole, want)


def test_the_envelope_over_fiber_length_and_restriction_diameter_marks_the_papers_point(trained, tmp_path):
    """P over L x D_t rises with L and falls with D_t everywhere on the grid, and the plot marks the paper's
    Table 4 set-up (15 mm fibers, a 0.25 in restriction), which lies inside the box."""
    import matplotlib

    matplotlib.use("Agg")
    from fiberdesign.surrogate.envelope import envelope, mark_paper_point, write_envelope

    model = trained[0]
    env = envelope(model, x="fiber_length", y="restriction_diameter", n=12,
                   fixed={"loading": 15.0, "rate": 1.0, "viscosity": 0.06, "stiffness": 3.7e6})
    p = env.probability  # rows: restriction diameter, columns: fiber length
    assert np.diff(p, axis=1).min() >= -1e-12 and np.diff(p, axis=0).max() <= 1e-12
    assert p.min() < 0.2 and p.max() > 0.8  # the box spans both answers, as the rule does
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    assert mark_paper_point(ax, env)
    (x,), (y,) = ax.lines[-1].get_data()
    assert (x, y) == pytest.approx((15.0, 0.25))  # shown in mm and in
    plt.close(fig)
    png, rows = write_envelope(env, tmp_path / "env")
    assert png.stat().st_size > 10_000 and rows


def test_the_chosen_geometry_form_is_found_among_the_forms_train_compared(trained, campaign):
    """benchmarks/holdout.py and studies/seed_noise.py refit the chosen form by its name: a geometry model's is
    a `+geometry` name that CANDIDATES alone does not hold, so they look it up in training.candidates_for."""
    from fiberdesign.surrogate.training import CANDIDATES, candidates_for

    model = trained[0]
    assert model.card["candidate"] not in CANDIDATES
    spec = candidates_for(CANDIDATES, gather([campaign]).table)[model.card["candidate"]]
    assert spec["features"] == model.feature_set


def test_the_holdout_benchmark_reads_the_least_loading_along_the_restriction_diameter(trained, tmp_path):
    """benchmarks/holdout.py's geometry rows: the model's least loading where P = 1/2 (reference: the rule's
    own, 15 g/L x ((L/D_t) / 1.5)^-2, tolerance 35 %) and the direct runs' logistic fit of a ladder drawn from
    the rule, and its figure."""
    import importlib.util
    import sys
    from pathlib import Path

    spec = importlib.util.spec_from_file_location("bench_holdout", Path("benchmarks/holdout.py"))
    holdout = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = holdout
    spec.loader.exec_module(holdout)
    model = trained[0]
    point = {"loading": 15.0, "stiffness": 3.7e6, "rate": 1.0, "viscosity": 0.06, "cohesion": 0.0,
             "fiber_length": 0.015}
    rng = np.random.default_rng(3)
    rows = []
    for diameter in (0.3, 0.4):
        D = diameter * 0.0254
        ladder = pd.DataFrame({"loading": np.repeat([7.5, 15.0, 30.0], 40), "restriction_diameter": D})
        ladder["bridged"] = rng.uniform(size=len(ladder)) < truth(ladder.loading, 0.015, D)
        row = holdout.least_loading_row(model, {**point, "restriction_diameter": D}, ladder, "geometry",
                                        "restriction_diameter")
        rule = 15.0 * (0.015 / D / 1.5) ** -2
        assert row["restriction_diameter_in"] == pytest.approx(diameter)
        assert row["model_least_loading_g_per_L"] == pytest.approx(rule, rel=0.35)
        assert row["direct_least_loading_g_per_L"] == pytest.approx(rule, rel=0.35)
        assert row["model_95_low"] <= row["model_least_loading_g_per_L"] <= row["model_95_high"]
        rows.append(row)
    assert rows[0]["model_least_loading_g_per_L"] < rows[1]["model_least_loading_g_per_L"]  # a wider hole
    holdout._plot_geometry(model, point, rows, tmp_path / "geometry.png")
    assert (tmp_path / "geometry.png").stat().st_size > 10_000
    # a fiber-length ladder (studies/geometry.py --lengths; LEAST_LOADING_ALONG's geometry_length): the rule's
    # least loading falls as the fibers lengthen, and the rows name the length in mm
    assert holdout.LEAST_LOADING_ALONG[holdout.GEOMETRY_LENGTH] == "fiber_length"
    at_hole = {**point, "restriction_diameter": 0.3 * 0.0254}
    rows = []
    for length in (0.012, 0.018):
        ladder = pd.DataFrame({"loading": np.repeat([7.5, 15.0, 30.0], 40), "fiber_length": length})
        ladder["bridged"] = rng.uniform(size=len(ladder)) < truth(ladder.loading, length, 0.3 * 0.0254)
        row = holdout.least_loading_row(model, {**at_hole, "fiber_length": length}, ladder, "geometry_length",
                                        "fiber_length")
        assert row["fiber_length_mm"] == pytest.approx(length * 1e3)
        assert row["model_least_loading_g_per_L"] == pytest.approx(15.0 * (length / 0.00762 / 1.5) ** -2, rel=0.35)
        rows.append(row)
    assert rows[0]["model_least_loading_g_per_L"] > rows[1]["model_least_loading_g_per_L"]  # longer fibers
    holdout._plot_geometry(model, at_hole, rows, tmp_path / "geometry_length.png", "fiber_length")
    assert (tmp_path / "geometry_length.png").stat().st_size > 10_000


def test_the_fast_table_of_a_geometry_model_is_within_its_tolerance(trained):
    """Six axes (the four design variables and the two of the geometry): the fast table meets the 0.02 it is
    built to (reference: the exact model at 4096 Sobol points), and with a cap of 100 000 cells it starts
    from 5 nodes an axis instead of 9 (9^6 = 531 441 would pass the cap) and still reports its error."""
    from fiberdesign.surrogate.table import build_table

    model = trained[0]
    table = build_table(model, probes=1024)
    assert len(table.names) == 6 and table.error["within_tolerance"], table.error
    small = build_table(model, max_cells=100_000, probes=256)
    assert small.error["nodes_per_axis"] == 5 and small.error["max_abs"] < 0.2
