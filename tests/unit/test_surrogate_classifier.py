"""The bridging classifier: a scikit-learn estimator, monotone where told; the model file refuses bad files."""

import json

import numpy as np
import pandas as pd
import pytest
from sklearn.utils.estimator_checks import parametrize_with_checks

from fiberdesign import InputError, Scene
from fiberdesign.surrogate.classifier import (BridgingClassifier, GatedPairwiseHazard, MonotoneAdditiveLogistic, MonotoneHazard,
                                  MonotonePairwiseHazard, MonotonePairwiseLogistic, SignConstrainedLogisticRegression)
from fiberdesign.surrogate.model import Surrogate, load_model


# boosting with fewer rounds than the default: the checks test the estimator's contract, not its accuracy
@parametrize_with_checks([BridgingClassifier(max_iter=30), BridgingClassifier(family="logistic", calibration=None),
                          BridgingClassifier(family="additive", calibration=None),
                          BridgingClassifier(family="pairwise", calibration=None), SignConstrainedLogisticRegression(),
                          MonotoneAdditiveLogistic(), MonotonePairwiseLogistic(), MonotoneHazard(),
                          MonotonePairwiseHazard(), MonotonePairwiseHazard(squares=True), GatedPairwiseHazard()])
def test_scikit_learn_estimator_checks(estimator, check):
    check(estimator)


def _noisy(n=300, seed=0):
    """P(y) rises with x0, falls with x1, and wiggles (non-monotone) in both, plus a free x2."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-2, 2, size=(n, 3))
    logit = 2 * X[:, 0] - 2 * X[:, 1] + 1.5 * np.sin(4 * X[:, 0]) + 1.5 * np.sin(4 * X[:, 1]) + X[:, 2] ** 2
    return X, (rng.uniform(size=n) < 1 / (1 + np.exp(-logit))).astype(int)


@pytest.mark.parametrize("family, calibration", [("logistic", None), ("additive", None), ("pairwise", None),
                                                 ("hazard", None), ("hazard-pairwise", None), ("hazard-gated", None),
                                                 ("boosting", "sigmoid"), ("boosting", "isotonic")])
def test_constrained_families_are_monotone_on_a_dense_line(family, calibration):
    X, y = _noisy()
    model = BridgingClassifier(family=family, monotone=[1, -1, 0], calibration=calibration).fit(X, y)
    grid = np.linspace(-2, 2, 201)
    for feature, sign in ((0, 1), (1, -1)):
        for start in np.random.default_rng(1).uniform(-2, 2, size=(5, 3)):
            points = np.repeat(start[None, :], grid.size, axis=0)
            points[:, feature] = grid
            p = model.predict_proba(points)[:, 1]
            assert np.all(sign * np.diff(p) >= -1e-12), (family, feature)
    free = BridgingClassifier(family="boosting", calibration=None).fit(X, y)  # unconstrained: it does wiggle
    points = np.zeros((201, 3))
    points[:, 0] = grid
    assert np.any(np.diff(free.predict_proba(points)[:, 1]) < -1e-3)


def _fresh_log_losses(logit, half_width: float, n: int, family: str):
    """Fit the straight logistic and ``family`` (signs +1, -1) to n draws of P = 1/(1 + exp(-logit(X))), X
    uniform on [-half_width, half_width]², and score both and the truth by log-loss on 2n fresh draws."""
    from sklearn.metrics import log_loss

    def draw(count, seed):
        rng = np.random.default_rng(seed)
        X = rng.uniform(-half_width, half_width, size=(count, 2))
        p = 1 / (1 + np.exp(-logit(X)))
        return X, (rng.uniform(size=count) < p).astype(int), p

    X, y, _ = draw(n, 0)
    Xt, yt, pt = draw(2 * n, 1)
    models = {f: BridgingClassifier(family=f, monotone=[1, -1], calibration=None).fit(X, y)
              for f in ("logistic", family)}
    loss = {f: log_loss(yt, m.predict_proba(Xt)[:, 1]) for f, m in models.items()}
    return {**loss, "truth": log_loss(yt, pt)}, models[family], X


def test_additive_family_follows_a_saturating_trend_a_straight_logit_cannot():
    """Truth: logit = 4 tanh(3 x0) - x1 (monotone in both, flat beyond |x0| ~ 0.7). On fresh draws the additive
    model's log-loss is lower than the straight logistic's, and within 0.05 of the truth's own."""
    loss, _, _ = _fresh_log_losses(lambda X: 4 * np.tanh(3 * X[:, 0]) - X[:, 1], 2.0, 2000, "additive")
    assert loss["additive"] < loss["logistic"] - 0.01, loss
    assert loss["additive"] < loss["truth"] + 0.05, loss


