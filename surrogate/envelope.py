"""Bridging envelopes and design checks from a trained surrogate.

:func:`envelope` evaluates P(bridge) on an n x n grid over two design
variables (log-spaced where the training range is positive), the others
fixed; it returns the grid, the p = 0.5 boundary (matplotlib's contour
generator) and writes a PNG with the 0.1-0.9 band and the training runs.
:func:`check_design` gives the probability at one point, a verdict, the least
loading with P >= 0.9 at those conditions (bisection: the model is monotone
in the loading), the nearest simulated runs, and warnings for points outside
the training ranges or beyond the laminar flow model.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fiberdesign.errors import InputError
from fiberdesign.groups import ANSWER_THROAT_REYNOLDS
from fiberdesign.outcome import OutcomeCriteria

from .variables import VARIABLES, Display, checked_point, variable

MAX_GRID = 1000  # points per envelope axis: 10^6 evaluations, about a second from the fast table


@dataclass
class Envelope:
    """P(bridge) over a grid of two design variables, the others fixed: the p = 0.5 boundary (segments of
    (x, y) points, SI), the bootstrap refits' 2.5 % and 97.5 % maps (``low``, ``high``), the pumped volume P
    is for (m³) and the seed spread of the training runs."""

    x: str
    y: str
    x_values: np.ndarray  # SI
    y_values: np.ndarray
    probability: np.ndarray  # (len(y), len(x)); NaN beyond the laminar flow model (no answer there)
    boundary: list  # [(x, y) arrays] of the p = 0.5 contour, SI
    fixed: dict
    low: np.ndarray | None = None  # 2.5 % and 97.5 % of P over the model's bootstrap refits, same grid
    high: np.ndarray | None = None
    volume: float | None = None  # m³ pumped (None: the training runs' volume)
    seed_spread: list = field(default_factory=list)  # replicated training points in this plane (seed_spread())
    display: Display = field(default_factory=Display)  # the units its tables, plot and text show
    entrances: int | None = None  # a stage split evenly over this many entrances: the rate is the stage's
    at_least: int | None = None  # with entrances: P is that of at least this many bridging (None: per entrance)

    @property
    def quantity(self) -> str:
        """What the envelope's P is the chance of."""
        if self.entrances is None:
            return "P(bridge)"
        if self.at_least is None:
            return f"P(bridge) per entrance of {self.entrances}"
        return f"P(at least {self.at_least} of {self.entrances} bridge)"

    def column(self, name: str) -> str:
        """The table column of axis ``name`` in the display's units (a stage's rate: ``stage_rate_...``)."""
        column = self.display.column(VARIABLES[name])
        return f"stage_{column}" if name == "rate" and self.entrances is not None else column

    @property
    def unanswered(self) -> int:
        """Grid points beyond the laminar flow model's range (throat Reynolds number), left without a P."""
        return int(np.isnan(self.probability).sum())

    @property
    def boundary_columns(self) -> list[str]:
        return ["segment", self.column(self.x), self.column(self.y)]

    def boundary_rows(self) -> list[dict]:
        """The p = 0.5 boundary as rows (segment, x and y in the display's units)."""
        vx, vy, show = VARIABLES[self.x], VARIABLES[self.y], self.display
        return [{"segment": k, self.column(self.x): float(show.value(vx, xs)),
                 self.column(self.y): float(show.value(vy, ys))}
                for k, segment in enumerate(self.boundary) for xs, ys in segment]

    def boundary_table(self):
        """:meth:`boundary_rows` as a DataFrame."""
        import pandas as pd

        return pd.DataFrame(self.boundary_rows(), columns=self.boundary_columns)


def _axis(model, name: str, n: int, entrances: float = 1.0, where: str = "--x") -> np.ndarray:
    """``n`` values over the training range of ``name``; a stage's rate: ``entrances`` times each entrance's."""
    low, high = model.ranges.get(name, (None, None))
    if low is None:
        raise InputError(where, "a variable the model was trained over", name,
                         hint=f"trained over: {', '.join(model.ranges)}")
    scale = entrances if name == "rate" else 1
    return VARIABLES[name].axis(low * scale, high * scale, n)


