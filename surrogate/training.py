"""Training: compare candidate models by cross-validation, fit the best, write its card and plots.

Candidates (:data:`CANDIDATES`) cross six families of
:class:`~fiberdesign.surrogate.classifier.BridgingClassifier` with the feature sets of
:data:`fiberdesign.surrogate.features.MODEL_FEATURES`. Each is scored by repeated
stratified 5-fold cross-validation (balanced accuracy, Brier score, log loss)
on the runs that finished; the baseline is the best single rule of thumb, a
threshold on one feature (a depth-1 tree, the feature chosen by the same
cross-validation). The shipped model is of the exposure form (a catch hazard
per fiber pumped, :data:`SHIPPED_FAMILIES`; why: there), monotone in all five
Table 3 variables by construction, chosen by the one-standard-error rule: the
simplest candidate (fewest knots) whose CV Brier score is within one standard
error of the best one's; the other families are scored beside it. With it come
:data:`BOOTSTRAP_DRAWS` refits on resampled design points
(:func:`bootstrap_members`), whose spread is the interval of every answer.
Where design points carry >= 5 seeds,
:func:`seed_spread` measures how far the seeds disagree and whether the model's
held-out error there is within that noise (a parametric bootstrap).
"""

from __future__ import annotations

import time

import numpy as np

from .classifier import BridgingClassifier
from .features import BLEND, EXPOSURE_SETS, GEOMETRY, GEOMETRY_SETS, MODEL_FEATURES, UNPAIRED
from .variables import VARIABLES

CANDIDATES = {
    "hazard/linear": dict(family="hazard", calibration=None, features="exposure", alpha=0.01, knots=0),
    "hazard/exposure": dict(family="hazard", calibration=None, features="exposure", alpha=0.01, knots=3),
    "hazard/physics": dict(family="hazard", calibration=None, features="exposure_physics", alpha=0.01, knots=3),
    "hazard-pairwise/exposure": dict(family="hazard-pairwise", calibration=None, features="exposure", alpha=1e-3,
                                     pair_alpha=0.03),
    # the pairwise hazard behind a logistic gate that caps P below 1 (issue 21; docs/surrogate.md)
    "hazard-gated/exposure": dict(family="hazard-gated", calibration=None, features="exposure", alpha=1e-3,
                                  pair_alpha=0.03),
    # the viscosity through the drag it makes on a held fiber (features.py: drag viscosity)
    "hazard-gated/drag": dict(family="hazard-gated", calibration=None, features="exposure_drag", alpha=1e-3,
                              pair_alpha=0.03),
    "logistic/physics": dict(family="logistic", calibration=None, features="physics"),
    "logistic/combined": dict(family="logistic", calibration=None, features="combined"),
    "logistic/raw": dict(family="logistic", calibration=None, features="raw"),
    "additive/raw": dict(family="additive", calibration=None, features="raw", alpha=0.03, knots=3),
    "pairwise/raw": dict(family="pairwise", calibration=None, features="raw", alpha=1e-3, pair_alpha=0.03),
    "boosting/physics": dict(family="boosting", calibration="sigmoid", features="physics"),
    "boosting/combined": dict(family="boosting", calibration="sigmoid", features="combined"),
    "boosting/raw": dict(family="boosting", calibration="sigmoid", features="raw"),
    "gp/combined": dict(family="gp", calibration=None, features="combined"),
}
# Forms tried on the Table 3 study at 150 MPa and left out of the selection (docs/surrogate.md, "Where it
# missed"): the pumped volume as exposure, and squares in the pairwise hazard; scored beside the selection by
# benchmarks/holdout.py --with-trials
FORM_TRIALS = {
    "hazard/volume": dict(family="hazard", calibration=None, features="volume", alpha=0.01, knots=3),
    "hazard-pairwise/volume": dict(family="hazard-pairwise", calibration=None, features="volume", alpha=1e-3,
                                   pair_alpha=0.03),
    "hazard-quadratic/exposure": dict(family="hazard-pairwise", calibration=None, features="exposure", alpha=1e-3,
                                      pair_alpha=0.03, squares=True),
    "hazard-quadratic/volume": dict(family="hazard-pairwise", calibration=None, features="volume", alpha=1e-3,
                                    pair_alpha=0.03, squares=True),
}
SIMPLICITY = ("hazard", "hazard-pairwise", "hazard-gated", "logistic", "additive", "pairwise", "boosting", "gp")  # the one-standard-error rule's order
# families a shipped model may have: the catch hazard per fiber pumped is the one form that answers for another
# pumped volume (P for a 10 m³ stage is not P for 1 L), and the forms without it, trained on the campaign, were
# 2.5x too flat in the loading on the Fig. 14 study they never saw (issue 21); the others are scored beside it
SHIPPED_FAMILIES = ("hazard", "hazard-pairwise", "hazard-gated")
BOOTSTRAP_DRAWS = 200  # refits on design points drawn with replacement: the model's own uncertainty
NOISE_DRAWS = 200  # parametric-bootstrap draws of the seed-spread test in training (studies/seed_noise.py: more)
RULE_FEATURES = ("beta", "elastoviscous", "fibers_pumped", "reynolds_throat", "cohesion_number", "loading",
                 "stiffness", "rate", "viscosity")