def test_pairwise_family_lets_one_input_change_anothers_effect_and_stays_monotone_in_the_box():
    """Truth: logit = 3 x0 - 3 x1 + 2.5 x0 x1 on [-1, 1]² (x0 matters more where x1 is high; monotone there:
    d/dx0 = 3 + 2.5 x1 > 0, d/dx1 = -3 + 2.5 x0 < 0). On fresh draws the pairwise model's log-loss beats the
    straight logistic's by > 0.01 and is within 0.02 of the truth's own; at every corner of the box its
    gradient keeps the signs (the constraints it is fitted under)."""
    loss, pairwise, X = _fresh_log_losses(lambda X: 3 * X[:, 0] - 3 * X[:, 1] + 2.5 * X[:, 0] * X[:, 1], 1.0,
                                          3000, "pairwise")
    assert loss["pairwise"] < loss["logistic"] - 0.01, loss
    assert loss["pairwise"] < loss["truth"] + 0.02, loss
    inner = pairwise.model_
    for corner in ((-1, -1), (-1, 1), (1, -1), (1, 1)):
        z = (np.array(corner) * np.abs(X).max(axis=0) - inner.mean_) / inner.scale_
        grad = inner.coef_ + inner.pair_coef_[0] * z[::-1]  # d logit / d z_j = w_j + w_01 z_k
        assert grad[0] >= -1e-8 and grad[1] <= 1e-8, (corner, grad)


def test_unpaired_inputs_get_no_pair_of_their_own_and_keep_their_pairs_with_the_others():
    """``unpaired`` (the geometry's two inputs, both on the fiber length's axis: features.UNPAIRED): the
    pairwise hazard and its gated form fit no weight on their product, keep their pairs with every other
    input, and drop nothing else; a name the data do not hold is refused by name."""
    rng = np.random.default_rng(4)
    X = pd.DataFrame({"log_fibers_pumped": rng.normal(6, 0.5, 400), "a": rng.normal(size=400),
                      "b": rng.normal(size=400), "c": rng.normal(size=400)})
    y = (rng.uniform(size=400) < 1 - np.exp(-np.exp(X.a - X.b + X.log_fibers_pumped - 6))).astype(int)
    for family in ("hazard-pairwise", "hazard-gated"):
        free = BridgingClassifier(family=family, monotone={"a": 1, "b": 1, "c": -1}, calibration=None).fit(X, y)
        alone = BridgingClassifier(family=family, monotone={"a": 1, "b": 1, "c": -1}, calibration=None,
                                   unpaired=("a", "b")).fit(X, y)
        assert free.model_.pairs_ == [(0, 1), (0, 2), (1, 2)]  # a, b, c after the exposure
        assert alone.model_.pairs_ == [(0, 2), (1, 2)] and len(alone.model_.pair_coef_) == 2
    with pytest.raises(ValueError, match="unpaired names unknown features: d"):
        BridgingClassifier(family="hazard-pairwise", calibration=None, unpaired=("a", "d")).fit(X, y)


def test_bounds_keep_the_signs_beyond_the_training_data_to_the_box_they_name():
    """``bounds`` (training.feature_bounds: the features at the design box's corners): the pairwise forms keep
    d logit / d z_j to its sign at every corner of the training data's box widened to the bounds, so at a
    point beyond every training run (x1 = 3, the runs reach 1) where a fit without bounds turns its slope;
    truth: logit = x0 - 2 x0 x1 + x1, whose slope along x0 (sign +1) is 1 - 2 x1 < 0 beyond x1 = 1/2."""
    rng = np.random.default_rng(6)
    X = pd.DataFrame({"a": rng.uniform(-1, 1, 2000), "b": rng.uniform(-1, 1, 2000)})
    y = (rng.uniform(size=2000) < 1 / (1 + np.exp(-(X.a - 2 * X.a * X.b + X.b)))).astype(int)
    far = pd.DataFrame({"a": [-1.0, 1.0], "b": [3.0, 3.0]})
    free = BridgingClassifier(family="pairwise", monotone={"a": 1, "b": 0}, calibration=None).fit(X, y)
    bounded = BridgingClassifier(family="pairwise", monotone={"a": 1, "b": 0}, calibration=None,
                                 bounds={"b": (-1.0, 3.0)}).fit(X, y)
    assert np.diff(free.predict_proba(far)[:, 1])[0] < 0  # without bounds: P falls along a out there
    assert np.diff(bounded.predict_proba(far)[:, 1])[0] >= -1e-9