def parse_fixed(items, density=None) -> tuple[dict[str, float], dict[str, str]]:
    """``["viscosity=60cP", "stiffness=3.7MPa"]`` -> SI values by variable name (each named once), and the
    values as written (for :func:`~fiberdesign.surrogate.variables.refuse_unit_slips`); a volume rate
    (``rate=10bpm``) is converted with ``density`` (the model's fluid density, kg/m³, or a function returning
    it, called only then)."""
    fixed, written = {}, {}
    for item in items or []:
        if "=" not in item:
            raise InputError("--fix", "name=value with a unit, e.g. viscosity=60cP", item)
        name, value = item.split("=", 1)
        var = variable(name.strip(), "--fix")
        if var.name in fixed:
            raise InputError("--fix", f"each variable at most once ({var.name} is given twice)", item)
        fixed[var.name] = var.to_si(value.strip(), f"--fix {var.name}", density)
        written[var.name] = value.strip()
    return fixed, written


def envelope(model, x: str = "loading", y: str = "rate", fixed: dict | None = None, n: int = 100,
             volume: float | None = None, display: Display | None = None, stage=None) -> Envelope:
    """P(bridge) and its bootstrap 95 % band over an n x n grid of ``x`` and ``y`` (training ranges), the other
    variables at ``fixed``, for ``volume`` m³ pumped (default: the training runs'); NaN where the throat
    Reynolds number exceeds :data:`ANSWER_THROAT_REYNOLDS` (as :func:`check_design`). ``display``: the
    units its tables and plot show (default: lab units). ``stage``: a
    :class:`~fiberdesign.surrogate.stage.EvenStage`, whose rate (an axis or fixed) and volume are the stage's,
    each of its entrances taking 1/n of both; P is then its ``probability``."""
    import contourpy

    from .features import throat_reynolds

    vx, vy = variable(x, "--x"), variable(y, "--y")
    if vx.name == vy.name:
        raise InputError("--y", f"a variable other than --x = {x}", y)
    if isinstance(n, bool) or not isinstance(n, int) or not 2 <= n <= MAX_GRID:
        raise InputError("--n", f"a whole number in [2, {MAX_GRID}]", n)
    fixed = dict(fixed or {})
    for name in (vx.name, vy.name):
        if name in fixed:
            raise InputError("--fix", f"variables other than the axes {x} and {y}", name)
    share = 1 / stage.entrances if stage is not None else 1.0  # of the rate each restriction takes
    checked_point(model.base, stage.entrance_values(fixed) if stage is not None else fixed,
                  {k: f"--fix {k}" for k in fixed})
    xs, ys = _axis(model, vx.name, n, 1 / share), _axis(model, vy.name, n, 1 / share, "--y")
    X, Y = np.meshgrid(xs, ys)
    values = {vx.name: X.ravel(), vy.name: Y.ravel(), **{k: np.full(X.size, v) for k, v in fixed.items()}}
    values.setdefault("rate", np.full(X.size, model.defaults["rate"] / share))
    volume = model.checked_volume(volume)
    if stage is None:
        p, band = model.probability(values, volume), (model.band(values, volume=volume) if has_band(model) else None)
    else:
        p, *band = stage.probability(model, values, volume)
        band = band if band[0] is not None else None
    full = {name: values.get(name, np.full(X.size, model.defaults[name])) for name in ("viscosity", "restriction_diameter")}
    beyond = (throat_reynolds(values["rate"] * share, full["viscosity"], full["restriction_diameter"])
              > ANSWER_THROAT_REYNOLDS).reshape(X.shape)
    p = np.where(beyond, np.nan, p.reshape(X.shape))  # as check_design: no answer beyond the laminar flow model
    low, high = (np.where(beyond, np.nan, b.reshape(X.shape)) for b in band) if band is not None else (None, None)
    lines = contourpy.contour_generator(X, Y, np.ma.masked_invalid(p)).lines(0.5)
    boundary = [list(zip(line[:, 0], line[:, 1])) for line in lines]
    spread = seed_spread(model, vx.name, vy.name, fixed, volume) if volume is None and stage is None else []
    return Envelope(vx.name, vy.name, xs, ys, p, boundary, fixed, low, high, volume, spread, display or Display(),
                    stage.entrances if stage else None, stage.at_least if stage else None)


SPREAD_COLUMNS = ("k", "n", "observed", "seeds_low", "seeds_high", "model_p", "model_low", "model_high")


