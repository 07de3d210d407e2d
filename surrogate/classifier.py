"""The bridging classifier: a scikit-learn estimator with Table 3 as monotone constraints.

``BridgingClassifier(family, monotone, calibration)`` fits P(bridge | x) on
numeric features. ``monotone`` gives, per feature, +1 (probability may only
rise with it), -1 (only fall) or 0 (free); a dict keys them by column name
when ``X`` is a DataFrame. Families:

* ``"hazard"``: a constant catch hazard per fiber pumped, P = 1 - exp(-n lambda(x)), with ln lambda an
  additive monotone curve per feature and ln n (the fibers pumped, column ``log_fibers_pumped`` or the
  first) as the exposure (:class:`MonotoneHazard`), monotone by construction; the one form that answers
  for another pumped volume;
* ``"hazard-pairwise"``: the same hazard with ln lambda linear in the standardised features and their
  pairwise products, monotone inside the training box by the corner constraints of ``"pairwise"``
  (:class:`MonotonePairwiseHazard`);
* ``"hazard-gated"``: that hazard behind a logistic gate G(x), P = G (1 - exp(-n lambda)): the share of runs
  that can plug at all caps P (:class:`GatedPairwiseHazard`), monotone inside the box;
* ``"logistic"``: logistic regression on standardised features whose weights
  are bounded to the constraint's sign (L-BFGS-B; :class:`SignConstrainedLogisticRegression`),
  monotone by construction;
* ``"additive"``: a logistic additive model (GAM), logit = b + sum_j f_j(x_j), each f_j a
  piecewise-linear curve with knots at the training quartiles that only rises
  or falls as its sign says (:class:`MonotoneAdditiveLogistic`), monotone by
  construction; it bends where a straight logit cannot (a rate effect that
  saturates, a loading that stops helping);
* ``"pairwise"``: logistic regression on the standardised features and all their pairwise products
  (:class:`MonotonePairwiseLogistic`), whose gradient is kept to the signs at every corner of the
  training box, so monotone there by construction (outside the box it may not be); it lets one input
  change another's effect (stiffness matters more at a high rate);
* ``"boosting"``: ``HistGradientBoostingClassifier`` with ``monotonic_cst``,
  monotone by construction;
* ``"gp"``: ``GaussianProcessClassifier`` (anisotropic RBF) - **not**
  constrained; kept as a flexible reference for the model comparison and
  shipped only if a grid check finds it monotone.

``calibration`` (``"sigmoid"``, ``"isotonic"`` or None) wraps the family in
``CalibratedClassifierCV``; both calibrators are non-decreasing maps of the
family's score, so they keep the constraints. Binary targets only.
"""

from __future__ import annotations

import numpy as np
from scipy.special import expit  # the logistic without overflow warnings at large |z|
from sklearn.base import BaseEstimator, ClassifierMixin, clone
from sklearn.utils.multiclass import type_of_target
from sklearn.utils.validation import check_is_fitted, validate_data

FAMILIES = ("hazard", "hazard-pairwise", "hazard-gated", "logistic", "additive", "pairwise", "boosting", "gp")
CALIBRATIONS = ("sigmoid", "isotonic", None)


def _binary(estimator, y):
    y_type = type_of_target(y, input_name="y", raise_unknown=True)
    if y_type != "binary":
        raise ValueError(f"Only binary classification is supported. The type of the target is {y_type}.")
    if len(np.unique(y)) < 2:
        raise ValueError(f"{type(estimator).__name__} needs runs of both outcomes; only one class is present.")


def _signs_for(signs, n_features: int) -> np.ndarray:
    """The constraint signs as floats, one per feature (None: all free)."""
    signs = np.zeros(n_features) if signs is None else np.asarray(signs, dtype=float)
    if signs.shape != (n_features,):
        raise ValueError(f"signs has {signs.size} entries for {n_features} features")
    return signs


def _standardise(estimator, X) -> np.ndarray:
    """Set ``estimator.mean_`` and ``scale_`` (a constant column keeps scale 1) and return the z-scores."""
    estimator.mean_ = X.mean(axis=0)
    estimator.scale_ = X.std(axis=0)
    estimator.scale_[estimator.scale_ == 0] = 1.0
    return (X - estimator.mean_) / estimator.scale_