GEOMETRY_VARIABLES = ("fiber_length", "restriction_diameter")


def varies(table, name: str) -> bool:
    """True when the runs of ``table`` hold ``name`` and it takes more than one value among them."""
    return name in table and bool(table[name].max() > table[name].min())


def geometry_candidates(candidates: dict, table) -> dict:
    """``candidates`` as they are, or, when the runs vary the fiber length or the restriction diameter, those
    whose inputs agree with the geometry's signs, each with the geometry's groups
    (:data:`fiberdesign.surrogate.features.GEOMETRY`); the others are left out (they would leave P blind to
    the geometry, or move it against beta)."""
    if not any(varies(table, name) for name in GEOMETRY_VARIABLES):
        return candidates
    return {name + GEOMETRY: {**spec, "features": spec["features"] + GEOMETRY} for name, spec in candidates.items()
            if spec["features"] in GEOMETRY_SETS}


def blend_candidates(candidates: dict, table) -> dict:
    """``candidates`` as they are, or, when the runs vary a blend's particle share, each with the share as one
    more input (:data:`fiberdesign.surrogate.features.BLEND`; no Table 3 sign, so no monotone constraint)."""
    if not varies(table, "particle_share"):
        return candidates
    return {name + BLEND: {**spec, "features": spec["features"] + BLEND} for name, spec in candidates.items()}


def candidates_for(candidates: dict, table) -> dict:
    """The forms ``train`` compares on ``table``: ``candidates`` with the geometry's and then a blend's
    inputs where the runs vary them (:func:`geometry_candidates`, :func:`blend_candidates`)."""
    return blend_candidates(geometry_candidates(candidates, table), table)


def feature_bounds(table, base) -> dict:
    """{feature: (low, high)} over the corners of the runs' design box (each variable that varies at its least
    and greatest value): the pairwise forms keep their signs over that whole box, not only over the runs' own
    features, since a combined feature (the drag viscosity at the highest rate and viscosity) can lie beyond
    every run there. The features are monotone in each variable, so their extremes lie at the corners."""
    import itertools

    from .features import physics_features

    names = [name for name in VARIABLES if varies(table, name)]
    corners = np.array(list(itertools.product(*[(table[n].min(), table[n].max()) for n in names])), float)
    values = {name: corners[:, i] for i, name in enumerate(names)}
    values |= {name: np.full(len(corners), float(table[name].iloc[0])) for name in VARIABLES
               if name in table and name not in names}
    features = physics_features(values, base)
    return {name: (float(features[name].min()), float(features[name].max())) for name in features.columns}


def with_bounds(candidates: dict, table, base) -> dict:
    """Each candidate with the bounds of its inputs over the runs' design box (:func:`feature_bounds`)."""
    bounds = feature_bounds(table, base)
    return {name: {**spec, "bounds": {f: bounds[f] for f in MODEL_FEATURES[spec["features"]] if f in bounds}}
            for name, spec in candidates.items()}


def make_classifier(spec: dict) -> BridgingClassifier:
    params = {k: v for k, v in spec.items() if k != "features"}
    inputs = MODEL_FEATURES[spec["features"]]
    return BridgingClassifier(monotone=inputs, unpaired=tuple(name for name in UNPAIRED if name in inputs), **params)


def _cv(table, repeats: int, seed: int) -> list:
    """Repeated stratified 5-fold splits that keep every seed of a design point in one fold (replicates
    of a point in both training and test folds would flatter the score)."""
    from sklearn.model_selection import StratifiedGroupKFold

    y = table.bridged.astype(int).to_numpy()
    groups = table.design_point.to_numpy() if "design_point" in table else np.arange(len(y))
    return [split for r in range(repeats) for split in
            StratifiedGroupKFold(n_splits=5, shuffle=True, random_state=seed + r).split(np.zeros(len(y)), y, groups)]


