"""A treatment stage split over its entrances: the rate each perforation (or fracture entrance) takes, P per
entrance, and the chance that at least k of them bridge.

A stage pumps its rate and volume through n open entrances; each takes its share w_i (uniform unless a split
is given), so entrance i sees the rate w_i ṁ and, for the exposure form, the volume w_i V (the fibers travel
with the fluid). The model answers per entrance (:func:`fiberdesign.surrogate.envelope.check_design`, which
also refuses a rate beyond the laminar flow model). Entrances bridge independently given their P (each is its
own restriction, fed by its own share of fibers), so the number that bridge is Poisson-binomial over the P_i
(binomial for a uniform split; ``scipy.stats.poisson_binom``). Its interval is taken over the model's
bootstrap refits: each refit's P_i give one P(at least k), and the 2.5 % and 97.5 % points of those are the
band (the refits carry the model's uncertainty jointly across the entrances, which a product of per-entrance
intervals would not).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fiberdesign.errors import InputError

MAX_ENTRANCES = 10_000  # open perforations or entrances in one stage: beyond any completion


@dataclass(frozen=True)
class Stage:
    """A stage's total ``rate`` (kg/s) over ``entrances`` open entrances, split by ``split`` (relative
    weights, one per entrance; uniform when empty) and pumping ``volume`` m³ (None: each entrance the model's
    training volume)."""

    rate: float
    entrances: int
    split: tuple[float, ...] = ()
    volume: float | None = None

    def __post_init__(self):
        if isinstance(self.entrances, bool) or not isinstance(self.entrances, int) \
                or not 1 <= self.entrances <= MAX_ENTRANCES:
            raise InputError("--entrances", f"a whole number of open entrances in [1, {MAX_ENTRANCES}]",
                             self.entrances)
        if self.split:
            weights = np.asarray(self.split, float)
            if len(weights) != self.entrances:
                raise InputError("--split", f"one weight per entrance ({self.entrances})", len(weights))
            if not (np.all(np.isfinite(weights)) and np.all(weights >= 0) and weights.sum() > 0):
                raise InputError("--split", "finite weights >= 0, not all zero", list(self.split))

    @property
    def shares(self) -> np.ndarray:
        """Each entrance's share of the stage's rate and volume (sums to 1)."""
        if not self.split:
            return np.full(self.entrances, 1.0 / self.entrances)
        weights = np.asarray(self.split, float)
        return weights / weights.sum()


@dataclass
class StageCheck:
    """Per entrance: rate (kg/s), P and its 95 % interval; ``at_least[k - 1]`` the chance that at least k
    entrances bridge, with its interval; ``checks`` the design check of each distinct entrance (warnings,
    least loading, nearest runs)."""

    stage: Stage
    rates: np.ndarray
    probabilities: np.ndarray
    intervals: np.ndarray  # entrances x 2
    at_least: np.ndarray  # P(at least k bridge), k = 1..n
    at_least_intervals: np.ndarray  # n x 2
    checks: list = field(default_factory=list)

    def as_dict(self) -> dict:
        return {"entrances": self.stage.entrances, "stage_rate_kg_per_s": self.stage.rate,
                "stage_volume_m3": self.stage.volume, "shares": self.stage.shares.tolist(),
                "rates_kg_per_s": self.rates.tolist(), "probabilities": self.probabilities.tolist(),
                "intervals_95": self.intervals.tolist(),
                "at_least": [{"k": k + 1, "probability": float(p), "interval_95": [float(lo), float(hi)]}
                             for k, (p, (lo, hi)) in enumerate(zip(self.at_least, self.at_least_intervals))]}


def at_least(probabilities) -> np.ndarray:
    """P(at least k of the entrances bridge), k = 1..n, when entrance i bridges with ``probabilities[i]``,
    independently: the survival function of the Poisson-binomial distribution."""
    from scipy import stats

    p = np.asarray(probabilities, float)
    return stats.poisson_binom(p).sf(np.arange(len(p)))


def uniform_at_least(probability, entrances: int, k: int):
    """P(at least ``k`` of ``entrances`` bridge) when each bridges with ``probability`` (an array),
    independently: the binomial survival function P(X >= k), :func:`scipy.special.bdtrc` (k - 1, n, p)
    (scipy.special rather than scipy.stats: the latter's import would take half of a fast envelope's budget)."""
    from scipy.special import bdtrc

    return bdtrc(k - 1, entrances, np.asarray(probability, float))


def stage_probability(model, values: dict, entrances: int, at_least_k: int | None, volume: float | None):
    """P over design ``values`` (SI arrays by name, the rate the stage's total) for a stage split evenly over
    ``entrances``: per entrance (each at rate / n and volume / n) when ``at_least_k`` is None, else P(at least
    k of n bridge); with its 95 % band over the model's refits (None without refits). Returns (P, low, high)."""
    from .envelope import has_band

    each = {**values, "rate": np.asarray(values["rate"], float) / entrances}
    volume = None if volume is None else volume / entrances
    p = model.probability(each, volume)
    if not has_band(model):
        return (p if at_least_k is None else uniform_at_least(p, entrances, at_least_k)), None, None
    if at_least_k is None:
        low, high = model.band(each, volume=volume)
        return p, low, high
    size = len(p)
    low, high = np.empty(size), np.empty(size)
    for start in range(0, size, 20_000):  # refits x chunk at a time: a grid's draws would fill GBs
        chunk = {k: np.asarray(v)[start:start + 20_000] if np.ndim(v) else v for k, v in each.items()}
        draws = uniform_at_least(model.member_probabilities(chunk, volume), entrances, at_least_k)
        low[start:start + draws.shape[1]], high[start:start + draws.shape[1]] = np.percentile(draws, [2.5, 97.5], axis=0)
    return uniform_at_least(p, entrances, at_least_k), low, high


@dataclass(frozen=True)
class EvenStage:
    """A stage split evenly over ``entrances`` for an envelope (:func:`~fiberdesign.surrogate.envelope.envelope`):
    its rate and volume are the stage's, each entrance takes 1/n of both; P per entrance, or with ``at_least``
    the chance that at least that many bridge."""

    entrances: int
    at_least: int | None = None

    def __post_init__(self):
        Stage(1.0, self.entrances)  # the same limits as a stage's check
        k = self.at_least
        if k is not None and (isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= self.entrances):
            raise InputError("--at-least", f"a whole number in [1, {self.entrances}] (the entrances)", k)

    def entrance_values(self, fixed: dict) -> dict:
        """The fixed design values one entrance sees: the stage's rate shared out evenly, the others as given."""
        return {**fixed, "rate": fixed["rate"] / self.entrances} if "rate" in fixed else dict(fixed)

    def probability(self, model, values: dict, volume: float | None):
        """(P, low, high) over ``values`` (the stage's rate): :func:`stage_probability`."""
        return stage_probability(model, values, self.entrances, self.at_least, volume)


def slip_checked(written: dict, stage) -> dict:
    """The design values as written (by variable name) that the bare-number rule checks against the model's
    training ranges (:func:`~fiberdesign.surrogate.variables.refuse_unit_slips`): with a stage (a :class:`Stage`
    or :class:`EvenStage`), all but the rate, which is the stage's and not an entrance's."""
    return {k: v for k, v in written.items() if stage is None or k != "rate"}


def even_stage(entrances: int | None, at_least: int | None) -> EvenStage | None:
    """The :class:`EvenStage` of ``--entrances`` and ``--at-least`` (None without entrances)."""
    if entrances is None:
        if at_least is not None:
            raise InputError("--at-least", "given with --entrances (a stage's entrances)", at_least)
        return None
    return EvenStage(entrances, at_least)


def check_stage(model, values: dict, stage: Stage, runs=None, labels: dict | None = None,
                display=None) -> StageCheck:
    """P per entrance, and of at least k of them bridging, for ``stage`` at the design ``values`` (SI by
    variable name, without the rate: the stage sets it); ``display``: the units its checks show
    (:class:`~fiberdesign.surrogate.variables.Display`)."""
    from .envelope import check_design

    if "rate" in values:
        raise InputError("--rate", "left out for a stage (--stage-rate sets each entrance's rate)", values["rate"])
    shares = stage.shares
    rates = stage.rate * shares
    probabilities, intervals, draws, checks = [], [], [], {}
    for share, rate in zip(shares, rates):
        key = float(share)
        if key not in checks:  # entrances of one share are one check
            volume = None if stage.volume is None else stage.volume * share
            point = {**values, "rate": float(rate)}
            result = check_design(model, point, runs=runs, labels=labels, volume=volume, display=display)
            full = {k: [v] for k, v in result.values.items()}
            checks[key] = (result, model.member_probabilities(full, volume)[:, 0])
        result, member = checks[key]
        probabilities.append(result.probability)
        intervals.append(result.interval if result.interval is not None else (np.nan, np.nan))
        draws.append(member)
    draws = np.stack(draws, axis=1)  # refits x entrances
    per_refit = np.stack([at_least(row) for row in draws])
    low, high = np.percentile(per_refit, [2.5, 97.5], axis=0)
    return StageCheck(stage, rates, np.asarray(probabilities), np.asarray(intervals, float),
                      at_least(probabilities), np.stack([low, high], axis=1), [c[0] for c in checks.values()])