def test_squares_follow_a_steepening_hazard_and_stay_monotone_in_the_box():
    """Truth: ln(expected plugs) = ln n - 1 + 1.5 z + 1.0 z² on z in [-0.7, 1] (steeper as z grows, monotone
    there: d/dz = 1.5 + 2 z > 0), the exposure n log-uniform over a decade. On fresh draws the hazard with
    squares scores a log-loss lower than without by > 0.005 and within 0.01 of the truth's own; P rises
    along z on a dense line everywhere in the box (the corner constraints hold the square's slope too)."""
    from sklearn.metrics import log_loss

    def draw(count, seed):
        rng = np.random.default_rng(seed)
        X = np.column_stack([rng.uniform(0, np.log(10), count), rng.uniform(-0.7, 1.0, count)])
        p = -np.expm1(-np.exp(X[:, 0] - 1 + 1.5 * X[:, 1] + 1.0 * X[:, 1] ** 2))
        return X, (rng.uniform(size=count) < p).astype(int), p

    X, y, _ = draw(3000, 0)
    Xt, yt, pt = draw(6000, 1)
    fits = {squares: MonotonePairwiseHazard(signs=[0, 1], exposure=0, alpha=0.0, pair_alpha=0.0,
                                            squares=squares).fit(X, y) for squares in (False, True)}
    loss = {squares: log_loss(yt, m.predict_proba(Xt)[:, 1]) for squares, m in fits.items()}
    assert loss[True] < loss[False] - 0.005 and loss[True] < log_loss(yt, pt) + 0.01, loss
    line = np.column_stack([np.full(401, 1.0), np.linspace(X[:, 1].min(), X[:, 1].max(), 401)])
    assert np.all(np.diff(fits[True].predict_proba(line)[:, 1]) >= -1e-12)


def test_the_gate_recovers_a_capped_catch_chance_and_keeps_its_expected_plugs_exact():
    """Reference: runs that can plug at all with chance G = 1/(1 + exp(-(0.5 + 1.5 x))), and then with the
    constant catch chance per fiber of P = 1 - exp(-n lambda), ln lambda = -5 + 0.5 x: P = G (1 - exp(-n
    lambda)), which stays below G however many fibers are pumped. From 4000 runs the gated hazard recovers P
    within 0.08 over the box (measured 0.064; the ungated one misses by 0.39 where G caps it), its held-out
    log-loss within 0.005 of the truth's (measured 0.5400 against 0.5402; ungated 0.611); P rises along x;
    twice the fibers pumped gives G (1 - (1 - P/G)²), below the cap G; and 1 - exp(-exp(log_expected_plugs)) is its P to
    1e-12 (code that reads P from the expected plugs relies on it)."""
    from sklearn.metrics import log_loss

    def draw(count, seed):
        rng = np.random.default_rng(seed)
        n, x = np.exp(rng.uniform(np.log(20), np.log(2000), count)), rng.uniform(-1, 1, count)
        p = -np.expm1(-n * np.exp(-5 + 0.5 * x)) / (1 + np.exp(-(0.5 + 1.5 * x)))
        return np.column_stack([np.log(n), x]), (rng.uniform(size=count) < p).astype(int), p

    X, y, _ = draw(4000, 0)
    Xt, yt, pt = draw(6000, 1)
    gated = GatedPairwiseHazard(signs=[0, 1], exposure=0, alpha=0.0, pair_alpha=0.0, gate_alpha=0.0).fit(X, y)
    plain = MonotonePairwiseHazard(signs=[0, 1], exposure=0, alpha=0.0, pair_alpha=0.0).fit(X, y)
    p_gated, p_plain = gated.predict_proba(Xt)[:, 1], plain.predict_proba(Xt)[:, 1]
    assert np.abs(p_gated - pt).max() < 0.08 and np.abs(p_plain - pt).max() > 0.2
    assert log_loss(yt, p_gated) < log_loss(yt, pt) + 0.005 < log_loss(yt, p_plain)
    line = np.column_stack([np.full(401, np.log(500)), np.linspace(-1, 1, 401)])
    assert np.all(np.diff(gated.predict_proba(line)[:, 1]) >= -1e-12)
    assert np.allclose(-np.expm1(-np.exp(gated.log_expected_plugs(Xt))), p_gated, rtol=0, atol=1e-12)
    # twice the fibers pumped: the hazard's part compounds, the gate stays: P2 = G (1 - (1 - P1/G)²)
    cap = 1 / (1 + np.exp(-(gated.gate_intercept_ + (line[:, 1:] - gated.mean_) / gated.scale_ @ gated.gate_coef_)))
    one = gated.predict_proba(line)[:, 1]
    two = gated.predict_proba(line + [np.log(2), 0])[:, 1]
    assert np.allclose(two, cap * (1 - (1 - one / cap) ** 2), rtol=1e-9) and np.all(two < cap)