def compare_candidates(table, candidates=CANDIDATES, repeats: int = 3, seed: int = 0):
    """Cross-validated scores of each candidate and of the best one-feature threshold; a DataFrame."""
    import pandas as pd
    from sklearn.model_selection import cross_validate
    from sklearn.tree import DecisionTreeClassifier

    y = table.bridged.astype(int).to_numpy()
    scoring = {"balanced_accuracy": "balanced_accuracy", "brier": "neg_brier_score", "log_loss": "neg_log_loss"}
    rows = []
    for name, spec in candidates.items():
        start = time.perf_counter()
        X = table[list(MODEL_FEATURES[spec["features"]])]
        scores = cross_validate(make_classifier(spec), X, y, cv=_cv(table, repeats, seed), scoring=scoring)
        rows.append({"candidate": name, "family": spec["family"], "features": spec["features"],
                     "balanced_accuracy": scores["test_balanced_accuracy"].mean(),
                     "balanced_accuracy_sd": scores["test_balanced_accuracy"].std(),
                     "brier": -scores["test_brier"].mean(), "brier_sd": scores["test_brier"].std(),
                     "log_loss": -scores["test_log_loss"].mean(), "cv_seconds": time.perf_counter() - start,
                     "monotone_by_construction": spec["family"] != "gp"})
    best_rule = None
    for feature in RULE_FEATURES:
        X = np.log(table[[feature]].clip(lower=1e-300)) if feature != "cohesion_number" else table[[feature]]
        scores = cross_validate(DecisionTreeClassifier(max_depth=1), X, y, cv=_cv(table, repeats, seed),
                                scoring=scoring)
        row = {"candidate": f"rule: threshold on {feature}", "family": "threshold", "features": feature,
               "balanced_accuracy": scores["test_balanced_accuracy"].mean(),
               "balanced_accuracy_sd": scores["test_balanced_accuracy"].std(),
               "brier": -scores["test_brier"].mean(), "brier_sd": scores["test_brier"].std(),
               "log_loss": float("nan"), "cv_seconds": 0.0, "monotone_by_construction": True}
        if best_rule is None or row["balanced_accuracy"] > best_rule["balanced_accuracy"]:
            best_rule = row
    rows.append(best_rule)
    return pd.DataFrame(rows)


def monotone_violations(surrogate, ranges: dict, points: int = 256, seed: int = 0) -> dict[str, float]:
    """Largest drop of P(bridge) against each Table 3 sign over a Sobol grid of the ranges (0 = monotone),
    each point against one 5 % of the range further along each variable (kept inside the ranges)."""
    from scipy.stats import qmc

    names = [n for n in ranges]
    unit = qmc.Sobol(len(names), seed=seed).random(points)
    base = {n: ranges[n][0] + unit[:, j] * (ranges[n][1] - ranges[n][0]) for j, n in enumerate(names)}
    p0 = surrogate.probability(base)
    worst = {}
    for n in names:
        sign = VARIABLES[n].sign
        if sign == 0:
            continue
        step = dict(base)
        step[n] = np.minimum(base[n] + 0.05 * (ranges[n][1] - ranges[n][0]), ranges[n][1])  # inside the ranges
        worst[n] = float(max(0.0, np.max(-sign * (surrogate.probability(step) - p0))))
    return worst