def seed_spread(model, x: str, y: str, fixed: dict, volume: float | None = None, min_seeds: int = 2,
                plane_tolerance: float = 0.01) -> list[dict]:
    """The training points near the envelope's plane run with ``min_seeds`` or more seeds: per point its
    design values (SI), k of n seeds bridged, the Clopper-Pearson 95 % interval of k/n (the seed spread)
    and the model's P with its bootstrap 95 % band at the point's own values. Near the plane: every variable
    but ``x`` and ``y`` lies within ``plane_tolerance`` of its training range's span (on its axis scale)
    of ``fixed`` (else the base scene's value), e.g. a study's 3.697 MPa on the base's 3.7 MPa."""
    runs = model.run_columns
    if not runs or not len(runs["run"]):
        return []
    keep = np.asarray([o != "failed" for o in runs["outcome"]])
    for name, (low, high) in model.ranges.items():
        if name not in (x, y):
            var = VARIABLES[name]
            plane = fixed.get(name, model.defaults[name])
            keep &= np.abs(var.to_unit(low, high, np.asarray(runs[name], float)) - var.to_unit(low, high, plane)) \
                <= plane_tolerance
    groups: dict = {}
    for i in np.flatnonzero(keep):
        key = tuple(f"{float(runs[name][i]):.8g}" for name in model.ranges)
        groups.setdefault(key, []).append(i)
    points = [members for members in groups.values() if len(members) >= min_seeds]
    if not points:
        return []
    first = [members[0] for members in points]
    values = {name: np.asarray(runs[name], float)[first] for name in model.ranges}
    model_p = model.probability(values, volume)
    low, high = model.band(values, volume=volume) if has_band(model) else (np.full(len(points), np.nan),) * 2
    rows = []
    for i, members in enumerate(points):
        k, n = int(np.sum(np.asarray(runs["bridged"], bool)[members])), len(members)
        seeds_low, seeds_high = clopper_pearson(k, n)
        rows.append({**{name: float(values[name][i]) for name in model.ranges}, "k": k, "n": n, "observed": k / n,
                     "seeds_low": seeds_low, "seeds_high": seeds_high, "model_p": float(model_p[i]),
                     "model_low": float(low[i]), "model_high": float(high[i])})
    return sorted(rows, key=lambda r: (r[y], r[x]))


def clopper_pearson(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) interval of a binomial share k/n: the alpha/2 quantile of Beta(k, n-k+1)
    and the 1-alpha/2 quantile of Beta(k+1, n-k), with 0 and 1 at the ends (as scipy.stats.binomtest)."""
    # the beta quantiles of scipy.special, not scipy.stats.binomtest: scipy.stats' import (1.5 s here)
    # would be half of a fast envelope's budget
    from scipy.special import betaincinv

    alpha = 1 - level
    low = 0.0 if k == 0 else float(betaincinv(k, n - k + 1, alpha / 2))
    high = 1.0 if k == n else float(betaincinv(k + 1, n - k, 1 - alpha / 2))
    return low, high


def has_band(model) -> bool:
    """True when ``model`` (a Surrogate or its table) carries the bootstrap refits' band."""
    return (bool(getattr(model, "members", None)) or getattr(model, "low", None) is not None
            or getattr(model, "member_eta", None) is not None)


