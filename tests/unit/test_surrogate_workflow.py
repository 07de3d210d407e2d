"""train -> model file -> envelope and check, on synthetic run folders with a known bridging rule."""

import json

import numpy as np
import pandas as pd
import pytest

from fiberdesign import InputError, Scene
from fiberdesign.cli import main
from fiberdesign.outcome import OutcomeCriteria
from fiberdesign.run import RunResult
from fiberdesign.surrogate.dataset import build_dataset, dataset_hash
from fiberdesign.surrogate.envelope import check_design, envelope
from fiberdesign.surrogate.features import physics_features
from fiberdesign.surrogate.model import load_model
from fiberdesign.surrogate.plan import SamplingPlan
from fiberdesign.surrogate.training import monotone_violations
from fiberdesign.surrogate.variables import VARIABLES

BASE = Scene().replace(fiber__stiffness_calibration=59.5, operation__fiber_loading=15.0)
RANGES = {"loading": {"low": "2 g/L", "high": "30 g/L"}, "stiffness": {"low": "0.5 MPa", "high": "50 MPa"},
          "rate": {"low": "0.1 kg/s", "high": "2 kg/s"}, "viscosity": {"low": "1 cP", "high": "200 cP"},
          "cohesion": {"low": 0, "high": 100, "scale": "linear"}}


def _truth(features):
    """A monotone rule: logit = 2.5 ln(S / 300) + 2 ln(loading / 8) + cohesion / 100."""
    return 1 / (1 + np.exp(-(2.5 * np.log(features.elastoviscous / 300) + 2 * np.log(features.volume_fraction
                                                                                      * 1400 / 8)
                             + features.cohesion / 100)))


@pytest.fixture(scope="module")
def campaign(tmp_path_factory):
    """160 synthetic run folders (scene.toml + result.json) drawn from the rule, one failed."""
    root = tmp_path_factory.mktemp("campaign") / "runs"
    plan = SamplingPlan.from_dict({"plan": {"points": 160, "sampler_seed": 3}, "variables": RANGES})
    plan = SamplingPlan(base=BASE, ranges=plan.ranges, points=160, sampler_seed=3)
    rng = np.random.default_rng(0)
    for i, _, scene in plan.scenes():
        values = {k: [v] for k, v in plan.design().iloc[i].items()}
        p = float(_truth(physics_features(values, BASE).assign(cohesion=scene.fiber.cohesion)).iloc[0])
        outcome = "permanent" if rng.uniform() < p else "none"
        meta = {"fibers_injected": 100, "wall_time_s": 1.0, "simulated_time_s": 0.5, "timestep_s": 1e-7,
                "fiberdesign_version": "test", "criteria": OutcomeCriteria().as_dict()}
        if i == 7:
            (root / f"run{i:03d}").mkdir(parents=True)
            scene.to_toml(root / f"run{i:03d}" / "scene.toml")
            (root / f"run{i:03d}" / "failed.json").write_text(json.dumps({"reason": "SimulationUnstable: test"}))
            continue
        RunResult(outcome, 0.1 if outcome == "permanent" else None, 5, pd.DataFrame(), scene, meta).save(
            root / f"run{i:03d}")
    return root


def test_dataset_lists_every_run_with_features_and_a_stable_hash(campaign):
    table = build_dataset([campaign])
    assert len(table) == 160 and (table.outcome == "failed").sum() == 1
    assert "SimulationUnstable" in table.reason[table.outcome == "failed"].iloc[0]
    assert {"loading_g_per_L", "viscosity_cP", "beta", "elastoviscous", "reynolds_throat"} <= set(table.columns)
    assert table.loading_g_per_L.between(2, 30).all()
    assert dataset_hash(table) == dataset_hash(table.sample(frac=1, random_state=1))
    assert dataset_hash(table) != dataset_hash(table.assign(outcome=table.outcome[::-1].to_numpy()))


@pytest.fixture(scope="module")
def trained(campaign, tmp_path_factory):
    """`fiberdesign train` on the synthetic campaign, once for the tests below."""
    model_path = tmp_path_factory.mktemp("model") / "model.skops"
    assert main(["train", str(campaign), "--out", str(model_path), "--repeats", "1", "--bootstrap", "60"]) == 0
    return model_path