def seed_spread(table, spec: dict, seed: int = 0, min_seeds: int = 5, resamples: int = 2000, draws: int = 0):
    """How far seeds disagree at replicated design points, and whether the model's error there is within it.

    For each design point with >= ``min_seeds`` runs: k bridged of n, the Wilson 95 % interval of k/n, and
    the out-of-fold P (all seeds of the point held out together). Summary (:func:`spread_summary`):

    * ``noise_brier``: the seed-noise floor of the Brier score, mean k(n-k)/(n(n-1)) (unbiased for p(1-p):
      what a model that knew each point's true p would score), against ``model_brier`` on those runs, and
      ``excess_brier`` = model - floor with a bootstrap 95 % interval over the points;
    * ``calibration_chi2`` = sum (k - nP)² / (nP(1-P)) over the m points and its p-value against chi²(m): the
      chance of seed counts at least this far from the model's P if P were each point's true probability;
    * ``seed_balanced_accuracy``: the balanced accuracy of predicting each run by the majority of the other
      seeds of its point (a tie scores 1/2), what knowing the point's p from its neighbours' seeds reaches,
      against the model's ``model_balanced_accuracy`` (P > 0.5) on the same runs, and
      ``own_majority_balanced_accuracy``, each run predicted by the majority of all its point's seeds
      (itself included: more than any model of the inputs can expect);
    * the share of runs that disagree with their point's majority, and how many points' intervals hold P.

    ``within_floor``: the excess's interval reaches 0 and the chi²(m) p-value is >= 0.05, i.e. the model is
    as good as each point's true p. That asks for a model with no estimation error: a right model trained on
    finite single-seed runs fails it once enough points are replicated. With ``draws`` > 0 the summary adds
    the parametric bootstrap of :func:`noise_bootstrap` and ``within_noise``: both its p-values >= 0.05.
    Returns (per-point DataFrame, summary) or (None, None) when no point is replicated enough.
    """
    from sklearn.model_selection import cross_val_predict

    counts = table.groupby("design_point").size()
    replicated = counts[counts >= min_seeds].index
    if len(replicated) == 0:
        return None, None
    y = table.bridged.astype(int).to_numpy()
    X = feature_table(table, spec["features"])
    p = cross_val_predict(make_classifier(spec), X, y, cv=_cv(table, 1, seed), method="predict_proba")[:, 1]
    points = _point_rows(table, y, p, replicated)
    summary = spread_summary(points, min_seeds=min_seeds, seed=seed, resamples=resamples)
    if draws:
        null = noise_bootstrap(table, spec, replicated, draws=draws, seed=seed)
        summary.update(bootstrap_verdict(summary, null))
    return points, summary


def _point_rows(table, y, p, replicated, details: bool = True):
    """Per replicated point: k of n bridged, mean held-out P, model Brier, the seeds' floor; with ``details``
    also the Wilson 95 % interval of k/n and the point's design values."""
    import pandas as pd
    from scipy.stats import binomtest

    rows = []
    for point in replicated:
        at = (table.design_point == point).to_numpy()
        k, n = int(y[at].sum()), int(at.sum())
        row = {"design_point": point, "runs": n, "bridged": k, "share": k / n}
        if details:
            interval = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
            row |= {"wilson_low": interval.low, "wilson_high": interval.high}
        row |= {"cv_probability": float(p[at].mean()), "model_brier": float(np.mean((p[at] - y[at]) ** 2)),
                "noise_brier": k * (n - k) / (n * (n - 1))}
        if details:
            row |= {name: float(table.loc[at, name].iloc[0]) for name in VARIABLES if name in table}
        rows.append(row)
    return pd.DataFrame(rows)


def noise_bootstrap(table, spec: dict, replicated, draws: int = 200, seed: int = 0) -> list:
    """Parametric bootstrap of the seed-spread test: what the model's error at the replicated points is when
    the seeds alone make the data.

    The model fitted on all runs gives each run a P; each draw replaces every outcome (all runs, so the
    training sets too) by a Bernoulli(P) draw and repeats the held-out prediction on the same grouped folds.
    A model of the right form then still misses each point's p by its estimation error, which the seed noise
    of its training runs causes. Returns one per-point DataFrame (``_point_rows`` without details) per draw.
    """
    from sklearn.model_selection import cross_val_predict

    X = feature_table(table, spec["features"])
    y = table.bridged.astype(int).to_numpy()
    truth = make_classifier(spec).fit(X, y).predict_proba(X)[:, 1]
    rng, folds, out = np.random.default_rng(seed), _cv(table, 1, seed), []
    for _ in range(draws):
        drawn = (rng.random(len(y)) < truth).astype(int)
        if any(drawn[train].min() == drawn[train].max() for train, _ in folds):
            continue  # a training fold with one outcome: no classifier to fit (never at the shipped share)
        p = cross_val_predict(make_classifier(spec), X, drawn, cv=folds, method="predict_proba")[:, 1]
        out.append(_point_rows(table, drawn, p, replicated, details=False))
    return out