def write_envelope(env: Envelope, out, runs=None) -> tuple:
    """``out/envelope.png`` (with ``runs``, columns by name as ``Surrogate.run_columns``, overlaid when there
    are any) and ``out/boundary.csv``; returns (png path, boundary rows)."""
    import csv
    from pathlib import Path

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = env.boundary_rows()
    # the csv module, not pandas: pandas' import (0.4 s) would be most of a fast envelope's budget
    with open(out / "boundary.csv", "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=env.boundary_columns, lineterminator="\n")
        writer.writeheader()
        writer.writerows({k: repr(v) if isinstance(v, float) else v for k, v in row.items()} for row in rows)
    if env.seed_spread:
        with open(out / "seed_spread.csv", "w", newline="", encoding="utf-8") as handle:
            vx, vy, show = VARIABLES[env.x], VARIABLES[env.y], env.display
            writer = csv.DictWriter(handle, fieldnames=[env.column(env.x), env.column(env.y), *SPREAD_COLUMNS],
                                    lineterminator="\n")
            writer.writeheader()
            writer.writerows({env.column(env.x): float(show.value(vx, r[env.x])),
                              env.column(env.y): float(show.value(vy, r[env.y])),
                              **{k: r[k] for k in SPREAD_COLUMNS}} for r in env.seed_spread)
    # a stage's axes are not a run's: the training runs are left off its plot
    shown_runs = runs if runs is not None and len(runs["run"]) and env.entrances is None else None
    plot_envelope(env, out / "envelope.png", runs=shown_runs)
    return out / "envelope.png", rows


def plot_envelope(env: Envelope, path=None, runs=None, title: str | None = None, *, ax=None):
    """P(bridge) over the envelope's grid with its p = 0.5 line and band, the training runs and the seed
    spread; draws on ``ax`` (default: a new figure) and returns the Figure (saved to ``path`` if given)."""
    from fiberdesign.figures import figure_and_axes, finish

    vx, vy, show = VARIABLES[env.x], VARIABLES[env.y], env.display
    X, Y = np.meshgrid(show.value(vx, env.x_values), show.value(vy, env.y_values))
    own = ax is None
    fig, ax = figure_and_axes(ax, figsize=(7, 6))
    if env.unanswered:  # the cells left blank show this grey
        ax.set_facecolor("0.8")
        ax.text(0.99, 0.01, f"grey: throat Re > {ANSWER_THROAT_REYNOLDS:.0f}, beyond the laminar flow model: no "
                "answer", transform=ax.transAxes, ha="right", va="bottom", fontsize=7)
    mesh = ax.pcolormesh(X, Y, np.ma.masked_invalid(env.probability), cmap="RdYlGn", vmin=0, vmax=1,
                         shading="auto")
    fig.colorbar(mesh, ax=ax, label=env.quantity)
    masked = np.ma.masked_invalid(env.probability)
    ax.contourf(X, Y, masked, levels=[0.1, 0.9], colors="none", hatches=["//"], alpha=0)
    band = ax.contour(X, Y, masked, levels=[0.1, 0.9], colors="k", linestyles=":", linewidths=1)
    ax.clabel(band, fmt="%.1f", fontsize=8)
    ax.contour(X, Y, masked, levels=[0.5], colors="k", linewidths=2)
    if env.low is not None:  # where the p = 0.5 line lies over the bootstrap refits: between these two
        for edge in (env.low, env.high):
            ax.contour(X, Y, np.ma.masked_invalid(edge), levels=[0.5], colors="b", linestyles="--", linewidths=1.2)
        ax.plot([], [], "b--", lw=1.2, label="p = 0.5 at the model's 2.5 % and 97.5 % (bootstrap)")
    if runs is not None and len(runs["run"]):
        bridged_runs = np.asarray(runs["bridged"], bool)
        for bridged, marker, label in ((True, "o", "training run bridged (any other values)"),
                                       (False, "x", "training run did not bridge")):
            sel = bridged_runs == bridged
            ax.scatter(show.value(vx, np.asarray(runs[env.x], float)[sel]), show.value(vy, np.asarray(runs[env.y], float)[sel]),
                       marker=marker, c="k", s=18, label=label, alpha=0.6)
    if env.seed_spread:  # the seed spread beside the model: observed share k/n in the same colours as P
        sx = show.value(vx, np.array([r[env.x] for r in env.seed_spread]))
        sy = show.value(vy, np.array([r[env.y] for r in env.seed_spread]))
        ax.scatter(sx, sy, c=[r["observed"] for r in env.seed_spread], cmap="RdYlGn", vmin=0, vmax=1, s=70,
                   edgecolors="k", linewidths=1.2, zorder=5, clip_on=False,
                   label="replicated runs: share of seeds bridged (colour), k/n")
        for xv, yv, r in zip(sx, sy, env.seed_spread):
            ax.annotate(f"{r['k']}/{r['n']}", (xv, yv), textcoords="offset points", xytext=(0, -11), fontsize=6,
                        ha="center", va="top", zorder=6, annotation_clip=False)
    if mark_paper_point(ax, env) or (runs is not None and len(runs["run"])) or env.low is not None or env.seed_spread:
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.13), ncol=2, fontsize=7, frameon=False)
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    for axis, values, var in ((ax.xaxis, env.x_values, vx), (ax.yaxis, env.y_values, vy)):
        if values[0] > 0 and var.log_axis:
            (ax.set_xscale if axis is ax.xaxis else ax.set_yscale)("log")
            axis.set_major_locator(LogLocator(subs=(1.0, 2.0, 5.0)))
            axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            axis.set_minor_formatter(NullFormatter())
    for setter, var in ((ax.set_xlabel, vx), (ax.set_ylabel, vy)):
        stage = "stage " if var.name == "rate" and env.entrances else ""
        setter(f"{stage}{show.label(var)}, {show.unit(var)}")
    fixed = ", ".join(f"{k} {show.format(VARIABLES[k], v)}" for k, v in env.fixed.items()) or "others at the base scene"
    fixed += f"\na stage over {env.entrances} entrances (even split): {env.quantity}" if env.entrances else ""
    if env.volume is not None:
        fixed += f"; {env.volume:.3g} m³ pumped"
    ax.set_title(title or f"Bridging envelope (p = 0.5 bold, 0.1 and 0.9 dotted)\n{fixed}", fontsize=10)
    return finish(fig, path, own=own)


