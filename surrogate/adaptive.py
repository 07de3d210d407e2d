"""Adaptive sampling: new runs where the model is least certain, then retraining.

:func:`propose` draws a large Sobol pool over the plan's ranges (its
constraints applied), scores each point by the width of the model's 95 %
interval (its bootstrap refits; without refits, by |P - 0.5|) and picks the N
most uncertain greedily, skipping points closer than
``min_spacing`` (in the unit cube of the plan) to one already picked, so the
new runs spread along the boundary instead of piling up at one spot.
:func:`sample_adaptive` runs them into the campaign folder (seeds after every
seed the plan uses) and retrains on every run there.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from fiberdesign.errors import InputError


def propose(plan, model, count: int, pool: int = 4096, min_spacing: float = 0.08, seed: int = 0):
    """The ``count`` most uncertain admissible points of a Sobol pool (widest interval first); a DataFrame of SI
    values, p and the interval's width."""
    import pandas as pd
    from scipy.stats import qmc

    if count < 1:
        raise InputError("--adaptive", "a whole number >= 1", count)
    unit = qmc.Sobol(len(plan.ranges), seed=plan.sampler_seed + 7919 + seed).random(pool)
    table = pd.DataFrame({r.name: r.from_unit(unit[:, j]) for j, r in enumerate(plan.ranges)})
    keep = plan.admissible(table)
    table, unit = table[keep].reset_index(drop=True), unit[keep]
    p = model.probability(table)
    if getattr(model, "members", None):  # the model's own uncertainty: the widest 95 % interval first
        low, high = model.band(table)
        order = np.argsort(-(high - low), kind="stable")
        width = high - low
    else:  # no refits: nearest p = 0.5 first
        order, width = np.argsort(np.abs(p - 0.5), kind="stable"), np.full(len(p), np.nan)
    chosen: list[int] = []
    for i in order:
        if all(np.linalg.norm(unit[i] - unit[j]) >= min_spacing for j in chosen):
            chosen.append(int(i))
        if len(chosen) == count:
            break
    return table.iloc[chosen].assign(probability=p[chosen], interval_width=width[chosen]).reset_index(drop=True)


def complete_batches(out) -> int:
    """Batches of ``out/campaign.json`` whose runs all finished or failed. An adaptive batch killed midway
    is not counted, so a rerun with the same model proposes the same points and resumes it."""
    import json

    from fiberdesign.outputs import FAILED

    record = Path(out) / "campaign.json"
    if not record.exists():
        return 0
    runs = Path(out) / "runs"
    return sum(all((runs / key / "result.json").exists() or (runs / key / FAILED).exists() for key in batch["runs"])
               for batch in json.loads(record.read_text())["batches"])


def sample_adaptive(plan, out, count: int, model_path, *, workers: int = 2, scheduler=None, command: str = "",
                    model_out=None, replicates: int = 1, bootstrap_draws: int | None = None) -> dict:
    """Propose ``count`` points with the model, run each with ``replicates`` seeds into ``out``, retrain on all
    runs there (replicates measure how far seeds disagree near the boundary) with ``bootstrap_draws`` refits
    (default: as many as the model had, or :data:`fiberdesign.surrogate.training.BOOTSTRAP_DRAWS`)."""
    from .campaign import record_batch, run_scenes
    from .dataset import build_dataset
    from .model import load_model
    from .training import BOOTSTRAP_DRAWS, save_trained, train

    if model_path is None:
        raise InputError("--model", "a model file to propose from (with --adaptive)", None)
    if replicates < 1:
        raise InputError("--replicates", "a whole number >= 1", replicates)
    model = load_model(model_path)
    out = Path(out)
    used = plan.first_seed + plan.points * plan.seeds_per_point
    batches = complete_batches(out)
    points = propose(plan, model, count, seed=batches)
    first = used + 100000 * batches  # seeds never used by the plan or an earlier batch (resumed: the same)
    scenes = [plan.scene_at({k: row[k] for k in plan.names}, first + i * replicates + r)
              for i, row in enumerate(points.to_dict("records")) for r in range(replicates)]
    from fiberdesign.batch import scene_key

    record_batch(out, dataclasses.replace(plan, source={**plan.source, "adaptive": {"count": count,
                                                                           "model": str(model_path)}}),
            command, [scene_key(s) for s in scenes])
    run_scenes(scenes, out, workers=workers, scheduler=scheduler, label="adaptive runs")
    table = build_dataset([out])
    draws = bootstrap_draws if bootstrap_draws is not None else (len(model.members) or BOOTSTRAP_DRAWS)
    retrained, comparison, curve = train(table, model.base, command=command, bootstrap_draws=draws)
    path, _ = save_trained(retrained, table, comparison, curve, Path(model_out or model_path).with_suffix(""))
    return {"runs": len(table), "outcomes": table.outcome.value_counts().to_dict(), "failures":
            table.reason[table.outcome == "failed"].tolist(), "proposed": points.to_dict("records"),
            "model": str(path), "cv": retrained.card["cv"]}