def bootstrap_verdict(observed: dict, null: list, subset=None) -> dict:
    """p-values of the observed excess Brier and calibration chi² against their parametric-bootstrap null
    (:func:`noise_bootstrap`), over the design points ``subset`` (default all): (1 + #{null >= observed}) /
    (1 + draws). ``within_noise``: both >= 0.05."""
    stats = [_excess_and_chi2(d if subset is None else d[d.design_point.isin(subset)]) for d in null]
    excess, chi2 = np.array([s[0] for s in stats]), np.array([s[1] for s in stats])
    p_excess = float((1 + (excess >= observed["excess_brier"]).sum()) / (1 + len(stats)))
    p_chi2 = float((1 + (chi2 >= observed["calibration_chi2"]).sum()) / (1 + len(stats)))
    return {"bootstrap_draws": len(stats), "bootstrap_excess_brier_mean": float(excess.mean()),
            "bootstrap_excess_brier_95": float(np.quantile(excess, 0.95)), "bootstrap_excess_p_value": p_excess,
            "bootstrap_chi2_mean": float(chi2.mean()), "bootstrap_chi2_95": float(np.quantile(chi2, 0.95)),
            "bootstrap_chi2_p_value": p_chi2, "within_noise": bool(p_excess >= 0.05 and p_chi2 >= 0.05)}


def _excess_and_chi2(points) -> tuple[float, float]:
    """Run-weighted excess Brier (model - seeds' floor) and the chi² of the counts against the held-out P."""
    k, n = points.bridged.to_numpy(), points.runs.to_numpy()
    P = points.cv_probability.clip(1e-6, 1 - 1e-6).to_numpy()
    excess = float(((points.model_brier - points.noise_brier).to_numpy() * n).sum() / n.sum())
    return excess, float(((k - n * P) ** 2 / (n * P * (1 - P))).sum())


def spread_summary(points, min_seeds: int = 5, seed: int = 0, resamples: int = 2000) -> dict:
    """The summary of :func:`seed_spread` from its per-point rows (k = ``bridged`` of n = ``runs``, the
    point's held-out ``cv_probability`` P, ``model_brier``, ``noise_brier``), for all points or a subset."""
    from scipy.stats import chi2

    k, n = points.bridged.to_numpy(), points.runs.to_numpy()
    P = points.cv_probability.clip(1e-6, 1 - 1e-6).to_numpy()
    excess = (points.model_brier - points.noise_brier).to_numpy()
    draws = np.random.default_rng(seed).integers(0, len(points), size=(resamples, len(points)))
    boot = (excess[draws] * n[draws]).sum(axis=1) / n[draws].sum(axis=1)
    excess_mean, statistic = _excess_and_chi2(points)

    # a bridged run of its point sees (k-1)/(n-1) of the other seeds bridge, a run that did not k/(n-1)
    def vote(others):
        return np.where(others == 0.5, 0.5, (others > 0.5).astype(float))

    seeds_recall = ((k * vote((k - 1) / (n - 1))).sum() / k.sum(),
                    ((n - k) * (1 - vote(k / (n - 1)))).sum() / (n - k).sum())
    model_recall = ((k * (P > 0.5)).sum() / k.sum(), ((n - k) * (P <= 0.5)).sum() / (n - k).sum())
    own = k / n > 0.5  # the point's own majority, the run included: an optimistic reference
    own_recall = ((k * own).sum() / k.sum(), ((n - k) * ~own).sum() / (n - k).sum())
    weights = n / n.sum()
    summary = {"points": int(len(points)), "runs": int(n.sum()), "min_seeds": min_seeds,
               "noise_brier": float((weights * points.noise_brier).sum()),
               "model_brier": float((weights * points.model_brier).sum()),
               "excess_brier": excess_mean,
               "excess_brier_ci": [float(np.quantile(boot, 0.025)), float(np.quantile(boot, 0.975))],
               "calibration_chi2": statistic, "calibration_p_value": float(chi2.sf(statistic, len(points))),
               "seed_balanced_accuracy": _mean_of_classes(seeds_recall, k, n),
               "model_balanced_accuracy": _mean_of_classes(model_recall, k, n),
               "own_majority_balanced_accuracy": _mean_of_classes(own_recall, k, n),
               "disagree_with_majority": float(np.minimum(k, n - k).sum() / n.sum()),
               "points_with_model_p_in_interval": int(((points.cv_probability >= points.wilson_low)
                                                       & (points.cv_probability <= points.wilson_high)).sum())}
    summary["within_floor"] = bool(summary["excess_brier_ci"][0] <= 0 and summary["calibration_p_value"] >= 0.05)
    return summary


