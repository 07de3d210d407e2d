"""The surrogate against a second geometry study it never saw: least loading against the fiber length.

Reference: direct runs (``data/studies/geometry_length``, exported from ``studies/results/geometry_length``,
made by ``make geometry``: fibers 6, 10 and 20 mm long at the base's 0.25 in restriction, loadings 7.5, 15 and
30 g/L, 6 seeds a cell (not the diameter study's 8: the session's cores held 54 runs, not 72), the shipped
model's base scene otherwise: 60 cP, 1 kg/s, 3.7 MPa; the fibers keep the base chain's sphere spacing, as
the geometry campaign's do). ``benchmarks/holdout.py --hold-out
geometry_length`` trains the model, by the shipped selection, on every shipped run but those at the study's
design points, and gives each cell the 95 % predictive interval of its count of seeds bridged.

The study was designed, and these tolerances written, on 2026-12-25 before any of its runs had finished and
after the first geometry study (the diameter ladder) had been looked at, so this one is the check no choice
of the model's form has seen:

* issue 25's: at least 90 % of the study's cells inside their interval (9 cells: all 9; with 6 seeds a
  cell's interval is wider than with 8, so this check is the weaker one);
* the physics the model is built to (beta = D_floc / D_t rises with the fiber length, the paper's eq. 8):
  the held-out model's least loading does not rise as the fibers lengthen, and falls from 6 to 20 mm;
* the model trained over the geometry scores the held-out runs better (mean log loss, the same runs) than a
  model blind to the geometry (``benchmarks/results/holdout_geometry_length_blind``: trained without the
  geometry batches and studies, one P for every length).

Measured 2026-12-25 (``benchmarks/results/holdout_geometry_length``): 9 of 9 inside; least loading 101, 32.5
and 8.6 g/L at 6, 10 and 20 mm; log loss 0.314 against the blind model's 1.33: all three checks pass.
"""

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.validation

ROOT = Path(__file__).parents[2]
STUDY = "geometry_length"
BLIND = ROOT / "benchmarks" / "results" / "holdout_geometry_length_blind"
SHARE_INSIDE = 0.9


@pytest.fixture(scope="module")
def held_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("holdout") / STUDY
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "holdout.py"), "--hold-out", STUDY,
                    "--out", str(out)], check=True, cwd=ROOT, capture_output=True)
    return out


def test_the_held_out_fiber_length_cells_lie_inside_the_models_predictive_intervals(held_out):
    cells = pd.read_csv(held_out / "cells.csv")
    cells = cells[cells.study == STUDY]
    assert len(cells) == 9 and cells.runs.min() >= 6
    inside = cells.inside_predictive.mean()
    assert inside >= SHARE_INSIDE, cells[["fiber_length_mm", "loading_g_per_L", "bridged", "runs", "model_p",
                                          "predictive_k_low", "predictive_k_high"]].to_string()


def test_the_held_out_models_least_loading_does_not_rise_with_the_fiber_length(held_out):
    least = pd.read_csv(held_out / "least_loading.csv")
    least = least[least.study == STUDY].sort_values("fiber_length_mm")
    values = least.model_least_loading_g_per_L.fillna(float("inf")).to_numpy()
    assert len(values) == 3 and (values[1:] <= values[:-1]).all(), least.to_string()
    assert values[-1] < values[0], least.to_string()


def test_the_geometry_model_scores_the_held_out_length_runs_better_than_a_model_blind_to_the_geometry(held_out):
    scores = pd.read_csv(held_out / "summary.csv").set_index("study").loc[STUDY]
    blind = pd.read_csv(BLIND / "summary.csv").set_index("study").loc[STUDY]
    assert scores.runs == blind.runs == 54
    assert scores.held_out_log_loss < blind.held_out_log_loss, (scores.held_out_log_loss, blind.held_out_log_loss)
    assert json.loads((held_out / "holdout.json").read_text())["cells"] == 9
