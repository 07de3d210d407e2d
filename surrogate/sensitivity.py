"""Sobol sensitivity of P(bridge) over the training box: the paper's "sensitivity analysis" on the surrogate.

Each design variable the runs varied is drawn over its training range on the
axis the campaign sampled it on (log-uniform where :attr:`Variable.log_axis`,
uniform for cohesion), independently. SALib's Saltelli scheme
(:func:`SALib.sample.sobol.sample`, ``n`` base points, first and total order)
gives the points, the model's fast table (or the model) their P, and
:func:`SALib.analyze.sobol.analyze` the indices with 95 % bootstrap
confidence intervals:

* first order S1_j = Var(E[P | x_j]) / Var(P): the share of the spread of P
  that x_j explains alone;
* total order ST_j = E[Var(P | x_~j)] / Var(P): its share with every
  interaction it takes part in.

Beside them, the direction of each variable's effect: the mean change of P
over the sample points when x_j moves up by 5 % of its axis (a mean
elementary effect), with its sign against the paper's Table 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fiberdesign.errors import InputError

from .variables import VARIABLES

STEP = 0.05  # of an axis, for the direction of an effect


@dataclass
class Sensitivity:
    table: "pandas.DataFrame"  # noqa: F821  one row per variable
    n: int  # SALib base points
    evaluations: int
    variance: float  # Var(P) over the box

    def as_dict(self) -> dict:
        return {"n": self.n, "evaluations": self.evaluations, "variance_of_p": self.variance,
                "indices": self.table.to_dict("records")}


def sobol_sensitivity(model, n: int = 4096, seed: int = 0) -> Sensitivity:
    """Sobol first- and total-order indices of P over ``model``'s training box (module docstring)."""
    import pandas as pd
    from SALib.analyze import sobol as analyze
    from SALib.sample import sobol as sample

    if isinstance(n, bool) or not isinstance(n, int) or not 64 <= n <= 2**16 or n & (n - 1):
        raise InputError("--n", "a power of 2 in [64, 65536] (Sobol base points)", n)
    names = list(model.ranges)
    if len(names) < 2:
        raise InputError("model", "a model trained over at least two variables", ", ".join(names) or "none")
    problem = {"num_vars": len(names), "names": names, "bounds": [[0.0, 1.0]] * len(names)}
    unit = sample.sample(problem, n, calc_second_order=False, seed=seed)

    def probability(u):
        values = {name: VARIABLES[name].from_unit(*model.ranges[name], u[:, j]) for j, name in enumerate(names)}
        return model.probability(values)

    p = probability(unit)
    indices = analyze.analyze(problem, p, calc_second_order=False, conf_level=0.95, seed=seed)
    base = unit[::len(names) + 2]  # SALib's A matrix: independent points of the box
    rows = []
    for j, name in enumerate(names):
        up = base.copy()
        up[:, j] = np.minimum(up[:, j] + STEP, 1.0)
        moved = up[:, j] > base[:, j]
        effect = float(np.mean(probability(up[moved]) - probability(base[moved])))
        var = VARIABLES[name]
        rows.append({"variable": name, "S1": indices["S1"][j], "S1_conf": indices["S1_conf"][j],
                     "ST": indices["ST"][j], "ST_conf": indices["ST_conf"][j],
                     "mean_effect_per_5_percent": effect, "table3_sign": var.sign,
                     "sign_agrees": bool(var.sign == 0 or np.sign(effect) == var.sign)})
    return Sensitivity(pd.DataFrame(rows), n, len(p), float(np.var(p)))


def plot_sensitivity(result: Sensitivity, path=None, title: str = "", *, ax=None):
    """Bar chart of S1 and ST with their 95 % intervals; draws on ``ax`` (default: a new figure) and returns
    the Figure (saved to ``path`` if given)."""
    from fiberdesign.figures import figure_and_axes, finish

    table = result.table
    x = np.arange(len(table))
    own = ax is None
    fig, ax = figure_and_axes(ax, figsize=(7, 4))
    ax.bar(x - 0.2, table.S1, 0.4, yerr=table.S1_conf, capsize=3, label="first order S1")
    ax.bar(x + 0.2, table.ST, 0.4, yerr=table.ST_conf, capsize=3, label="total order ST")
    labels = [f"{VARIABLES[v].label}\n({'+' if e > 0 else '-'}; Table 3 {'+' if s > 0 else '-' if s < 0 else '0'})"
              for v, e, s in zip(table.variable, table.mean_effect_per_5_percent, table.table3_sign)]
    ax.set_xticks(x, labels, fontsize=8)
    ax.set_ylabel("share of Var(P)")
    ax.set_title(title or f"Sobol indices of P(bridge) over the training box ({result.evaluations} evaluations)",
                 fontsize=9)
    ax.legend(fontsize=8)
    return finish(fig, path, own=own)
