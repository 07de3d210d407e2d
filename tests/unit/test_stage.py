"""A stage over its entrances (issue 25): each entrance's rate and P, and P(at least k of n bridge)."""

import itertools
import json

import numpy as np
import pytest
from scipy import stats

from fiberdesign.errors import InputError
from fiberdesign.surrogate.stage import EvenStage, Stage, at_least, check_stage

GALLON = 3.785411784e-3  # m³, exact
BBL = 42 * GALLON


def test_at_least_k_is_the_binomial_tail_for_equal_entrances_and_an_enumeration_otherwise():
    assert at_least([0.3] * 8) == pytest.approx(stats.binom(8, 0.3).sf(np.arange(8)), abs=1e-12)
    p = np.array([0.9, 0.05, 0.5, 0.3, 0.7])
    exact = np.zeros(len(p))
    for outcome in itertools.product([0, 1], repeat=len(p)):  # every way the five can come out
        bridged = np.array(outcome)
        chance = np.prod(np.where(bridged == 1, p, 1 - p))
        exact[: bridged.sum()] += chance  # counts for k = 1..(bridged)
    assert at_least(p) == pytest.approx(exact, abs=1e-12)


@pytest.mark.parametrize("kwargs, where", [({"entrances": 0}, "--entrances"), ({"entrances": 2.5}, "--entrances"),
                                           ({"entrances": 3, "split": (1, 2)}, "--split"),
                                           ({"entrances": 2, "split": (1, -1)}, "--split"),
                                           ({"entrances": 2, "split": (0, 0)}, "--split")])
def test_a_bad_stage_is_one_line_naming_the_option(kwargs, where):
    with pytest.raises(InputError, match=f"^{where} must be"):
        Stage(rate=10.0, **kwargs)


def test_each_entrance_is_the_design_check_at_its_share_of_the_rate_and_volume():
    from fiberdesign.surrogate.envelope import check_design
    from fiberdesign.surrogate.model import resolve_model

    model = resolve_model(None)
    values = {"loading": 12.0, "viscosity": 0.06}
    stage = Stage(rate=6.0, entrances=8, volume=0.02)
    result = check_stage(model, values, stage)
    single = check_design(model, {**values, "rate": 0.75}, volume=0.0025)
    assert np.allclose(result.rates, 0.75) and np.allclose(result.probabilities, single.probability, atol=1e-12)
    assert result.at_least == pytest.approx(stats.binom(8, single.probability).sf(np.arange(8)), abs=1e-12)
    assert np.all(result.at_least_intervals[:, 0] <= result.at_least + 1e-12)
    assert np.all(result.at_least <= result.at_least_intervals[:, 1] + 1e-12)
    assert np.all(np.diff(result.at_least) <= 1e-12)  # at least k+1 is never likelier than at least k
    uneven = check_stage(model, values, Stage(rate=6.0, entrances=4, split=(2, 1, 1, 0.5)))
    assert uneven.rates == pytest.approx(6.0 * np.array([2, 1, 1, 0.5]) / 4.5)
    assert uneven.probabilities[1] == uneven.probabilities[2]
    assert uneven.probabilities[0] < uneven.probabilities[1] < uneven.probabilities[3]  # more rate: less bridging
    with pytest.raises(InputError, match="^--rate must be left out for a stage"):
        check_stage(model, {**values, "rate": 1.0}, stage)