def test_train_then_envelope_and_check_from_the_cli(trained, tmp_path, capsys):
    model_path = trained
    card = json.loads((model_path.parent / "model.card.json").read_text())
    assert card["runs"] == 159 and card["runs_failed"] == 1 and len(card["training_data_sha256"]) == 64
    assert card["cv"]["balanced_accuracy"] > 0.75 and card["cv"]["brier"] < 0.2  # the rule has noise
    comparison = pd.read_csv(model_path.parent / "model.comparison.csv")
    assert {"logistic", "boosting", "gp", "threshold"} <= set(comparison.family)
    assert (model_path.parent / "model.learning_curve.png").is_file()
    assert (model_path.parent / "model.dataset.csv").is_file()

    out = tmp_path / "env"
    assert main(["envelope", "--x", "loading", "--y", "rate", "--fix", "viscosity=60cP", "stiffness=3.7MPa",
                 "--model", str(model_path), "--out", str(out), "--n", "40"]) == 0
    boundary = pd.read_csv(out / "boundary.csv")
    assert (out / "envelope.png").is_file() and len(boundary) > 5
    capsys.readouterr()
    assert main(["check", "--loading", "12g/L", "--rate", "0.8kg/s", "--viscosity", "60cP", "--model",
                 str(model_path), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert 0 <= result["probability"] <= 1 and len(result["nearest_runs"]) == 3
    # what "bridge" means is the rule the labels followed, recorded in the card at training
    assert card["label_rule"] == OutcomeCriteria().as_dict()
    assert result["bridge_means"] == OutcomeCriteria().meaning()
    assert not any("another outcome rule" in w for w in result["warnings"])
    assert main(["check", "--loading", "12 furlongs", "--model", str(model_path)]) == 2
    assert "--loading" in capsys.readouterr().err


def test_the_fitted_model_keeps_table3_on_a_grid_and_checks_a_design(trained):
    model = load_model(trained)
    assert max(monotone_violations(model, {k: v for k, v in model.ranges.items()}).values()) == 0.0
    env = envelope(model, "loading", "rate", {"viscosity": 0.06}, n=30)
    p = env.probability
    assert np.all(np.diff(p, axis=1) >= -1e-12) and np.all(np.diff(p, axis=0) <= 1e-12)  # up with loading, down with rate
    check = check_design(model, {"loading": 12.0, "rate": 0.8, "viscosity": 0.06}, runs=model.run_columns)
    if check.least_loading_p90 is not None:
        at = model.probability({**{k: [v] for k, v in check.values.items()}, "loading": [check.least_loading_p90]})
        assert at[0] >= 0.9 - 1e-6
    far = check_design(model, {"loading": 60.0, "rate": 0.2, "viscosity": 0.5})
    assert any("outside the training range" in w for w in far.warnings)
    # beyond the laminar flow model the runs kept to (4 m_dot / (pi D_t mu) = 1e6 here): refused, not answered
    with pytest.raises(InputError, match=r"design point must be a throat Reynolds number .* <= 1\.5e\+04.*got "
                       r"'1e\+06'"):
        check_design(model, {"loading": 60.0, "rate": 5.0, "viscosity": 0.001})
    with pytest.raises(InputError, match="--y must be a variable other than --x"):
        envelope(model, "loading", "loading")
    with pytest.raises(InputError, match="--y must be a variable the model was trained over; got 'fiber_length'"):
        envelope(model, "loading", "fiber_length")  # the option named, not the variable as if it were one


def test_a_model_whose_labels_follow_another_rule_says_so_beside_its_answer(trained):
    """A card recording another label rule than new runs use (or none: a model trained before the record,
    on the first rule's labels) gives that rule's meaning with P and a warning naming both rules."""
    from fiberdesign.outcome import FIRST_RULE

    model = load_model(trained)
    other = OutcomeCriteria(confirm_time=0.5, quiet_outlet=True, quiet_end=True, full_pipe=True)
    for recorded, rule in ((other.as_dict(), other), (None, FIRST_RULE)):
        model.card = {k: v for k, v in model.card.items() if k != "label_rule"}
        if recorded is not None:
            model.card["label_rule"] = recorded
        check = check_design(model, {"loading": 12.0, "rate": 0.8, "viscosity": 0.06})
        assert check.bridge_means == rule.meaning() and "held 0.5 s" in other.meaning()
        warned = [w for w in check.warnings if "another outcome rule" in w]
        assert bool(warned) == (rule != OutcomeCriteria())
        assert all(rule.meaning() in w and OutcomeCriteria().meaning() in w for w in warned)


def test_adaptive_proposals_sit_where_the_interval_is_widest_and_spread_out(trained):
    from fiberdesign.surrogate.adaptive import propose

    model = load_model(trained)
    plan = SamplingPlan(base=BASE, ranges=SamplingPlan.from_dict({"variables": RANGES}).ranges,
                        max_throat_reynolds=15000)
    points = propose(plan, model, 12)
    assert len(points) == 12
    low, high = model.band(plan.design())
    assert points.interval_width.mean() > (high - low).mean()  # wider intervals than the plan's own points
    assert np.allclose(points.interval_width, np.subtract(*model.band(points)[::-1]))
    unit = np.column_stack([r.to_unit(points[r.name]) for r in plan.ranges])
    gaps = [np.linalg.norm(a - b) for i, a in enumerate(unit) for b in unit[i + 1:]]
    assert min(gaps) >= 0.08
    assert (physics_features(points, BASE).reynolds_throat <= 15000).all()


def test_python_api_check_and_envelope_take_units(trained, tmp_path):
    import fiberdesign

    result = fiberdesign.check_design(loading="12 g/L", rate="0.8 kg/s", viscosity="60 cP", model=trained)
    assert 0 <= result.probability <= 1 and result.values["loading"] == pytest.approx(12.0)
    env = fiberdesign.envelope("loading", "viscosity", model=trained, n=20, out=tmp_path, rate="1 kg/s")
    assert env.probability.shape == (20, 20) and (tmp_path / "envelope.png").is_file()
    with pytest.raises(InputError, match="check_design must be one of loading"):
        fiberdesign.check_design(model=trained, colour="red")


def test_multilinear_interpolation_matches_scipy():
    """Reference: scipy.interpolate.RegularGridInterpolator (method "linear"), to round-off."""
    from scipy.interpolate import RegularGridInterpolator

    from fiberdesign.surrogate.table import multilinear

    rng = np.random.default_rng(4)
    grid = rng.uniform(size=(5, 4, 6))
    axes = [np.arange(n, dtype=float) for n in grid.shape]
    points = rng.uniform(0, 1, size=(500, 3)) * (np.array(grid.shape) - 1)
    points[:3] = [[0, 0, 0], [4, 3, 5], [4, 0, 2.5]]  # corners and faces
    assert np.allclose(multilinear(grid, points), RegularGridInterpolator(axes, grid)(points), rtol=0, atol=1e-12)
    assert multilinear(grid, np.array([[-1.0, 9.0, 2.0]]))[0] == pytest.approx(grid[0, 3, 2])  # held at the edge


def test_fast_table_answers_like_the_model_within_its_measured_error(trained, capsys):
    from scipy.stats import qmc

    from fiberdesign.surrogate.table import file_sha256, load_table, table_path

    model = load_model(trained)
    table = load_table(table_path(trained), file_sha256(trained))
    assert table.error["max_abs"] <= table.error["tolerance"] and table.error["verdict_agreement"] >= 0.99
    names = list(model.ranges)
    unit = qmc.Sobol(len(names), seed=99).random(512)  # points the table was not measured on
    values = {}
    for j, n in enumerate(names):
        low, high = model.ranges[n]
        values[n] = np.exp(np.log(low) + unit[:, j] * np.log(high / low)) if low > 0 else low + unit[:, j] * (high - low)
    assert np.max(np.abs(table.probability(values) - model.probability(values))) <= 2 * table.error["tolerance"]

    args = ["check", "--loading", "12g/L", "--rate", "0.8kg/s", "--viscosity", "60cP", "--model", str(trained), "--json"]
    capsys.readouterr()
    assert main(args) == 0
    fast = json.loads(capsys.readouterr().out)
    assert main(args + ["--exact"]) == 0
    exact = json.loads(capsys.readouterr().out)
    assert abs(fast["probability"] - exact["probability"]) <= table.error["max_abs"] + 1e-6
    assert fast["nearest_runs"] == exact["nearest_runs"]


def test_a_stale_table_is_refused_and_an_unvaried_variable_falls_back_to_the_exact_model(trained, tmp_path):
    """The rule (docs/input_and_output.md, "Model files"): a table that is not this model file's is refused, naming the
    remedies; --exact answers from the model itself."""
    import shutil

    from fiberdesign.surrogate.model import Surrogate, resolve_fast
    from fiberdesign.surrogate.table import ProbabilityTable, load_table, table_path

    copy = tmp_path / "model.skops"
    shutil.copy(trained, copy)
    shutil.copy(table_path(trained), table_path(copy))
    inside = {k: float(np.sqrt(lo * hi)) if lo > 0 else (lo + hi) / 2 for k, (lo, hi) in load_model(trained).ranges.items()}
    assert isinstance(resolve_fast(copy, inside), ProbabilityTable)
    outside = {**inside, "loading": 2 * load_model(trained).ranges["loading"][1]}
    assert isinstance(resolve_fast(copy, outside), Surrogate)  # no nodes there: the model answers, as the same model
    stale = load_table(table_path(copy))
    stale.model_sha256 = "0" * 64  # a table made from another model file
    stale.save(table_path(copy))
    with pytest.raises(InputError, match=r"table file .* must be the table of the model file beside it .*got "
                       r"'a table of another model' \(write it again from the model: fiberdesign table model.skops"):
        resolve_fast(copy)
    assert isinstance(resolve_fast(copy, exact=True), Surrogate)
    model = resolve_fast(trained, {"fiber_length": 0.02})
    assert not isinstance(model, ProbabilityTable)
    check = check_design(model, {"loading": 12.0, "fiber_length": 0.02})
    assert any("fiber_length" in w and "not trained over it" in w for w in check.warnings)


def test_seed_spread_counts_replicates_and_holds_a_point_out_whole(campaign):
    """Replicates: 10 design points x 5 seeds drawn from the known rule. The noise floor is the unbiased
    k(n-k)/(n(n-1)) per point (exact arithmetic), and grouped CV keeps a point's seeds in one fold."""
    from fiberdesign.surrogate.training import CANDIDATES, _cv, seed_spread

    table = build_dataset([campaign])
    table = table[table.outcome != "failed"].reset_index(drop=True)
    rng = np.random.default_rng(5)
    extra = []
    for i in range(10):
        row = table.iloc[i]
        p = float(_truth(pd.DataFrame([row])).iloc[0])
        for r in range(4):
            extra.append(row.to_dict() | {"run": f"rep{i}_{r}", "bridged": bool(rng.uniform() < p)})
    table = pd.concat([table, pd.DataFrame(extra)], ignore_index=True)
    points, summary = seed_spread(table, CANDIDATES["logistic/physics"], draws=100)
    assert summary["points"] == 10 and summary["runs"] == 50 and len(points) == 10
    for r in points.itertuples():
        k, n = r.bridged, r.runs
        assert r.noise_brier == pytest.approx(k * (n - k) / (n * (n - 1)))
        assert r.wilson_low <= k / n <= r.wilson_high
    assert 0 <= summary["noise_brier"] <= 0.25 and 0 <= summary["model_brier"] <= 1
    for train, test in _cv(table, 2, 0):
        assert not set(table.design_point.iloc[train]) & set(table.design_point.iloc[test])
    # the strict test, "as good as each point's true p": excess = model - floor, its interval, chi² of the counts
    assert summary["excess_brier"] == pytest.approx(summary["model_brier"] - summary["noise_brier"])
    low, high = summary["excess_brier_ci"]
    assert low <= summary["excess_brier"] <= high
    P = points.cv_probability.clip(1e-6, 1 - 1e-6)  # as the summary: a P of 0 or 1 would divide by 0
    chi2 = ((points.bridged - points.runs * P) ** 2 / (points.runs * P * (1 - P))).sum()
    assert summary["calibration_chi2"] == pytest.approx(chi2)
    from scipy.stats import chi2 as chi2_dist

    assert summary["calibration_p_value"] == pytest.approx(chi2_dist.sf(chi2, 10))
    assert summary["within_floor"] == (low <= 0 and summary["calibration_p_value"] >= 0.05)
    # the parametric bootstrap: 100 draws, each p-value (1 + #{null >= observed}) / 101
    assert summary["bootstrap_draws"] == 100
    assert summary["within_noise"] == (summary["bootstrap_excess_p_value"] >= 0.05
                                       and summary["bootstrap_chi2_p_value"] >= 0.05)
    # outcomes drawn from the rule: the model learnt from the other points is within their noise, both ways
    assert summary["within_floor"] and summary["within_noise"], summary
    # the same points with outcomes against the rule (each seed bridges with 1 - p): within neither
    flipped = table.copy()
    replicated = flipped.run.str.startswith("rep") | flipped.design_point.isin(points.design_point)
    truth = _truth(flipped[replicated])
    flipped.loc[replicated, "bridged"] = rng.uniform(size=int(replicated.sum())) < 1 - truth.to_numpy()
    _, against = seed_spread(flipped, CANDIDATES["logistic/physics"], draws=100)
    assert not against["within_floor"] and against["calibration_p_value"] < 0.05, against
    assert not against["within_noise"] and against["bootstrap_chi2_p_value"] < 0.05, against


def test_bootstrap_verdict_counts_the_draws_at_least_as_far_as_observed():
    """Null draws with excess Brier 0, 0.01, 0.03, 0.05 and chi² 5, 9, 12, 30 (one point each, k of 5):
    observed excess 0.02 -> (1 + 2) / 5 = 0.6; observed chi² 20 -> (1 + 1) / 5 = 0.4; within the noise.
    Observed chi² 31: (1 + 0) / 5 = 0.2; with 40 draws at chi² 5 and one observed at 31, 1 / 41 < 0.05."""
    from fiberdesign.surrogate.training import bootstrap_verdict

    def draw(excess, chi2):  # one point, n = 5, P = 0.5, k chosen so (k - 2.5)² / 1.25 = chi2
        k = 2.5 + np.sqrt(chi2 * 1.25)
        return pd.DataFrame({"design_point": ["a"], "bridged": [k], "runs": [5], "cv_probability": [0.5],
                             "model_brier": [0.2 + excess], "noise_brier": [0.2]})

    null = [draw(e, c) for e, c in zip((0, 0.01, 0.03, 0.05), (5, 9, 12, 30))]
    verdict = bootstrap_verdict({"excess_brier": 0.02, "calibration_chi2": 20}, null)
    assert verdict["bootstrap_excess_p_value"] == pytest.approx(0.6)
    assert verdict["bootstrap_chi2_p_value"] == pytest.approx(0.4)
    assert verdict["bootstrap_excess_brier_mean"] == pytest.approx(0.0225)
    assert verdict["within_noise"]
    assert bootstrap_verdict({"excess_brier": 0.0, "calibration_chi2": 31}, null)["bootstrap_chi2_p_value"] == 0.2
    far = bootstrap_verdict({"excess_brier": 0.0, "calibration_chi2": 31}, [draw(0, 5)] * 40)
    assert far["bootstrap_chi2_p_value"] == pytest.approx(1 / 41) and not far["within_noise"]
    # a subset of the points: only its rows count
    two = [pd.concat([d, draw(0, 100).assign(design_point="b")]) for d in null]
    assert bootstrap_verdict({"excess_brier": 0.02, "calibration_chi2": 20}, two, subset={"a"}) == verdict


def test_seed_vote_scores_each_run_by_the_other_seeds_majority():
    """Balanced accuracy of 'the other seeds' majority' from counts: k = 4 of 5 bridged: the 4 bridged runs
    see 3/4 (right), the other sees 4/4 (wrong); k = 3 of 5: bridged runs see 2/4 (a tie, 1/2), the others 3/4
    (wrong); k = 0 of 5: all right. Bridged recall (4 + 3/2) / 7, not-bridged recall 5 / 8. The model's P
    (0.7, 0.4, 0.2): bridged recall 4/7, not-bridged (2 + 5) / 8."""
    from fiberdesign.surrogate.training import spread_summary

    points = pd.DataFrame({"bridged": [4, 3, 0], "runs": [5, 5, 5], "cv_probability": [0.7, 0.4, 0.2],
                           "model_brier": [0.1, 0.2, 0.05], "noise_brier": [0.2, 0.3, 0.0],
                           "wilson_low": [0.3, 0.2, 0.0], "wilson_high": [0.9, 0.9, 0.4]})
    summary = spread_summary(points)
    assert summary["seed_balanced_accuracy"] == pytest.approx(((4 + 1.5) / 7 + 5 / 8) / 2)
    assert summary["model_balanced_accuracy"] == pytest.approx((4 / 7 + 7 / 8) / 2)
    assert summary["own_majority_balanced_accuracy"] == pytest.approx((7 / 7 + 5 / 8) / 2)  # k = 4, 3: "bridges"
    assert summary["disagree_with_majority"] == pytest.approx((1 + 2 + 0) / 15)
    assert summary["excess_brier"] == pytest.approx((-0.1 - 0.1 + 0.05) / 3)
    assert summary["points_with_model_p_in_interval"] == 3


def _fake_runs(scenes, out, **_):
    """Stands in for the engine (tested in tests/integration/test_campaign.py): outcomes from the rule."""
    from fiberdesign.batch import scene_key

    folders = []
    for scene in scenes:
        values = {name: [var.of(scene)] for name, var in VARIABLES.items()}
        p = float(_truth(physics_features(values, BASE).assign(cohesion=scene.fiber.cohesion)).iloc[0])
        outcome = "permanent" if np.random.default_rng(scene.seed).uniform() < p else "none"
        meta = {"fibers_injected": 100, "wall_time_s": 1.0, "simulated_time_s": 0.5, "timestep_s": 1e-7,
                "fiberdesign_version": "test", "criteria": OutcomeCriteria().as_dict()}
        folder = out / "runs" / scene_key(scene)
        if not folder.exists():
            RunResult(outcome, None, 0, pd.DataFrame(), scene, meta).save(folder)
        folders.append(folder)
    return folders


def test_adaptive_batch_runs_replicates_with_new_seeds_resumes_and_retrains(campaign, trained, tmp_path,
                                                                          monkeypatch):
    import shutil

    from fiberdesign.surrogate.adaptive import complete_batches, sample_adaptive
    from fiberdesign.surrogate.table import file_sha256, load_table, table_path

    out = tmp_path / "campaign"
    shutil.copytree(campaign, out / "runs")
    plan = SamplingPlan(base=BASE, ranges=SamplingPlan.from_dict({"variables": RANGES}).ranges, points=160,
                        sampler_seed=3, first_seed=1)
    monkeypatch.setattr("fiberdesign.surrogate.campaign.run_scenes", _fake_runs)
    model_out = tmp_path / "retrained.skops"
    summary = sample_adaptive(plan, out, 4, trained, model_out=model_out, replicates=3)
    assert summary["runs"] == 160 + 12 and complete_batches(out) == 1
    table = build_dataset([out])
    new = table[~table.run.str.startswith("run")]
    assert len(new) == 12 and new.seed.min() > 160 and new.seed.is_unique
    assert (new.groupby("design_point").size() == 3).all()
    assert load_model(model_out).card["runs"] == 171  # one of the copied runs failed
    assert load_table(table_path(model_out), file_sha256(model_out)).card["runs"] == 171
    assert load_model(model_out).card["seed_spread"] is None  # 3 seeds per point: below the 5 it needs

    # a batch killed midway is proposed again (same model, same points) and resumed, not drawn anew
    record = json.loads((out / "campaign.json").read_text())
    last = record["batches"][-1]["runs"]
    shutil.rmtree(out / "runs" / last[0])
    assert complete_batches(out) == 0
    sample_adaptive(plan, out, 4, trained, model_out=model_out, replicates=3)
    assert len(json.loads((out / "campaign.json").read_text())["batches"]) == len(record["batches"])
    assert len(build_dataset([out])) == 172