def _mean_of_classes(recalls, k, n) -> float:
    """Balanced accuracy: the mean recall over the classes present (a class with no run is left out)."""
    present = [r for r, count in zip(recalls, (k.sum(), (n - k).sum())) if count > 0]
    return float(np.mean(present))


def bootstrap_members(table, spec: dict, draws: int = BOOTSTRAP_DRAWS, seed: int = 0) -> list:
    """``draws`` refits of ``spec`` on the design points drawn with replacement (every seed of a drawn point
    comes along, as often as it is drawn): their spread is the model's uncertainty. A draw with one outcome
    only is drawn again."""
    rng = np.random.default_rng(seed)
    points = table.design_point.to_numpy() if "design_point" in table else np.arange(len(table))
    unique = np.unique(points)
    rows_of = {p: np.flatnonzero(points == p) for p in unique}
    X, y = feature_table(table, spec["features"]), table.bridged.astype(int).to_numpy()
    members = []
    while len(members) < draws:
        rows = np.concatenate([rows_of[p] for p in rng.choice(unique, len(unique))])
        if y[rows].min() == y[rows].max():
            continue
        members.append(make_classifier(spec).fit(X.iloc[rows], y[rows]))
    return members


def feature_table(table, feature_set: str):
    return table[list(MODEL_FEATURES[feature_set])]


def learning_curve_table(table, spec: dict, sizes=(0.2, 0.35, 0.5, 0.65, 0.8, 1.0), repeats: int = 3, seed: int = 0):
    """Balanced accuracy against the number of training runs (cross-validated); a DataFrame."""
    import pandas as pd
    from sklearn.model_selection import learning_curve

    import warnings

    from sklearn.exceptions import FitFailedWarning

    y = table.bridged.astype(int).to_numpy()
    folds = _cv(table, repeats, seed)
    largest = min(len(train) for train, _ in folds)  # folds of whole design points differ in size
    smallest = min(30, largest)  # a smaller draw may hold one outcome only
    sizes = sorted({max(smallest, int(f * largest)) for f in sizes})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FitFailedWarning)  # a draw with one outcome scores NaN, dropped below
        n, train, test = learning_curve(make_classifier(spec), feature_table(table, spec["features"]), y,
                                        train_sizes=sizes, cv=folds, scoring="balanced_accuracy",
                                        shuffle=True, random_state=seed, error_score=np.nan)
    return pd.DataFrame({"runs": n, "train_balanced_accuracy": np.nanmean(train, axis=1),
                         "cv_balanced_accuracy": np.nanmean(test, axis=1),
                         "cv_balanced_accuracy_sd": np.nanstd(test, axis=1)})


def plot_learning_curve(curve, path=None, title: str = "Learning curve", *, ax=None):
    """Balanced accuracy against training runs; draws on ``ax`` (default: a new figure) and returns the
    Figure (saved to ``path`` if given)."""
    from fiberdesign.figures import figure_and_axes, finish

    own = ax is None
    fig, ax = figure_and_axes(ax, figsize=(6, 4))
    ax.errorbar(curve.runs, curve.cv_balanced_accuracy, yerr=curve.cv_balanced_accuracy_sd, fmt="o-",
                capsize=3, label="cross-validated")
    ax.plot(curve.runs, curve.train_balanced_accuracy, "s--", label="training")
    ax.axhline(0.9, color="k", ls=":", lw=1, label="target 0.90")
    ax.set_xlabel("training runs")
    ax.set_ylabel("balanced accuracy")
    ax.set_ylim(0.4, 1.02)
    ax.set_title(title)
    ax.legend()
    return finish(fig, path, own=own)


def train(table, base, *, candidates=CANDIDATES, repeats: int = 3, seed: int = 0, command: str = "",
          noise_draws: int = NOISE_DRAWS, bootstrap_draws: int = BOOTSTRAP_DRAWS) -> tuple:
    """Compare, pick and fit; returns (Surrogate, comparison DataFrame, learning-curve DataFrame).

    BLAS and OpenMP run on one thread: the problems here are small (runs x runs matrices, shallow trees), and
    with the cores busy (a campaign running) two threads each made the synthetic 160-run training of the
    tests take > 300 s instead of 12 s.
    """
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return _train(table, base, candidates=candidates, repeats=repeats, seed=seed, command=command,
                      noise_draws=noise_draws, bootstrap_draws=bootstrap_draws)


