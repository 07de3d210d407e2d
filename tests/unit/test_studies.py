"""The study scripts' bookkeeping on synthetic runs: Table 3 trend signs, Fig. 14 least loading."""

import importlib.util
import math
from pathlib import Path

import pandas as pd
import pytest

STUDIES = Path(__file__).resolve().parents[2] / "studies"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, STUDIES / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


table3 = _load("table3")
fig14 = _load("fig14")


def _runs(levels):
    """levels: {(factor, level): [(outcome, fibers_before_bridging), ...]}"""
    return pd.DataFrame([{"factor": f, "level": lv, "outcome": o, "fibers_before_bridging": n}
                         for (f, lv), runs in levels.items() for o, n in runs])


def test_trend_signs_from_fractions_with_the_hazard_breaking_ties():
    none, perm = ("none", 400), ("permanent", 100)
    runs = _runs({("base", "base"): [none, perm], ("fiber loading", "low"): [none, none],
                  ("fiber loading", "high"): [perm, perm],  # rises: the paper's sign
                  ("flow rate", "low"): [none, none], ("flow rate", "high"): [perm, perm],  # rises: wrong sign
                  ("viscosity", "low"): [perm, none], ("viscosity", "high"): [("permanent", 300), none],
                  ("fiber stiffness", "low"): [("failed", None)], ("fiber stiffness", "high"): [perm],
                  ("cohesion", "high"): [perm, perm]})
    table = table3.trend_table(runs).set_index("factor")
    assert table.loc["fiber loading", "agrees"] and table.loc["fiber loading", "low"] == 0.0
    assert not table.loc["flow rate", "agrees"]
    # viscosity: 1/2 at both levels; plugs per 1000 fibers 1000/500 = 2 low, 1000/700 high: falls, agrees
    assert table.loc["viscosity", "plugs_per_1000_fibers_low"] == 2.0 and table.loc["viscosity", "agrees"]
    assert math.isnan(table.loc["fiber stiffness", "low"]) and not table.loc["fiber stiffness", "agrees"]
    assert table.loc["cohesion", "low"] == 0.5 and table.loc["cohesion", "agrees"]  # off is the base level


def test_least_loading_is_where_every_higher_loading_bridges():
    cells = pd.DataFrame({"rate": [1.0] * 5 + [2.0] * 3, "loading": [5, 10, 15, 20, 30, 10, 20, 30],
                          "bridges": [True, False, True, True, True, False, False, False]})
    assert fig14.least_loading(cells, 1.0) == 15  # the lone plug at 5 g/L does not count
    assert math.isnan(fig14.least_loading(cells, 2.0))


def test_half_chance_loading_inverts_the_constant_hazard_model():
    hazard, loading = fig14.half_chance_loading(plugs=2, exposure=400.0, fibers_per_loading=26.6)
    assert hazard == 2 / 400
    assert 1 - math.exp(-hazard * 26.6 * loading) == pytest.approx(0.5)
    assert math.isnan(fig14.half_chance_loading(0, 500.0, 26.6)[1])


def test_hazard_interval_is_the_exact_poisson_interval():
    low, high = fig14.hazard_interval(8, 4000.0)
    assert low * 4000 == pytest.approx(3.454, abs=1e-3) and high * 4000 == pytest.approx(15.763, abs=1e-3)
    assert fig14.hazard_interval(0, 100.0)[0] == 0.0