def mark_paper_point(ax, env: Envelope) -> bool:
    """Mark the paper's Table 4 set-up (the package's default scene: 17 g/L, 3.7 MPa, 1 kg/s, 60 cP, fibers
    15 mm long, a 0.25 in restriction) on ``ax`` when it lies on the envelope's axes; True if marked."""
    from fiberdesign.scene import Scene

    vx, vy, show = VARIABLES[env.x], VARIABLES[env.y], env.display
    paper = Scene()
    x, y = vx.of(paper), vy.of(paper)
    if env.entrances or not (min(env.x_values) <= x <= max(env.x_values)
                             and min(env.y_values) <= y <= max(env.y_values)):
        return False
    ax.plot([show.value(vx, x)], [show.value(vy, y)], "*", color="tab:blue", mec="k", ms=16, zorder=7,
            label="the paper's Table 4 set-up")
    return True


@dataclass
class DesignCheck:
    """The answer to "will this design bridge?": P with its 95 % interval over the bootstrap refits, the
    verdict (bridges at P >= 0.9, does not at P <= 0.1, uncertain between), the least loading with P >= 0.9
    at these conditions, the nearest simulated runs, and warnings (outside the training ranges, a variable the
    runs never varied)."""

    probability: float
    verdict: str
    least_loading_p90: float | None  # kg/m³ = g/L; None if not reached within the training range
    values: dict  # SI, every variable
    nearest_runs: list = field(default_factory=list)
    warnings: list = field(default_factory=list)
    interval: tuple | None = None  # 95 % of P over the model's bootstrap refits
    pumped_volume_m3: float | None = None  # the volume P is for
    bridge_means: str = ""  # what the model's labels call bridged (OutcomeCriteria.meaning of its label rule)
    display: Display = field(default_factory=Display)  # the units its values are shown in

    def as_dict(self) -> dict:
        return {"probability": self.probability, "bridge_means": self.bridge_means,
                "interval_95": list(self.interval) if self.interval is not None else None,
                "pumped_volume_m3": self.pumped_volume_m3, "verdict": self.verdict,
                "least_loading_p90_g_per_L": self.least_loading_p90,
                "values": {k: self.display.format(VARIABLES[k], v) for k, v in self.values.items()},
                "units": self.display.system,
                "nearest_runs": self.nearest_runs, "warnings": self.warnings}


def verdict(p: float) -> str:
    if p >= 0.9:
        return "bridges (P >= 0.9)"
    if p <= 0.1:
        return "does not bridge (P <= 0.1)"
    return "uncertain: near the bridging boundary (0.1 < P < 0.9)"


def least_loading(model, point: dict, low: float, high: float, volume: float | None, target: float = 0.9,
                  refinements: int = 4, n: int = 65) -> float | None:
    """The least loading in ``low``-``high`` (kg/m³) at which P >= ``target`` at ``point``, or None when even
    ``high`` stays below it. P rises with the loading by construction, so the first grid node at or above
    the target brackets it; each refinement spaces ``n`` loadings geometrically over the last bracket
    (precision (high/low)^(1/(n-1)^refinements), 3e-8 of the value for 4 of 65 over 0.1-100 kg/m³), one
    vectorized model call each."""
    a, b = low, high
    for _ in range(refinements):
        loadings = np.geomspace(a, b, n)
        p = np.asarray(model.probability({**{k: np.repeat(np.asarray(v, float), n) for k, v in point.items()},
                                          "loading": loadings}, volume))
        above = np.flatnonzero(p >= target)
        if not len(above):
            return None
        if above[0] == 0:
            return float(loadings[0])
        a, b = float(loadings[above[0] - 1]), float(loadings[above[0]])
    return b


