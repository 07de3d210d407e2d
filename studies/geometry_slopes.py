"""The geometry batches' own evidence: a free fit of their single seeds, its slopes, and what it says of a study.

Usage::

    python studies/geometry_slopes.py --batches data/campaign_geometry data/campaign_geometry_second \\
        --study data/studies/geometry --out studies/results/geometry_slopes [--draws 500]

The shipped model's geometry comes from the geometry batches (single seeds over six variables); the
held-out geometry study (``benchmarks/holdout.py``) asks whether it carries to ladders with 8 seeds. This
script asks the batches alone, with no monotone constraint and no form of the model's: a complementary
log-log fit of P = 1 - exp(-exp(b + sum_j w_j ln x_j)) over the six design variables' logs (the catch
hazard's link; maximum likelihood), its slopes with bootstrap 95 % intervals (``--draws`` resamples of the
batch runs), the study's own slopes in ln D_t (or ln L) and ln loading fitted the same way on its runs, and
the batch fit's prediction of each study cell: P, the bootstrap 95 % predictive interval of its count
(the refits' binomial mixture, as the holdout's), and the held-out log loss; and whether the diameter's slope
changes across the box: each product of ln D_t with another variable's log, added alone, with its
likelihood-ratio test and the slope it gives at the study's point. Writes ``slopes.csv``, ``cells.csv``,
``interactions.csv`` and ``summary.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bridging_statistics import held_out_scores, predictive_interval  # noqa: E402

VARIABLES = ("loading", "stiffness", "rate", "viscosity", "fiber_length", "restriction_diameter")


def cloglog_fit(X, y, start=None) -> np.ndarray:
    """(b, w..) maximising the Bernoulli likelihood of P = 1 - exp(-exp(b + X w)) (BFGS on the exact
    gradient). By hand: no GLM with this link is among the project's dependencies (scikit-learn has none)."""
    from scipy.optimize import minimize

    A = np.column_stack([np.ones(len(X)), X])
    y = np.asarray(y, float)

    def loss(theta):
        eta = np.clip(A @ theta, -30, 4)
        rate = np.exp(eta)
        p = np.clip(-np.expm1(-rate), 1e-12, 1 - 1e-12)
        d_eta = (y / p * np.exp(-rate) * rate) - (1 - y) * rate  # d log-likelihood / d eta
        return -np.sum(y * np.log(p) + (1 - y) * np.log1p(-p)), -A.T @ d_eta

    theta = np.zeros(A.shape[1]) if start is None else start
    return minimize(loss, theta, jac=True, method="BFGS").x


def cloglog_p(theta, X) -> np.ndarray:
    return -np.expm1(-np.exp(np.clip(theta[0] + np.asarray(X) @ theta[1:], -30, 4)))


def design(table, names) -> np.ndarray:
    return np.column_stack([np.log(table[name].to_numpy(float)) for name in names])


def bootstrap_fit(table, names, draws: int, seed: int):
    """(the fit on every run of ``table`` over the logs of ``names``, its ``draws`` refits on the runs drawn
    with replacement)."""
    X, y = design(table, names), table.bridged.to_numpy(int)
    theta = cloglog_fit(X, y)
    rng = np.random.default_rng(seed)
    refits = np.array([cloglog_fit(X[i], y[i], start=theta) for i in
                       (rng.integers(0, len(y), len(y)) for _ in range(draws))])
    return theta, refits


def slope_row(prefix: str, value: float, refits) -> dict:
    """A slope (per unit ln of the variable) with its refits' 95 % interval, the columns named by ``prefix``."""
    return {f"{prefix}_slope": value, f"{prefix}_95_low": float(np.percentile(refits, 2.5)),
            f"{prefix}_95_high": float(np.percentile(refits, 97.5))}


def log_likelihood(theta, X, y) -> float:
    p = np.clip(cloglog_p(theta, X), 1e-12, 1 - 1e-12)
    return float(np.sum(y * np.log(p) + (1 - y) * np.log1p(-p)))


def diameter_interactions(batch, at: dict):
    """Each product of ln D_t with another variable's log added to the free fit, one at a time (logs centred on
    the batch runs' means): its weight, the likelihood-ratio statistic against the fit without it and its
    chi²(1) p-value, and the diameter's slope per ln at the point ``at`` (SI values) with it."""
    import pandas as pd
    from scipy.stats import chi2

    logs = pd.DataFrame({v: np.log(batch[v].to_numpy(float)) for v in VARIABLES})
    centre = logs.mean()
    X, y = (logs - centre).to_numpy(), batch.bridged.to_numpy(int)
    without = log_likelihood(cloglog_fit(X, y), X, y)
    d = VARIABLES.index("restriction_diameter")
    rows = []
    for j, other in enumerate(VARIABLES):
        if j == d:
            continue
        A = np.column_stack([X, X[:, d] * X[:, j]])
        theta = cloglog_fit(A, y)
        statistic = 2 * (log_likelihood(theta, A, y) - without)
        slope = theta[1 + d] + theta[-1] * (np.log(at[other]) - centre[other])
        rows.append({"interaction": f"ln D_t x ln {other}", "weight": theta[-1], "likelihood_ratio": statistic,
                     "p_value": float(chi2.sf(statistic, 1)), "diameter_slope_at_study": slope})
    return pd.DataFrame(rows)


