"""The surrogate against a geometry study it never saw: least loading against the restriction diameter.

Reference: direct runs (``data/studies/geometry``, exported from ``studies/results/geometry``, made by
``make geometry``: restriction diameters 0.2, 0.3, 0.4 and 0.5 in, loadings 7.5, 15 and 30 g/L, 8 seeds a
cell, the shipped model's base scene: 60 cP, 1 kg/s, fibers 15 mm long and 3.7 MPa). ``benchmarks/holdout.py
--hold-out geometry`` trains the model, by the shipped selection, on every shipped run but those at the
study's design points (the geometry campaign included), and gives each cell the 95 % predictive interval of
its count of seeds bridged (the refits' binomial mixture).

Tolerances:

* issue 25, named before the study ran: at least 90 % of the study's cells inside their interval;
* the physics the model is built to (beta = D_floc / D_t, the paper's eq. 8): the held-out model's least
  loading does not fall as the diameter grows;
* a model blind to the geometry already puts 12 of 12 cells inside (``benchmarks/results/holdout_geometry_blind``),
  so the model trained over the geometry must also score the held-out runs better than that blind model
  (mean log loss, the same 96 runs) -- what shows it learned the geometry.

Measured 2026-12-25 (``benchmarks/results/holdout_geometry``), the shipped model of 1301 runs less the study's
96: 10 of 12 inside and log loss 0.704 against the blind model's 0.566, so the first and third checks fail:
issue 25's must-show is not met (its README says what would meet it). The least loading does rise with the
diameter. The fiber-length study, which no choice of the form had seen, passes its checks
(``test_geometry_length_holdout.py``).
"""

import json
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.validation

ROOT = Path(__file__).parents[2]
BLIND = ROOT / "benchmarks" / "results" / "holdout_geometry_blind"
SHARE_INSIDE = 0.9


@pytest.fixture(scope="module")
def held_out(tmp_path_factory):
    out = tmp_path_factory.mktemp("holdout") / "geometry"
    subprocess.run([sys.executable, str(ROOT / "benchmarks" / "holdout.py"), "--hold-out", "geometry",
                    "--out", str(out)], check=True, cwd=ROOT, capture_output=True)
    return out


def test_the_held_out_geometry_cells_lie_inside_the_models_predictive_intervals(held_out):
    cells = pd.read_csv(held_out / "cells.csv")
    cells = cells[cells.study == "geometry"]
    assert len(cells) == 12 and cells.runs.min() >= 6
    # the 0.2 in cells lie 0.08 % below the geometry batch's smallest hole (0.2002 in): outside the box by a hair
    assert cells[cells.restriction_diameter_in > 0.25].inside_training_box.all()
    inside = cells.inside_predictive.mean()
    assert inside >= SHARE_INSIDE, cells[["restriction_diameter_in", "loading_g_per_L", "bridged", "runs",
                                          "model_p", "predictive_k_low", "predictive_k_high"]].to_string()


def test_the_held_out_models_least_loading_does_not_fall_with_the_restriction_diameter(held_out):
    least = pd.read_csv(held_out / "least_loading.csv")
    least = least[least.study == "geometry"].sort_values("restriction_diameter_in")
    values = least.model_least_loading_g_per_L.fillna(float("inf")).to_numpy()
    assert len(values) == 4 and (values[1:] >= values[:-1]).all(), least.to_string()
    assert values[-1] > values[0], least.to_string()  # and it moves: the blind model's is flat


def test_the_geometry_model_scores_the_held_out_runs_better_than_a_model_blind_to_the_geometry(held_out):
    scores = pd.read_csv(held_out / "summary.csv").set_index("study").loc["geometry"]
    blind = pd.read_csv(BLIND / "summary.csv").set_index("study").loc["geometry"]
    assert scores.runs == blind.runs == 96
    assert scores.held_out_log_loss < blind.held_out_log_loss, (scores.held_out_log_loss, blind.held_out_log_loss)
    assert json.loads((held_out / "holdout.json").read_text())["cells"] == 12