def scope_warnings(model, full: dict, display: Display | None = None) -> list[str]:
    """A warning for each value outside the model's training range (2 % of a range's span on its axis scale
    counts as inside) and for each variable the training runs did not vary that differs from theirs."""
    warnings, show = [], display or Display()
    for name, (low, high) in model.ranges.items():
        v, var = full[name], VARIABLES[name]
        if not -0.02 <= float(var.to_unit(low, high, v)) <= 1.02:
            warnings.append(f"{name} = {show.format(var, v)} lies outside the training range "
                            f"{show.format(var, low)} - {show.format(var, high)}: the model extrapolates")
    for name, var in VARIABLES.items():
        if name not in model.ranges and not math.isclose(full[name], model.defaults[name], rel_tol=1e-9):
            warnings.append(f"{name} = {show.format(var, full[name])}: every training run had "
                            f"{show.format(var, model.defaults[name])} (the model was not trained over it)")
    return warnings


def nearest_runs(model, full: dict, runs, nearest: int, display: Display | None = None) -> list[dict]:
    """The ``nearest`` training runs to the point ``full`` (distance in the box's unit coordinates), with their
    outcome and values."""
    distance = np.zeros(len(runs["run"]))
    for name, (lo, hi) in model.ranges.items():
        var = VARIABLES[name]
        distance += (var.to_unit(lo, hi, runs[name]) - var.to_unit(lo, hi, full[name])) ** 2
    distance = np.sqrt(distance)
    return [{"run": str(runs["run"][i]), "outcome": str(runs["outcome"][i]), "distance": float(distance[i]),
             **{k: (display or Display()).format(VARIABLES[k], float(runs[k][i])) for k in model.ranges}}
            for i in np.argsort(distance)[:nearest]]


def check_design(model, values: dict, runs=None, nearest: int = 3, labels: dict | None = None,
                 volume: float | None = None, display: Display | None = None) -> DesignCheck:
    """Probability with its bootstrap 95 % interval, verdict, least loading for P >= 0.9, nearest runs and
    warnings at one design point, for ``volume`` m³ pumped (default: the training runs' volume).

    ``model``: a :class:`~fiberdesign.surrogate.model.Surrogate` or its :class:`~fiberdesign.surrogate.table.ProbabilityTable`;
    ``values``: SI by variable name, validated first (:func:`checked_point`; ``labels`` names them in its
    errors, e.g. ``{"loading": "--loading"}``); ``runs``: the training runs (DataFrame or mapping of
    columns: run, outcome, one SI column per variable).
    """
    from .features import throat_reynolds

    full = checked_point(model.base, values, labels)
    checked = model.checked_volume(volume)
    point = {k: [v] for k, v in full.items()}
    p = float(model.probability(point, checked)[0])
    interval = tuple(float(b[0]) for b in model.band(point, volume=checked)) if has_band(model) else None
    display = display or Display()
    warnings = scope_warnings(model, full, display)
    if checked is not None:
        warnings.append(f"P is for {checked:.4g} m³ pumped, {checked / model.pumped_volume:.3g} x the "
                        f"{model.pumped_volume * 1e3:.3g} L every training run pumped: it assumes the chance of a "
                        "plug per fiber pumped stays what those runs measured (a constant hazard), and a gated "
                        "model's cap on P with it")
    re = float(throat_reynolds(full["rate"], full["viscosity"], full["restriction_diameter"]))
    if re > ANSWER_THROAT_REYNOLDS:
        raise InputError("design point", f"a throat Reynolds number 4 m_dot / (pi D_t mu) <= "
                         f"{ANSWER_THROAT_REYNOLDS:.3g}, the laminar flow model's range the training runs kept to",
                         f"{re:.3g}", hint=f"rate {display.format(VARIABLES['rate'], full['rate'])}, viscosity "
                         f"{display.format(VARIABLES['viscosity'], full['viscosity'])}, restriction "
                         f"{display.format(VARIABLES['restriction_diameter'], full['restriction_diameter'])}: the flow "
                         "there is a turbulent jet; no answer is given")
    low, high = model.ranges.get("loading", (None, None))
    least = None if low is None else least_loading(model, point, low, high, checked)
    near = nearest_runs(model, full, runs, nearest, display) if runs is not None and len(runs["run"]) else []
    from .model import label_rule

    rule = label_rule(model.card)
    if rule != OutcomeCriteria():
        warnings.append(f"the model's labels follow another outcome rule than new runs do ({rule.meaning()}; new "
                        f"runs: {OutcomeCriteria().meaning()}): retrain it on runs labelled by today's rule")
    return DesignCheck(p, verdict(p), least, full, near, warnings, interval,
                       model.pumped_volume if checked is None else checked, rule.meaning(), display)