def test_check_for_a_stage_prints_the_rate_per_perforation_p_per_entrance_and_at_least_k(capsys):
    from fiberdesign.cli import main

    assert main(["check", "--loading", "12g/L", "--viscosity", "60cP", "--stage-rate", "40bbl/min",
                 "--entrances", "24", "--at-least", "1", "2"]) == 0
    out = capsys.readouterr().out
    per_perforation = 40 * BBL / 60 * 923.0 / 24  # kg/s: the shipped model's fluid
    assert f"24 entrances at {per_perforation:.6g} kg/s each" in out
    assert "P(bridge) = " in out and "95 % interval" in out
    assert "k =    1: " in out and "k =    2: " in out
    assert main(["check", "--loading", "12g/L", "--viscosity", "60cP", "--stage-rate", "12bpm",
                 "--entrances", "24", "--pumped-volume", "10m**3", "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert len(answer["at_least"]) == 24 and answer["rates_kg_per_s"][0] == pytest.approx(12 * BBL / 60 * 923 / 24)
    p = answer["probabilities"][0]
    assert answer["at_least"][0]["probability"] == pytest.approx(1 - (1 - p) ** 24, abs=1e-9)
    assert main(["check", "--loading", "12g/L", "--stage-rate", "12bpm"]) == 2  # no --entrances
    assert "--entrances must be" in capsys.readouterr().err
    assert main(["check", "--loading", "12g/L", "--rate", "1kg/s", "--entrances", "4"]) == 2
    assert "--entrances must be given with --stage-rate" in capsys.readouterr().err


def test_an_envelope_for_a_stage_is_the_stage_check_at_each_grid_point(tmp_path, capsys):
    """Reference: check_stage at the same stage rate and volume (P(at least k) and its refits' interval, to
    1e-12); without --at-least the envelope is the single check at rate / n and volume / n."""
    from fiberdesign.cli import main
    from fiberdesign.surrogate.envelope import check_design, envelope
    from fiberdesign.surrogate.model import resolve_model

    model = resolve_model(None)
    fixed = {"viscosity": 0.06}
    env = envelope(model, "loading", "rate", fixed, n=4, volume=0.2, stage=EvenStage(24, 18))
    per = envelope(model, "loading", "rate", fixed, n=4, volume=0.2, stage=EvenStage(24))
    low, high = model.ranges["rate"]
    assert env.y_values == pytest.approx(np.geomspace(24 * low, 24 * high, 4), rel=1e-12)
    for j, i in [(0, 0), (1, 2), (2, 3), (3, 1)]:
        point = {**fixed, "loading": float(env.x_values[i])}
        stage = check_stage(model, point, Stage(rate=float(env.y_values[j]), entrances=24, volume=0.2))
        assert env.probability[j, i] == pytest.approx(stage.at_least[17], abs=1e-12)
        assert (env.low[j, i], env.high[j, i]) == pytest.approx(tuple(stage.at_least_intervals[17]), abs=1e-12)
        single = check_design(model, {**point, "rate": float(env.y_values[j]) / 24}, volume=0.2 / 24)
        assert per.probability[j, i] == pytest.approx(single.probability, abs=1e-12)
    assert env.quantity == "P(at least 18 of 24 bridge)" and env.boundary_columns[2] == "stage_rate_kg_per_s"
    assert main(["envelope", "--fix", "viscosity=60cP", "--at-least", "3", "--out", str(tmp_path / "a")]) == 2
    assert capsys.readouterr().err.startswith("fiberdesign: error: --at-least must be given with --entrances")
    assert main(["envelope", "--fix", "viscosity=60cP", "--entrances", "4", "--at-least", "5",
                 "--out", str(tmp_path / "b")]) == 2
    assert "--at-least must be a whole number in [1, 4]" in capsys.readouterr().err


def test_a_bare_stage_rate_is_checked_as_the_stage_s_not_an_entrance_s(tmp_path, capsys):
    """The bare-number rule (fiberdesign.units: a bare number is SI; refused when more than ten times outside
    the training range) checks an entrance's values against the model's ranges: a stage's rate, 24 times an
    entrance's, is left out of it (surrogate.stage.slip_checked), the same way in the API and the CLI."""
    import fiberdesign
    from fiberdesign.cli import main
    from fiberdesign.surrogate.model import resolve_model
    from fiberdesign.surrogate.stage import slip_checked

    high = resolve_model(None).ranges["rate"][1]
    stage_rate = 20 * high  # kg/s, bare: an entrance's would be a unit slip; 24 entrances take 0.83 x high
    assert slip_checked({"rate": stage_rate, "loading": 12}, EvenStage(24)) == {"loading": 12}
    assert slip_checked({"rate": stage_rate}, None) == {"rate": stage_rate}
    with pytest.raises(InputError, match="rate"):
        fiberdesign.envelope("loading", "viscosity", n=2, rate=stage_rate)
    env = fiberdesign.envelope("loading", "viscosity", n=2, rate=stage_rate, entrances=24)
    assert env.probability.shape == (2, 2)
    fix = ["--fix", f"rate={stage_rate}", "--n", "2", "--x", "loading", "--y", "viscosity"]
    assert main(["envelope", *fix, "--out", str(tmp_path / "one")]) == 2
    assert "rate" in capsys.readouterr().err
    assert main(["envelope", *fix, "--entrances", "24", "--out", str(tmp_path / "stage")]) == 0