def choose(comparison, data, base, candidates: dict, ranges: dict, repeats: int) -> tuple:
    """The candidate to ship: the monotone ones (by construction, or checked on a grid; their largest
    violation goes into ``comparison``), then the one-standard-error rule: the simplest family whose CV Brier
    score is within one standard error of the best monotone one (marked ``chosen``). Returns (its name, it
    fitted on all of ``data``, the Brier limit)."""
    from fiberdesign.errors import InputError

    from .model import Surrogate

    fitted_models, monotone = {}, []
    for row in comparison[comparison.family.isin(SHIPPED_FAMILIES)].sort_values("brier").itertuples():
        spec = candidates[row.candidate]
        fitted = Surrogate(make_classifier(spec).fit(feature_table(data, spec["features"]),
                                                     data.bridged.astype(int)), spec["features"], base)
        violation = max(monotone_violations(fitted, {k: v for k, v in ranges.items() if VARIABLES[k].sign})
                        .values(), default=0.0)
        comparison.loc[comparison.candidate == row.candidate, "largest_monotone_violation"] = violation
        if violation <= 1e-9:
            fitted_models[row.candidate] = fitted
            monotone.append(row)
    if not monotone:
        raise InputError("candidates", f"at least one model of the families {', '.join(SHIPPED_FAMILIES)} "
                         "monotone in the Table 3 variables", "none")
    best = monotone[0]
    limit = best.brier + best.brier_sd / np.sqrt(5 * repeats)
    within = [r for r in monotone if r.brier <= limit]
    chosen_row = min(within, key=lambda r: (SIMPLICITY.index(r.family), candidates[r.candidate].get("knots", 0),
                                            candidates[r.candidate].get("squares", False), r.brier))
    comparison["chosen"] = comparison.candidate == chosen_row.candidate
    return chosen_row.candidate, fitted_models[chosen_row.candidate], limit


def _train(table, base, *, candidates, repeats, seed, command, noise_draws, bootstrap_draws) -> tuple:
    import platform

    import pandas as pd
    import scipy
    import sklearn

    from fiberdesign.version import __version__
    from fiberdesign.errors import InputError

    from .dataset import dataset_hash, training_rows

    data = training_rows(table)
    counts = data.bridged.value_counts()
    if len(counts) < 2 or counts.min() < 10:
        raise InputError("training runs", "at least 10 runs of each outcome (bridged and not)",
                         f"{int(counts.get(True, 0))} bridged, {int(counts.get(False, 0))} not")
    candidates = with_bounds(candidates_for(candidates, data), data, base)
    comparison = compare_candidates(data, candidates, repeats=repeats, seed=seed)
    ranges = {name: (float(data[name].min()), float(data[name].max())) for name in VARIABLES if varies(data, name)}
    name, model, limit = choose(comparison, data, base, candidates, ranges, repeats)
    spec = candidates[name]
    model.members = bootstrap_members(data, spec, draws=bootstrap_draws, seed=seed)
    curve = learning_curve_table(data, spec, repeats=repeats, seed=seed)
    points, spread = seed_spread(data, spec, seed=seed, draws=noise_draws)
    if spread is not None:
        spread["per_point"] = points.to_dict("records")
    chosen = comparison[comparison.candidate == name].iloc[0]
    rule = comparison[comparison.family == "threshold"].iloc[0]
    model.card = {
        "made_by": command, "fiberdesign_version": __version__, "trained_at": time.strftime("%Y-%m-%d %H:%M:%S"),
        "candidate": name, "family": spec["family"], "calibration": spec["calibration"],
        "selection": f"lowest CV Brier among the monotone candidates of the families {', '.join(SHIPPED_FAMILIES)} "
                     f"(the exposure form), then the simplest within one standard error of it ({limit:.4f})",
        "exposure": spec["features"] in EXPOSURE_SETS,
        "bootstrap": {"draws": len(model.members), "resampled": "design points (all seeds of a point together)"},
        "features": list(MODEL_FEATURES[spec["features"]]), "monotone": MODEL_FEATURES[spec["features"]],
        "training_data_sha256": dataset_hash(table), "runs": int(len(data)),
        "runs_failed": int((table.outcome == "failed").sum()), "bridged_share": float(data.bridged.mean()),
        "cv": {"scheme": f"repeated stratified 5-fold x {repeats}, seeds of a design point in one fold", "balanced_accuracy": chosen.balanced_accuracy,
               "brier": chosen.brier, "log_loss": chosen.log_loss},
        "baseline": {"rule": rule.candidate, "balanced_accuracy": rule.balanced_accuracy, "brier": rule.brier},
        "seed_spread": spread,
        "variable_ranges": {k: list(v) for k, v in ranges.items()},
        # scipy too: its optimisers fit the classifiers' parameters
        "versions": {"scikit-learn": sklearn.__version__, "numpy": np.__version__, "pandas": pd.__version__,
                     "scipy": scipy.__version__, "python": platform.python_version()},
    }
    model.runs = [{"run": r["run"], "outcome": r["outcome"], "bridged": bool(r["bridged"]),
                   **{k: float(r[k]) for k in VARIABLES if k in r}} for r in data.to_dict("records")]
    return model, comparison, curve