def test_monotone_by_column_name_and_clear_errors():
    X, y = _noisy()
    frame = pd.DataFrame(X, columns=["log_loading", "log_rate", "other"])
    model = BridgingClassifier(monotone={"log_loading": 1, "log_rate": -1}).fit(frame, y)
    assert list(model.monotone_) == [1, -1, 0]
    with pytest.raises(ValueError, match="unknown features: colour"):
        BridgingClassifier(monotone={"colour": 1}).fit(frame, y)
    with pytest.raises(ValueError, match="-1, 0 or 1 for each of the 3 features"):
        BridgingClassifier(monotone=[1, 2, 0]).fit(X, y)
    with pytest.raises(ValueError, match="Only binary classification"):
        BridgingClassifier().fit(X, np.arange(len(y)) % 3)


class Foreign:
    """A type no fiberdesign model holds: its file must not be loaded."""

    def __init__(self):
        self.payload = [1, 2, 3]


def _surrogate():
    X, y = _noisy()
    names = ["log_elastoviscous", "log_beta", "log_fibers_pumped", "cohesion_number"]
    frame = pd.DataFrame(np.column_stack([X, X[:, 0]]), columns=names)
    clf = BridgingClassifier(monotone=dict.fromkeys(names, 1), max_iter=50).fit(frame, y)
    import sklearn

    return Surrogate(clf, "physics", Scene(), card={"runs": 300, "versions": {"scikit-learn": sklearn.__version__}})


def test_model_file_round_trip_and_refusals(tmp_path):
    model = _surrogate()
    path = model.save(tmp_path / "model.skops")
    assert (tmp_path / "model.card.json").is_file()
    back = load_model(path)
    values = {"loading": [5.0, 20.0], "rate": [0.5, 1.5]}
    assert np.allclose(back.probability(values), model.probability(values))
    assert back.base == Scene() and back.card["runs"] == 300

    broken = tmp_path / "broken.skops"
    broken.write_bytes(path.read_bytes()[:500])
    with pytest.raises(InputError, match="model file .*broken.skops must be a fiberdesign model"):
        load_model(broken)
    with pytest.raises(InputError, match="--model must be an existing .skops model file"):
        load_model(tmp_path / "missing.skops")

    import skops.io as sio

    foreign = tmp_path / "foreign.skops"  # a file holding a type fiberdesign never writes
    sio.dump({"format": "fiberdesign-surrogate", "thing": Foreign()}, foreign)
    with pytest.raises(InputError, match="only the types a fiberdesign model holds.*Foreign"):
        load_model(foreign)

    model.card["versions"]["scikit-learn"] = "0.1.0"
    old = model.save(tmp_path / "old.skops")
    with pytest.raises(InputError, match="trained with scikit-learn.*0.1.0.*retrain"):
        load_model(old)
    assert json.loads((tmp_path / "old.card.json").read_text())["versions"]["scikit-learn"] == "0.1.0"


@pytest.mark.parametrize("family, calibration", [("gp", None), ("logistic", None), ("additive", None),
                                                 ("pairwise", None), ("hazard", None), ("hazard-pairwise", None),
                                                 ("boosting", "isotonic")])