def _ramps(X, columns, knots) -> np.ndarray:
    """One ramp per segment between the ``knots`` of each of X's ``columns``: clip(x_j, t_jk, t_j,k+1), with
    t_j0 = -inf and the last t = +inf (infinite parts read 0); shape (n, sum over columns of knots + 1)."""
    ramps = []
    for j, inner in zip(columns, knots):
        edges = np.concatenate([[-np.inf], inner, [np.inf]])
        ramps.append(np.clip(X[:, [j]], edges[:-1], edges[1:]))
    ramps = np.hstack(ramps) if ramps else np.zeros((len(X), 0))  # no columns (the exposure alone): no ramps
    return np.where(np.isfinite(ramps), ramps, 0.0)


def _sign_bounds(signs) -> list:
    """L-BFGS-B bounds of (intercept, weights): a weight >= 0 where its sign is +1, <= 0 where -1, free at 0."""
    return [(None, None)] + [(0, None) if s > 0 else (None, 0) if s < 0 else (None, None) for s in signs]


def _cloglog_start(target, offset) -> float:
    """The intercept of the constant hazard that gives the observed share of plugs at the mean exposure."""
    return float(np.log(-np.log(1 - np.clip(target.mean(), 0.01, 0.99))) - offset.mean())


def _penalised_log_loss(A, target, penalty):
    """theta -> (mean log-loss of P = 1/(1 + exp(-(theta_0 + A theta_1..))) + sum penalty/2 theta_1..², its
    gradient); the intercept theta_0 is not penalised."""
    n = len(target)

    def loss(theta):
        z = theta[0] + A @ theta[1:]
        p = expit(z)
        value = np.mean(np.logaddexp(0, z) - target * z) + 0.5 * penalty @ theta[1:] ** 2
        return value, np.concatenate([[np.mean(p - target)], A.T @ (p - target) / n + penalty * theta[1:]])

    return loss


def _penalised_cloglog_loss(A, target, penalty, offset):
    """theta -> (mean negative log-likelihood of P = 1 - exp(-exp(theta_0 + A theta_1.. + offset)) + sum
    penalty/2 theta_1..², its gradient): the complementary log-log link of a constant hazard with exposure
    exp(offset); the intercept theta_0 is not penalised."""
    n = len(target)

    def loss(theta):
        eta = theta[0] + A @ theta[1:] + offset
        rate = np.exp(np.minimum(eta, 50.0))  # expected plugs
        p = -np.expm1(-rate)
        value = -np.mean(target * np.log(p + 1e-300) - (1 - target) * rate) + 0.5 * penalty @ theta[1:] ** 2
        d_eta = rate * ((1 - target) - target * (1 - p) / np.maximum(p, 1e-300))  # d(-log-likelihood)/d eta
        return value, np.concatenate([[d_eta.mean()], A.T @ d_eta / n + penalty * theta[1:]])

    return loss


def _penalised_gated_loss(A, Z, target, penalty, gate_alpha, offset):
    """theta = (hazard's b, w.., gate's c, g..) -> (mean negative log-likelihood of P = G (1 - exp(-exp(eta))),
    eta = b + A w + offset, G = 1/(1 + exp(-(c + Z g))), + penalty/2 w² + gate_alpha/2 g², its gradient)."""
    n, width = len(target), 1 + A.shape[1]

    def loss(theta):
        hazard, gate = theta[:width], theta[width:]
        eta = hazard[0] + A @ hazard[1:] + offset
        rate = np.exp(np.minimum(eta, 50.0))  # expected plugs
        q = -np.expm1(-rate)
        g = expit(gate[0] + Z @ gate[1:])
        p = np.clip(g * q, 1e-300, 1 - 1e-16)
        value = (-np.mean(target * np.log(p) + (1 - target) * np.log1p(-p)) + 0.5 * penalty @ hazard[1:] ** 2
                 + 0.5 * gate_alpha * gate[1:] @ gate[1:])
        d_p = ((1 - target) / (1 - p) - target / p) / n  # d(-log-likelihood)/dp
        d_eta, d_gate = d_p * g * rate * np.exp(-rate), d_p * q * g * (1 - g)
        return value, np.concatenate([[d_eta.sum()], A.T @ d_eta + penalty * hazard[1:],
                                      [d_gate.sum()], Z.T @ d_gate + gate_alpha * gate[1:]])

    return loss


def _cloglog_probability(eta) -> np.ndarray:
    """(P(not), P(bridge)) columns of P = 1 - exp(-exp(eta))."""
    p = -np.expm1(-np.exp(np.minimum(eta, 50.0)))
    return np.column_stack([1 - p, p])