def study_cells(study, theta, refits):
    """Each study cell: k of n, the batch fit's P and the predictive interval of k under its refits."""
    import pandas as pd

    cells = study.groupby("design_point").agg(k=("bridged", "sum"), n=("bridged", "size"),
                                              **{v: (v, "first") for v in VARIABLES}).reset_index()
    X = design(cells, VARIABLES)
    cells["batch_p"] = cloglog_p(theta, X)
    members = np.array([cloglog_p(r, X) for r in refits])
    bounds = [predictive_interval(int(n), members[:, i]) for i, n in enumerate(cells.n)]
    cells["predictive_k_low"], cells["predictive_k_high"] = zip(*bounds)
    cells["inside_predictive"] = (cells.predictive_k_low <= cells.k) & (cells.k <= cells.predictive_k_high)
    return pd.DataFrame(cells)


def main() -> None:
    import pandas as pd

    from fiberdesign import __version__
    from fiberdesign.provenance import script_command
    from fiberdesign.surrogate.dataset import gather
    from fiberdesign.surrogate.variables import VARIABLES as DESIGN

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--batches", nargs="+", required=True, help="campaign folders that vary the geometry")
    parser.add_argument("--study", required=True, help="an exported geometry study (data/studies/NAME)")
    parser.add_argument("--out", default="out/geometry_slopes")
    parser.add_argument("--draws", type=int, default=500, help="bootstrap resamples of the batch runs")
    args = parser.parse_args()
    gathered = gather([*args.batches, args.study])
    table = gathered.table[gathered.table.outcome != "failed"]
    study_name = Path(args.study).name
    in_study = table.studies.str.split(";").apply(lambda s: study_name in s)
    batch, study = table[~in_study], table[in_study]
    theta, refits = bootstrap_fit(batch, VARIABLES, args.draws, seed=0)
    moved = [v for v in ("restriction_diameter", "fiber_length") if study[v].nunique() > 1]
    own_names = ["loading", *moved]
    own, own_refits = bootstrap_fit(study, own_names, args.draws, seed=1)
    slopes = pd.DataFrame([{"variable": v, **slope_row("batch", theta[1 + j], refits[:, 1 + j]),
                            **(slope_row("study", own[1 + own_names.index(v)], own_refits[:, 1 + own_names.index(v)])
                               if v in own_names else {})} for j, v in enumerate(VARIABLES)])
    cells = study_cells(study, theta, refits)
    summary = {"command": script_command(), "fiberdesign_version": __version__, "batches": args.batches,
               "study": args.study, "batch_runs": len(batch), "batch_bridged": int(batch.bridged.sum()),
               "study_runs": len(study), "draws": args.draws, "cells": len(cells),
               "inside_predictive": int(cells.inside_predictive.sum()),
               "held_out_log_loss": held_out_scores(cells.k, cells.n, cells.batch_p)["held_out_log_loss"]}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    slopes.to_csv(out / "slopes.csv", index=False)
    at = {v: float(np.exp(np.log(study[v].to_numpy(float)).mean())) for v in VARIABLES}  # its (geometric) centre
    interactions = diameter_interactions(batch, at)
    interactions.to_csv(out / "interactions.csv", index=False)
    shown = cells.assign(**{DESIGN[v].field_column: DESIGN[v].in_unit(cells[v].to_numpy(float)) for v in VARIABLES})
    shown.drop(columns=list(VARIABLES)).to_csv(out / "cells.csv", index=False)
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(slopes.to_string(index=False, float_format=lambda v: f"{v:.2f}"))
    print(shown[["k", "n", *[DESIGN[v].field_column for v in ("loading", *moved)], "batch_p", "predictive_k_low",
                 "predictive_k_high", "inside_predictive"]].to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(interactions.to_string(index=False, float_format=lambda v: f"{v:.3g}"))
    print(f"{summary['inside_predictive']}/{len(cells)} study cells inside the batch fit's 95 % predictive "
          f"interval; held-out log loss {summary['held_out_log_loss']:.3f} ({len(batch)} batch runs)")


if __name__ == "__main__":
    main()