def test_every_family_survives_the_model_file(tmp_path, family, calibration):
    """The allowlist covers what each candidate family holds: saved and loaded, the same probabilities."""
    import sklearn

    from fiberdesign.surrogate.features import MODEL_FEATURES

    rng = np.random.default_rng(0)
    names = list(MODEL_FEATURES["combined"])
    X = pd.DataFrame(rng.normal(size=(80, len(names))), columns=names)
    y = (X.iloc[:, 0] + rng.normal(size=80) > 0).astype(int)
    clf = BridgingClassifier(family=family, calibration=calibration, monotone=MODEL_FEATURES["combined"],
                             max_iter=30).fit(X, y)
    model = Surrogate(clf, "combined", Scene(), card={"versions": {"scikit-learn": sklearn.__version__}})
    back = load_model(model.save(tmp_path / f"{family}.skops"))
    values = {"loading": [5.0, 20.0], "viscosity": [0.01, 0.1]}
    assert np.allclose(back.probability(values), model.probability(values))


def _plugs(n_fibers, log_hazard, seed=0):
    """Outcomes of runs that each pump n fibers with a constant catch chance exp(log_hazard) per fiber."""
    rng = np.random.default_rng(seed)
    return (rng.uniform(size=len(n_fibers)) < -np.expm1(-n_fibers * np.exp(log_hazard))).astype(int)


@pytest.mark.parametrize("estimator", [MonotoneHazard(knots=0, alpha=0.0), MonotonePairwiseHazard(alpha=0.0,
                                                                                                 pair_alpha=0.0)])
def test_the_hazard_forms_recover_a_constant_catch_chance_per_fiber(estimator):
    """Reference: P = 1 - exp(-n lambda) (a Poisson count of plugs over n fibers, each caught with chance
    lambda). From 4000 runs with ln lambda = -6 + 0.8 x, the fit recovers lambda within 10 % over x in
    [-1, 1], and pumping twice the fibers gives 1 - (1 - P)² (the exposure enters with weight 1)."""
    rng = np.random.default_rng(1)
    n = np.exp(rng.uniform(np.log(50), np.log(2000), 4000))
    x = rng.uniform(-1, 1, 4000)
    y = _plugs(n, -6 + 0.8 * x)
    X = np.column_stack([np.log(n), x])
    fit = estimator.set_params(signs=[0, 1], exposure=0).fit(X, y)
    grid = np.linspace(-1, 1, 5)
    assert np.allclose(fit.log_hazard(np.column_stack([np.zeros(5), grid])), -6 + 0.8 * grid, atol=0.1)
    one = fit.predict_proba(np.column_stack([np.full(5, np.log(400)), grid]))[:, 1]
    two = fit.predict_proba(np.column_stack([np.full(5, np.log(800)), grid]))[:, 1]
    assert np.allclose(two, 1 - (1 - one) ** 2, rtol=1e-9)


def test_bootstrap_refits_round_trip_as_json_and_no_other_class_is_built(tmp_path):
    """Refits are stored as their fitted state in JSON (skops read 200 of them in ~7 s); loading rebuilds only
    the estimators of fiberdesign.surrogate.model.MEMBER_CLASSES, and a file naming anything else is refused."""
    import sklearn

    from fiberdesign.surrogate.features import MODEL_FEATURES
    from fiberdesign.surrogate.model import decode_members, encode_members

    rng = np.random.default_rng(0)
    names = list(MODEL_FEATURES["exposure"])
    X = pd.DataFrame(rng.normal(size=(120, len(names))), columns=names)
    y = (X.iloc[:, 1] + rng.normal(size=120) > 0).astype(int)
    members = [BridgingClassifier(family=f, calibration=None, monotone=MODEL_FEATURES["exposure"]).fit(X, y)
               for f in ("hazard", "hazard-pairwise", "hazard-gated")]
    back = decode_members(encode_members(members))
    assert all(np.array_equal(a.predict_proba(X), b.predict_proba(X)) for a, b in zip(members, back))
    model = Surrogate(members[0], "exposure", Scene(), card={"versions": {"scikit-learn": sklearn.__version__}},
                      members=members)
    path = model.save(tmp_path / "m.skops")
    assert len(load_model(path).members) == 3
    forged = encode_members(members).replace('"estimator": "MonotoneHazard"', '"estimator": "Popen"')
    with pytest.raises(ValueError, match="unknown entry"):
        decode_members(forged)