class _Logit:
    """P = 1 / (1 + exp(-decision_function(X))) and its verdict, binary only: shared by the logistic families."""

    def predict_proba(self, X):
        p = expit(self.decision_function(X))
        return np.column_stack([1 - p, p])

    def predict(self, X):
        check_is_fitted(self)
        return self.classes_[(self.decision_function(X) > 0).astype(int)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False
        return tags


class SignConstrainedLogisticRegression(_Logit, ClassifierMixin, BaseEstimator):
    """Logistic regression whose weights keep given signs: P = 1 / (1 + exp(-(b + w.z))).

    z are the standardised features; w_j >= 0 where ``signs[j] = +1``, <= 0 where -1, free where 0.
    Fitted by minimising the mean log-loss + alpha/2 |w|² with L-BFGS-B and bounds.
    """

    def __init__(self, signs=None, alpha: float = 1e-3):
        self.signs = signs
        self.alpha = alpha

    def fit(self, X, y):
        from scipy.optimize import minimize

        X, y = validate_data(self, X, y)
        _binary(self, y)
        self.classes_, target = np.unique(y, return_inverse=True)
        signs = _signs_for(self.signs, X.shape[1])
        Z = _standardise(self, X)
        loss = _penalised_log_loss(Z, target, np.full(X.shape[1], self.alpha))
        result = minimize(loss, np.zeros(X.shape[1] + 1), jac=True, method="L-BFGS-B", bounds=_sign_bounds(signs))
        self.intercept_, self.coef_ = float(result.x[0]), result.x[1:]
        self.n_iter_ = int(result.nit)
        return self

    def decision_function(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return self.intercept_ + ((X - self.mean_) / self.scale_) @ self.coef_


class MonotoneHazard(ClassifierMixin, BaseEstimator):
    """A constant catch hazard per fiber pumped, monotone per feature (complementary log-log link):

        P(bridge) = 1 - exp(-n lambda(x)),   ln lambda(x) = b + sum_j f_j(x_j),

    with n the fibers pumped (the ``exposure`` column, given as ln n: it enters with weight 1, so doubling
    the fibers pumped at the same x doubles the expected plugs) and f_j the monotone piecewise-linear
    curves of :class:`MonotoneAdditiveLogistic` (``knots`` inner knots at the training quantiles; slopes
    kept to ``signs``). The other features may still carry the loading (the flocs grow with it) beyond the
    count of fibers. Fitted by maximum likelihood with L2 penalty ``alpha`` on the slopes (L-BFGS-B with
    bounds). ``exposure`` is the index of the ln n column; ``signs`` covers every column (the exposure's
    entry is ignored).
    """

    def __init__(self, signs=None, exposure: int = 0, knots: int = 2, alpha: float = 0.01):
        self.signs = signs
        self.exposure = exposure
        self.knots = knots
        self.alpha = alpha

    def _expand(self, X):
        return (_ramps(X, self.columns_, self.knots_) - self.ramp_mean_) / self.ramp_scale_

    def fit(self, X, y):
        from scipy.optimize import minimize

        X, y = validate_data(self, X, y)
        _binary(self, y)
        self.classes_, target = np.unique(y, return_inverse=True)
        signs = _signs_for(self.signs, X.shape[1])
        if not 0 <= self.exposure < X.shape[1]:
            raise ValueError(f"exposure must index one of the {X.shape[1]} columns; got {self.exposure!r}")
        self.columns_ = [j for j in range(X.shape[1]) if j != self.exposure]
        inner = np.linspace(0, 1, self.knots + 2)[1:-1]
        self.knots_ = [np.unique(np.quantile(X[:, j], inner)) for j in self.columns_]
        raw = _ramps(X, self.columns_, self.knots_)
        self.ramp_mean_, self.ramp_scale_ = raw.mean(axis=0), raw.std(axis=0)
        self.ramp_scale_[self.ramp_scale_ == 0] = 1.0
        A = self._expand(X)
        slope_signs = np.concatenate([[]] + [np.full(len(k) + 1, signs[j]) for j, k in zip(self.columns_, self.knots_)])
        offset = X[:, self.exposure]
        loss = _penalised_cloglog_loss(A, target, np.full(A.shape[1], self.alpha), offset)
        start = np.zeros(1 + A.shape[1])
        start[0] = _cloglog_start(target, offset)
        result = minimize(loss, start, jac=True, method="L-BFGS-B", bounds=_sign_bounds(slope_signs))
        self.intercept_, self.coef_ = float(result.x[0]), result.x[1:]
        self.n_iter_ = int(result.nit)
        return self

    def log_hazard(self, X):
        """ln lambda(x): ln of the expected plugs per fiber pumped."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return self.intercept_ + self._expand(X) @ self.coef_

    def log_expected_plugs(self, X):
        """ln(n lambda): P = 1 - exp(-exp(this))."""
        return self.log_hazard(X) + validate_data(self, X, reset=False)[:, self.exposure]

    def predict_proba(self, X):
        return _cloglog_probability(self.log_expected_plugs(X))

    def predict(self, X):
        check_is_fitted(self)
        return self.classes_[(self.predict_proba(X)[:, 1] > 0.5).astype(int)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False
        return tags


class MonotoneAdditiveLogistic(_Logit, ClassifierMixin, BaseEstimator):
    """Logistic GAM, monotone per feature: logit = b + sum_j f_j(x_j), f_j piecewise linear,

        f_j(x) = sum_k w_jk clip(x, t_jk, t_j,k+1),   t_j0 = -inf < t_j1 < ... < t_jK < t_j,K+1 = +inf,

    with the K = ``knots`` inner knots at quantiles of the training x_j: w_jk is f_j's slope between two
    knots (each ramp rises with x on its segment only). All of feature j's slopes >= 0 (``signs[j] = +1``)
    or <= 0 (-1) make f_j monotone, and any monotone piecewise-linear curve on those knots is one of them;
    sign 0 leaves them free. Fitted by :class:`SignConstrainedLogisticRegression` on the ramps with L2
    penalty ``alpha``.
    """

    def __init__(self, signs=None, knots: int = 3, alpha: float = 0.03):
        self.signs = signs
        self.knots = knots
        self.alpha = alpha

    def _expand(self, X):
        return _ramps(X, range(len(self.knots_)), self.knots_)

    def fit(self, X, y):
        X, y = validate_data(self, X, y)
        _binary(self, y)
        if isinstance(self.knots, bool) or not isinstance(self.knots, int) or self.knots < 0:
            raise ValueError(f"knots must be a whole number >= 0; got {self.knots!r}")
        signs = _signs_for(self.signs, X.shape[1])
        inner = np.linspace(0, 1, self.knots + 2)[1:-1]
        self.knots_ = [np.unique(np.quantile(X[:, j], inner)) for j in range(X.shape[1])]
        expanded = np.concatenate([np.full(len(k) + 1, sign) for k, sign in zip(self.knots_, signs)])
        self.model_ = SignConstrainedLogisticRegression(signs=expanded, alpha=self.alpha).fit(self._expand(X), y)
        self.classes_ = self.model_.classes_
        self.n_iter_ = self.model_.n_iter_
        return self

    def decision_function(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return self.model_.decision_function(self._expand(X))


class MonotonePairwiseLogistic(_Logit, ClassifierMixin, BaseEstimator):
    """Logistic regression with pairwise interactions, monotone over the training box:

        logit = b + sum_j w_j z_j + sum_{j<k} w_jk z_j z_k,   z = standardised features.

    d logit / d z_j = w_j + sum_k w_jk z_k is linear in z, so its extremes over the box of the training
    data are at the box's corners: requiring s_j (w_j + sum_k w_jk c_k) >= 0 at every corner c makes P
    rise (s_j = +1) or fall (-1) along feature j everywhere inside it (s_j = 0: free). Fitted by
    minimising the mean log-loss + alpha/2 |w|² + pair_alpha/2 |w_jk|² under those linear constraints
    (SLSQP). For up to 10 features (2^d corners).
    """

    MAX_FEATURES = 10

    def __init__(self, signs=None, alpha: float = 1e-3, pair_alpha: float = 0.03, squares: bool = False,
                 unpaired=(), bounds=None):
        self.signs = signs
        self.alpha = alpha
        self.pair_alpha = pair_alpha
        self.squares = squares
        self.unpaired = unpaired
        self.bounds = bounds

    def _design(self, X):
        Z = (X - self.mean_) / self.scale_
        return np.hstack([Z] + [Z[:, [a]] * Z[:, [b]] for a, b in self.pairs_])

    def fit(self, X, y):
        import itertools

        from scipy.optimize import minimize

        X, y = validate_data(self, X, y)
        _binary(self, y)
        self.classes_, target = np.unique(y, return_inverse=True)
        signs = _signs_for(self.signs, X.shape[1])
        X, signs, offset = self._split(X, signs)
        d = X.shape[1]
        if d > self.MAX_FEATURES:
            raise ValueError(f"{type(self).__name__} takes at most {self.MAX_FEATURES} features; got {d}")
        Z = _standardise(self, X)
        # with squares, the pair (j, j) is z_j²: its slope 2 w_jj z_j is linear in z too (corner rule holds);
        # no pair of two ``unpaired`` columns (X's indices; e.g. two inputs of one variable's axis, whose product
        # the fast table could not interpolate)
        n_columns = X.shape[1] + (offset is not None)  # X's before the split
        kept = self._kept(n_columns)
        alone = {kept.index(j) for j in self.unpaired if j in kept}
        self.pairs_ = [(a, b) for a, b in (itertools.combinations_with_replacement(range(d), 2) if self.squares
                                           else itertools.combinations(range(d), 2))
                       if a == b or not {a, b} <= alone]
        A = self._design(X)
        C = self._corner_rows(self._box(Z, n_columns), signs, 1 + A.shape[1])
        constraints = [{"type": "ineq", "fun": lambda theta: C @ theta, "jac": lambda theta: C}] if len(C) else []
        penalty = np.concatenate([np.full(d, self.alpha), np.full(len(self.pairs_), self.pair_alpha)])
        loss = (_penalised_log_loss(A, target, penalty) if offset is None
                else _penalised_cloglog_loss(A, target, penalty, offset))
        start = np.zeros(1 + A.shape[1])
        if offset is not None:  # the constant hazard that gives the observed share
            start[0] = _cloglog_start(target, offset)
        result = minimize(loss, start, jac=True, method="SLSQP", constraints=constraints, options={"maxiter": 1000})
        self.intercept_, self.coef_ = float(result.x[0]), result.x[1:1 + d]
        self.pair_coef_ = result.x[1 + d:]
        self.n_iter_ = int(result.nit)
        return self

    def _box(self, Z, n_columns: int) -> tuple[np.ndarray, np.ndarray]:
        """(low, high) of the standardised features over which the signs are kept: the training data's, widened
        to ``bounds`` (rows low and high by X's columns, NaN: none), such as the features at the corners of the
        design box the model answers in, where a combined feature (the drag viscosity at the highest rate and
        viscosity) can lie beyond every training run."""
        low, high = Z.min(axis=0), Z.max(axis=0)
        if self.bounds is not None:
            kept = self._kept(n_columns)
            given = (np.asarray(self.bounds, float)[:, kept] - self.mean_) / self.scale_
            low, high = np.fmin(low, given[0]), np.fmax(high, given[1])
        return low, high

    def _corner_rows(self, box, signs, width: int) -> np.ndarray:
        """Rows acting on theta = (b, w_j.., w_jk..) padded to ``width``: s_j * d logit / d z_j at each corner
        of ``box`` (the constraints C theta >= 0), duplicates dropped."""
        import itertools

        d, rows = len(box[0]), []
        for corner in itertools.product(*zip(*box)):
            for j in np.flatnonzero(signs):
                row = np.zeros(width)
                row[1 + j] = signs[j]
                for i, (a, b) in enumerate(self.pairs_):
                    if a == b == j:
                        row[1 + d + i] = signs[j] * 2 * corner[j]
                    elif j in (a, b):
                        row[1 + d + i] = signs[j] * corner[b if a == j else a]
                rows.append(row)
        return np.unique(np.array(rows), axis=0) if rows else np.zeros((0, width))

    def _split(self, X, signs):
        """(features, their signs, exposure column or None): the logistic form has no exposure."""
        return X, signs, None

    def _kept(self, n_columns: int) -> list[int]:
        """The columns of X that :meth:`_split` keeps as features."""
        return list(range(n_columns))

    def decision_function(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return self.intercept_ + self._design(X) @ np.concatenate([self.coef_, self.pair_coef_])


class MonotonePairwiseHazard(MonotonePairwiseLogistic):
    """A constant catch hazard per fiber pumped whose log has pairwise interactions, monotone over the box:

        P = 1 - exp(-n lambda),   ln lambda = b + sum_j w_j z_j + sum_{j<k} w_jk z_j z_k,

    ln n the ``exposure`` column (weight 1, as in :class:`MonotoneHazard`), z the other features standardised;
    the corner constraints of :class:`MonotonePairwiseLogistic` keep d ln lambda / d z_j to its sign inside
    the training box. Maximum likelihood (complementary log-log link) under those constraints (SLSQP).
    """

    def __init__(self, signs=None, exposure: int = 0, alpha: float = 1e-3, pair_alpha: float = 0.03,
                 squares: bool = False, unpaired=(), bounds=None):
        super().__init__(signs=signs, alpha=alpha, pair_alpha=pair_alpha, squares=squares, unpaired=unpaired,
                         bounds=bounds)
        self.exposure = exposure

    def _kept(self, n_columns: int) -> list[int]:
        return [j for j in range(n_columns) if j != self.exposure]

    def _split(self, X, signs):
        if not 0 <= self.exposure < X.shape[1]:
            raise ValueError(f"exposure must index one of the {X.shape[1]} columns; got {self.exposure!r}")
        keep = [j for j in range(X.shape[1]) if j != self.exposure]
        return X[:, keep], signs[keep], X[:, self.exposure]

    def log_hazard(self, X):
        """ln lambda(x): ln of the expected plugs per fiber pumped."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        keep = [j for j in range(X.shape[1]) if j != self.exposure]
        return self.intercept_ + self._design(X[:, keep]) @ np.concatenate([self.coef_, self.pair_coef_])

    def log_expected_plugs(self, X):
        """ln(n lambda): P = 1 - exp(-exp(this))."""
        check_is_fitted(self)
        X_checked = validate_data(self, X, reset=False)
        return self.log_hazard(X) + X_checked[:, self.exposure]

    def decision_function(self, X):
        """logit P (> 0 where P > 0.5, as scikit-learn's classifiers have it)."""
        p = self.predict_proba(X)[:, 1]
        return np.log(np.maximum(p, 1e-300)) - np.log(np.maximum(1 - p, 1e-300))

    def predict_proba(self, X):  # from the expected plugs directly (not the logistic of the logit)
        return _cloglog_probability(self.log_expected_plugs(X))


class GatedPairwiseHazard(MonotonePairwiseHazard):
    """The pairwise catch hazard behind a gate: a plug forms at the hazard per fiber pumped only in a share G
    of the runs whose fibers can hold one at all,

        P = G(x) (1 - exp(-n lambda(x))),   G = 1 / (1 + exp(-(c + sum_j g_j z_j))),

    lambda as in :class:`MonotonePairwiseHazard`, G logistic in the same standardised features with each g_j
    bounded to the sign s_j. G caps P below 1 where the runs say a plug is not certain however many fibers
    are pumped (fitted on the shipped runs: mostly a dilute stream and a fast flow). Both factors are
    monotone along each signed feature inside the box and positive, so their product is. Fitted from the
    ungated hazard's optimum by maximum likelihood under both sets of constraints (SLSQP)."""

    def __init__(self, signs=None, exposure: int = 0, alpha: float = 1e-3, pair_alpha: float = 0.03,
                 squares: bool = False, gate_alpha: float = 1e-3, unpaired=(), bounds=None):
        super().__init__(signs=signs, exposure=exposure, alpha=alpha, pair_alpha=pair_alpha, squares=squares,
                         unpaired=unpaired, bounds=bounds)
        self.gate_alpha = gate_alpha

    def fit(self, X, y):
        from scipy.optimize import minimize

        super().fit(X, y)  # the ungated optimum: the start, and the standardisation and pairs
        X, y = validate_data(self, X, y, reset=False)
        target = np.unique(y, return_inverse=True)[1]
        features, signs, offset = self._split(X, _signs_for(self.signs, X.shape[1]))
        A, Z = self._design(features), (features - self.mean_) / self.scale_
        d, width = Z.shape[1], 1 + A.shape[1]
        C = self._corner_rows(self._box(Z, X.shape[1]), signs, width + 1 + d)
        gate_rows = np.zeros((int(np.count_nonzero(signs)), width + 1 + d))
        for row, j in enumerate(np.flatnonzero(signs)):
            gate_rows[row, width + 1 + j] = signs[j]  # s_j g_j >= 0
        C = np.vstack([C, gate_rows])
        penalty = np.concatenate([np.full(d, self.alpha), np.full(len(self.pairs_), self.pair_alpha)])
        loss = _penalised_gated_loss(A, Z, target, penalty, self.gate_alpha, offset)
        start = np.concatenate([[self.intercept_], self.coef_, self.pair_coef_, [4.0], np.zeros(d)])  # G ~ 0.98
        result = minimize(loss, start, jac=True, method="SLSQP", options={"maxiter": 2000},
                          constraints=[{"type": "ineq", "fun": lambda theta: C @ theta, "jac": lambda theta: C}])
        self.intercept_, self.coef_, self.pair_coef_ = float(result.x[0]), result.x[1:1 + d], result.x[1 + d:width]
        self.gate_intercept_, self.gate_coef_ = float(result.x[width]), result.x[width + 1:]
        self.n_iter_ += int(result.nit)
        return self

    def gate_parts(self, X) -> tuple[np.ndarray, np.ndarray]:
        """(ln(n lambda), the gate's logit c + sum g_j z_j) at each row: P = G (1 - exp(-exp(eta)))."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        keep = [j for j in range(X.shape[1]) if j != self.exposure]
        logit = self.gate_intercept_ + ((X[:, keep] - self.mean_) / self.scale_) @ self.gate_coef_
        return super().log_expected_plugs(X), logit

    def _log_not(self, X):
        """ln(1 - P) = ln((1 - G) + G exp(-n lambda)), exact where P is near 1."""
        eta, z = self.gate_parts(X)
        plugs = np.exp(np.minimum(eta, 50.0))
        return np.logaddexp(-np.logaddexp(0, z), -np.logaddexp(0, -z) - plugs)

    def log_expected_plugs(self, X):
        """ln(-ln(1 - P)): the expected plugs of the ungated hazard that gives the same P, so that
        P = 1 - exp(-exp(this)) holds for this form too (the fast table tabulates the two parts instead:
        :meth:`gate_parts`)."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return np.log(np.maximum(-self._log_not(X), 1e-300))

    def predict_proba(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        not_p = np.exp(self._log_not(X))
        return np.column_stack([not_p, 1 - not_p])


class BridgingClassifier(ClassifierMixin, BaseEstimator):
    """P(bridge) with monotone constraints; see the module docstring.

    Parameters
    ----------
    family : "hazard", "hazard-pairwise", "hazard-gated", "logistic", "additive", "pairwise", "boosting" or "gp"
    monotone : sequence of -1/0/+1 per feature, a dict by column name, or None (no constraint)
    calibration : "sigmoid", "isotonic" or None; cross-validated with ``cv`` folds
    max_iter, learning_rate, max_leaf_nodes, min_samples_leaf, l2_regularization : boosting settings
    alpha : L2 penalty of the logistic, additive and hazard families
    knots : inner knots per feature of the additive and hazard families (at the training quantiles)
    pair_alpha : L2 penalty on the pairwise family's interaction weights
    unpaired : names of features the pairwise families pair with none of the others in it (by name: X a
        DataFrame), such as two inputs of one variable's axis
    bounds : {feature name: (low, high)} the pairwise families keep the signs over besides the training data's
        range (the features at the design box's corners: training.feature_bounds)
    """

    def __init__(self, family: str = "boosting", monotone=None, calibration: str | None = "sigmoid", cv: int = 5,
                 max_iter: int = 200, learning_rate: float = 0.05, max_leaf_nodes: int = 8,
                 min_samples_leaf: int = 10, l2_regularization: float = 1.0, alpha: float = 1e-3,
                 knots: int = 3, pair_alpha: float = 0.03, squares: bool = False, unpaired=(), bounds=None,
                 random_state=0):
        self.family = family
        self.monotone = monotone
        self.calibration = calibration
        self.cv = cv
        self.max_iter = max_iter
        self.learning_rate = learning_rate
        self.max_leaf_nodes = max_leaf_nodes
        self.min_samples_leaf = min_samples_leaf
        self.l2_regularization = l2_regularization
        self.alpha = alpha
        self.knots = knots
        self.pair_alpha = pair_alpha
        self.squares = squares
        self.unpaired = unpaired
        self.bounds = bounds
        self.random_state = random_state

    def _signs(self, n_features: int) -> np.ndarray:
        if self.monotone is None:
            return np.zeros(n_features, dtype=int)
        if isinstance(self.monotone, dict):
            names = getattr(self, "feature_names_in_", None)
            if names is None:
                raise ValueError("monotone given by name needs X as a DataFrame with those columns")
            unknown = set(self.monotone) - set(names)
            if unknown:
                raise ValueError(f"monotone names unknown features: {', '.join(sorted(unknown))}")
            return np.array([int(self.monotone.get(name, 0)) for name in names])
        signs = np.asarray(self.monotone, dtype=int)
        if signs.shape != (n_features,) or not np.isin(signs, (-1, 0, 1)).all():
            raise ValueError(f"monotone must hold -1, 0 or 1 for each of the {n_features} features; got {self.monotone}")
        return signs

    def _unpaired_columns(self) -> tuple[int, ...]:
        names = list(getattr(self, "feature_names_in_", []))
        missing = set(self.unpaired) - set(names)
        if missing:
            raise ValueError(f"unpaired names unknown features: {', '.join(sorted(missing))}")
        return tuple(names.index(name) for name in self.unpaired)

    def _bounds_columns(self):
        """``bounds`` as rows (low, high) by X's columns, NaN where none is given; None without bounds."""
        if self.bounds is None:
            return None
        names = list(getattr(self, "feature_names_in_", []))
        return np.array([[self.bounds.get(name, (np.nan, np.nan))[i] for name in names] for i in (0, 1)], float)

    def _family(self, signs):
        if self.family == "logistic":
            return SignConstrainedLogisticRegression(signs=signs, alpha=self.alpha)
        if self.family in ("hazard", "hazard-pairwise", "hazard-gated"):
            from .features import EXPOSURES

            names = list(getattr(self, "feature_names_in_", []))
            exposure = next((names.index(name) for name in EXPOSURES if name in names), 0)
            if self.family == "hazard":
                return MonotoneHazard(signs=signs, exposure=exposure, knots=self.knots, alpha=self.alpha)
            hazard = GatedPairwiseHazard if self.family == "hazard-gated" else MonotonePairwiseHazard
            return hazard(signs=signs, exposure=exposure, alpha=self.alpha, pair_alpha=self.pair_alpha,
                          squares=self.squares, unpaired=self._unpaired_columns(),
                          bounds=self._bounds_columns())
        if self.family == "additive":
            return MonotoneAdditiveLogistic(signs=signs, knots=self.knots, alpha=self.alpha)
        if self.family == "pairwise":
            return MonotonePairwiseLogistic(signs=signs, alpha=self.alpha, pair_alpha=self.pair_alpha,
                                            squares=self.squares, unpaired=self._unpaired_columns(),
                                            bounds=self._bounds_columns())
        if self.family == "boosting":
            from sklearn.ensemble import HistGradientBoostingClassifier

            return HistGradientBoostingClassifier(
                monotonic_cst=list(signs), max_iter=self.max_iter, learning_rate=self.learning_rate,
                max_leaf_nodes=self.max_leaf_nodes, min_samples_leaf=self.min_samples_leaf,
                l2_regularization=self.l2_regularization, early_stopping=False, random_state=self.random_state)
        if self.family == "gp":
            from sklearn.gaussian_process import GaussianProcessClassifier
            from sklearn.gaussian_process.kernels import RBF, ConstantKernel
            from sklearn.pipeline import make_pipeline
            from sklearn.preprocessing import StandardScaler

            kernel = ConstantKernel(1.0) * RBF(length_scale=np.ones(len(signs)))
            return make_pipeline(StandardScaler(), GaussianProcessClassifier(kernel, random_state=self.random_state))
        raise ValueError(f"family must be one of {', '.join(FAMILIES)}; got {self.family!r}")

    def fit(self, X, y):
        from sklearn.calibration import CalibratedClassifierCV

        if self.calibration not in CALIBRATIONS:
            raise ValueError(f"calibration must be one of {CALIBRATIONS}; got {self.calibration!r}")
        X, y = validate_data(self, X, y)
        _binary(self, y)
        self.classes_, target = np.unique(y, return_inverse=True)
        self.monotone_ = self._signs(X.shape[1])
        family = self._family(self.monotone_)
        folds = min(int(self.cv), int(np.bincount(target).min()))
        if self.calibration is not None and folds >= 2:
            self.model_ = CalibratedClassifierCV(family, method=self.calibration, cv=folds).fit(X, target)
            self.n_iter_ = self._iterations()
            return self
        else:
            self.model_ = clone(family).fit(X, target)
        self.n_iter_ = self._iterations()
        return self

    def log_expected_plugs(self, X):
        """ln of the expected plugs of a hazard family (P = 1 - exp(-exp(this))), exact where P rounds to 1."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        if not hasattr(self.model_, "log_expected_plugs"):
            raise ValueError(f"the {self.family} family has no exposure form")
        return self.model_.log_expected_plugs(X)

    def gate_parts(self, X) -> tuple[np.ndarray, np.ndarray]:
        """(ln(n lambda), gate logit) of the hazard-gated family (:meth:`GatedPairwiseHazard.gate_parts`)."""
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        if not hasattr(self.model_, "gate_parts"):
            raise ValueError(f"the {self.family} family has no gate")
        return self.model_.gate_parts(X)

    def _iterations(self) -> int:
        """Iterations of the fitted family (largest over calibration folds): boosting rounds, L-BFGS or Laplace steps."""
        models = [c.estimator for c in getattr(self.model_, "calibrated_classifiers_", [])] or [self.model_]
        counts = []
        for model in models:
            last = model[-1] if hasattr(model, "steps") else model
            counts.append(int(getattr(last, "n_iter_", 0) or getattr(getattr(last, "base_estimator_", None),
                                                                      "n_iter_", 0) or 0))
        return max(counts) if counts else 0

    def predict_proba(self, X):
        check_is_fitted(self)
        X = validate_data(self, X, reset=False)
        return self.model_.predict_proba(X)

    def predict(self, X):
        check_is_fitted(self)
        return self.classes_[(self.predict_proba(X)[:, 1] > 0.5).astype(int)]

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.classifier_tags.multi_class = False
        return tags