TRAINED_SUFFIXES = (".skops", ".table.npz", ".card.json", ".dataset.csv", ".comparison.csv", ".learning_curve.csv",
                    ".learning_curve.png", ".seed_spread.csv", ".seed_spread.png")


def trained_files(out) -> list:
    """Every file :func:`save_trained` may write for ``out`` (the model file and the files beside it)."""
    from pathlib import Path

    out = Path(out)
    stem = (out if out.suffix != ".skops" else out.with_suffix("")).with_suffix("")
    return [stem.with_name(stem.name + suffix) for suffix in TRAINED_SUFFIXES]


def save_trained(model, table, comparison, curve, out) -> tuple:
    """Write the model (``out.skops``), its fast table (``.table.npz``), card, dataset, comparison and
    learning curve (CSV + PNG) side by side; returns (model path, the table's measured error)."""
    from pathlib import Path

    from .dataset import save_dataset
    from .table import build_table, file_sha256, table_path

    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    path = model.save(out)
    stem = path.with_suffix("")
    from fiberdesign.version import __version__

    fast = build_table(model, model_sha256=file_sha256(path),
                       made_by={"command": model.card.get("made_by", ""), "fiberdesign_version": __version__})
    fast.save(table_path(path))
    save_dataset(table, f"{stem}.dataset.csv")
    comparison.to_csv(f"{stem}.comparison.csv", index=False)
    curve.to_csv(f"{stem}.learning_curve.csv", index=False)
    plot_learning_curve(curve, f"{stem}.learning_curve.png",
                        title=f"Learning curve: {model.card['candidate']} ({model.card['runs']} runs)")
    spread = model.card.get("seed_spread")
    if spread:
        import pandas as pd

        points = pd.DataFrame(spread["per_point"])
        points.to_csv(f"{stem}.seed_spread.csv", index=False)
        plot_seed_spread(points, spread, f"{stem}.seed_spread.png")
    return path, fast.error


def plot_seed_spread(points, summary: dict, path=None, *, ax=None):
    """Share of seeds that bridged at each replicated point (Wilson 95 % bars) against the model's
    cross-validated P there; draws on ``ax`` (default: a new figure) and returns the Figure (saved to ``path``
    if given)."""
    from fiberdesign.figures import figure_and_axes, finish

    order = points.sort_values("cv_probability").reset_index(drop=True)
    x = np.arange(len(order))
    own = ax is None
    fig, ax = figure_and_axes(ax, figsize=(8, 4.5))
    ax.errorbar(x, order.share, yerr=[order.share - order.wilson_low, order.wilson_high - order.share], fmt="o",
                capsize=3, label="share of seeds bridged (Wilson 95 %)")
    ax.plot(x, order.cv_probability, "rs", label="model P (cross-validated, point held out)")
    ax.set_xticks(x, [f"{v:.3g}" for v in order.loading], fontsize=7, rotation=90)  # kg/m³ = g/L
    ax.set_xlabel("replicated design point (loading, g/L)")
    ax.set_ylabel("P(bridge)")
    ax.set_ylim(-0.03, 1.03)
    if "within_noise" in summary:
        verdict = (f"bootstrap p: excess {summary['bootstrap_excess_p_value']:.2g}, chi² "
                   f"{summary['bootstrap_chi2_p_value']:.2g}: {'within' if summary['within_noise'] else 'not within'}"
                   " the seed noise")
    else:
        verdict = f"chi² p = {summary['calibration_p_value']:.2g} against the points' own counts"
    ax.set_title(f"Seed spread at {summary['points']} points x >= {summary['min_seeds']} seeds: Brier floor "
                 f"{summary['noise_brier']:.3f}, model {summary['model_brier']:.3f}\n({verdict})", fontsize=10)
    ax.legend(fontsize=8)
    return finish(fig, path, own=own)
