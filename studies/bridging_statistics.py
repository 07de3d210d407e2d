"""Statistics the studies share: exact intervals of run counts and the half-chance point of a fit.

A study counts runs that end with a permanent plug; these helpers turn counts
into intervals (Clopper-Pearson for fractions of runs, Garwood for plugs per
fiber, a model's predictive interval of a count, held-out scores) and fits (logistic in ln x for
the value where half the runs bridge).
"""

from __future__ import annotations

import math
import sys


def proportion_error_bars(successes, trials, level: float = 0.95):
    """Lower and upper error-bar lengths of k/n: the exact (Clopper-Pearson) interval; zero where n = 0."""
    from scipy.stats import binomtest

    lower, upper = [], []
    for k, n in zip(successes, trials):
        k, n = int(k), int(n)
        if n == 0:
            lower.append(0.0), upper.append(0.0)
            continue
        ci = binomtest(k, n).proportion_ci(confidence_level=level)
        lower.append(k / n - ci.low), upper.append(ci.high - k / n)
    return lower, upper


def predictive_interval(n: int, members, level: float = 0.95) -> tuple[int, int]:
    """Central ``level`` interval of k of ``n`` seeds under the mixture over a model's refits b of
    Binomial(n, P_b) (``members``: the refits' P at one cell): the model's uncertainty and the seeds' chance."""
    import numpy as np
    from scipy.stats import binom

    k = np.arange(n + 1)
    pmf = binom.pmf(k[:, None], n, np.asarray(members, float)[None, :]).mean(axis=1)
    cdf = np.cumsum(pmf)
    tail = (1 - level) / 2
    return int(np.searchsorted(cdf, tail - 1e-12)), int(np.searchsorted(cdf, 1 - tail - 1e-12))


def held_out_scores(bridged, runs, p) -> dict:
    """The held-out runs' mean log loss and Brier score under the model's P of their cells (sklearn.metrics,
    each cell's k bridged and n - k not as two weighted labels at its P); P is clipped to [1e-12, 1 - 1e-12]."""
    import numpy as np
    from sklearn.metrics import brier_score_loss, log_loss

    k, n = np.asarray(bridged, float), np.asarray(runs, float)
    p = np.clip(np.asarray(p, float), 1e-12, 1 - 1e-12)
    labels, probability, weight = np.r_[np.ones_like(k), np.zeros_like(k)], np.r_[p, p], np.r_[k, n - k]
    return {"held_out_log_loss": float(log_loss(labels, probability, sample_weight=weight, labels=[0, 1])),
            "held_out_brier": float(brier_score_loss(labels, probability, sample_weight=weight))}


def half_chance_loading(plugs: int, exposure: float, fibers_per_loading: float) -> tuple[float, float]:
    """Per-fiber bridging hazard and the loading with an even chance to bridge within the pumped volume.

    With a constant chance per injected fiber, P(bridge) = 1 - exp(-lambda n), n the fibers pumped;
    lambda = plugs / exposure (maximum likelihood over runs censored at bridging; exposure = fibers
    injected until each run's plug formed or the run ended), and n = fibers_per_loading x loading, so P = 1/2 at
    loading = ln 2 / (lambda x fibers_per_loading). NaN when no run bridged.
    """
    if plugs == 0 or exposure <= 0:
        return 0.0, float("nan")
    hazard = plugs / exposure
    return hazard, math.log(2) / (hazard * fibers_per_loading)


def logistic_half_point(values, bridged, resamples: int = 2000, seed: int = 0) -> dict:
    """Value (a loading, a modulus) at which half the runs bridge: logistic fit of bridged against ln(value).

    P(bridge) = 1 / (1 + exp(-(a + b ln x))), maximum likelihood (scikit-learn, no penalty); the
    half-chance value is exp(-a/b). 95 % interval: percentiles over ``resamples`` bootstrap
    resamples of the runs within each level. NaN when the fit does not rise with the value
    (b <= 0) or every run has the same outcome; infinite when it rises too slowly for exp(-a/b) to
    be a float. The interval is taken over the resamples with a finite value, and NaN when they are
    fewer than half. Keys: value, low, high, slope.
    """
    import numpy as np
    from sklearn.linear_model import LogisticRegression

    c, y = np.log(np.asarray(values, dtype=float)), np.asarray(bridged, dtype=bool)

    def fit(c, y):
        if y.all() or not y.any():
            return float("nan"), float("nan")
        model = LogisticRegression(C=math.inf, max_iter=1000).fit(c[:, None], y)
        a, b = float(model.intercept_[0]), float(model.coef_[0, 0])
        if b <= 0:
            return float("nan"), b
        return (math.exp(-a / b) if -a / b < math.log(sys.float_info.max) else math.inf), b

    half, slope = fit(c, y)
    rng = np.random.default_rng(seed)
    groups = [np.flatnonzero(c == level) for level in np.unique(c)]
    draws = []
    for _ in range(resamples):
        pick = np.concatenate([rng.choice(g, size=len(g)) for g in groups])
        draws.append(fit(c[pick], y[pick])[0])
    draws = np.asarray(draws)
    finite = draws[np.isfinite(draws)]
    low, high = (np.percentile(finite, [2.5, 97.5]) if len(finite) > resamples / 2 else (float("nan"),) * 2)
    return {"value": half, "low": float(low), "high": float(high), "slope": slope}


def hazard_interval(plugs: int, exposure: float, level: float = 0.95) -> tuple[float, float]:
    """Exact (Garwood) confidence interval of a Poisson rate: plugs over exposure (fibers)."""
    from scipy.stats import chi2

    tail = (1 - level) / 2
    low = chi2.ppf(tail, 2 * plugs) / 2 if plugs > 0 else 0.0
    high = chi2.ppf(1 - tail, 2 * plugs + 2) / 2
    return low / exposure, high / exposure
