"""A design check answers only for what the model was trained on (issue 21, item 5, and item 1's naming).

* ``check SCENE`` compares every physics field other than the design variables with the model's base
  scene: a difference is an error naming each field (``--other-scene``: a warning per field instead).
* A point beyond the laminar flow model the training runs kept to (throat Reynolds number
  4 m_dot / (pi D_t mu) > 1.5e4, the shipped plan's ``max_throat_reynolds``) is refused with exit 2.
* ``train A B`` gathers the runs of the first folder's physics: other physics is left out with each field
  named, other numerics are refused with each field named unless ``--accept-numerics``; a run shared by
  two studies counts once; a run whose Young's modulus carries the base's calibration is the same physics.
"""

import json
from pathlib import Path

import pytest

from fiberdesign import Scene
from fiberdesign.cli import main
from fiberdesign.errors import InputError
from fiberdesign.surrogate.dataset import gather, physics_differences


def test_check_on_the_default_scene_refuses_naming_the_fields_that_differ(tmp_path, capsys):
    path = Scene().to_toml(tmp_path / "default.toml")
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"fiberdesign: error: scene file {path} must be a scene whose physics is the model's "
                          "base scene apart from the design variables") and "\n" not in err
    assert "fiber.stiffness_calibration 1.0 vs 59.5" in err
    assert "operation.injection_mode 'dispersed' vs 'flocculation-zone'" in err
    assert main(["check", str(path), "--other-scene", "--json"]) == 0
    warnings = json.loads(capsys.readouterr().out)["warnings"]
    assert sum("differs from the model's base scene" in w for w in warnings) == 2


def test_a_scene_with_the_models_physics_is_answered(tmp_path, capsys):
    from fiberdesign.surrogate.model import resolve_fast

    base = resolve_fast(None).base
    scene = base.replace(operation__fiber_loading="12 g/L", operation__mass_flow_rate="0.8 kg/s",
                         operation__injection_time=base.operation.injection_time / 0.8)  # the same pumped mass
    assert physics_differences(scene, base) == []
    path = scene.to_toml(tmp_path / "mine.toml")
    assert main(["check", str(path), "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["values"]["loading"] == "12 g/L" and 0 <= answer["probability"] <= 1
    pumped_twice = scene.replace(operation__injection_time=2 * scene.operation.injection_time)
    assert [d.split()[0] for d in physics_differences(pumped_twice, base)] == ["operation.injection_time"]


def test_a_blend_is_not_answered_by_a_model_of_fibers_alone(tmp_path, capsys):
    """A blend's particle species are physics the shipped model never saw: check names them and refuses."""
    from fiberdesign.scene import Particles
    from fiberdesign.surrogate.model import resolve_fast

    base = resolve_fast(None).base
    blend = base.replace(particles=(Particles(diameter="2 mm", share=0.5),))
    assert [d.split()[0] for d in physics_differences(blend, base)] == ["particles"]
    assert main(["check", str(blend.to_toml(tmp_path / "blend.toml"))]) == 2
    err = capsys.readouterr().err
    assert "--particle-share must be 0 here: the base scene has no particle species" in err and "50 percent" in err


def test_a_point_beyond_the_laminar_flow_model_gets_no_probability(capsys):
    assert main(["check", "--rate", "3 kg/s", "--viscosity", "0.5 cP", "--json"]) == 2
    err = capsys.readouterr().err
    assert "design point must be a throat Reynolds number" in err and "got '1.2e+06'" in err
    assert main(["check", "--rate", "0.8 kg/s", "--viscosity", "60 cP"]) == 0  # Re_t 2.2e3: answered


def run_folder(folder, scene, outcome="none", criteria=None):
    """A finished run's folder, labelled by ``criteria`` (default: the rule new runs use)."""
    from fiberdesign.outcome import OutcomeCriteria

    folder.mkdir(parents=True)
    scene.to_toml(folder / "scene.toml")
    record = {"result_version": 1, "outcome": outcome, "time_to_bridge_s": None, "fibers_in_plug": 0,
              "metadata": {"fibers_injected": 10, "criteria": criteria or OutcomeCriteria().as_dict()}}
    (folder / "result.json").write_text(json.dumps(record))


def test_train_refuses_other_numerics_naming_them_unless_accepted(tmp_path, capsys):
    base = Scene().replace(numerics__preset="balanced")
    for i in range(3):
        run_folder(tmp_path / "a" / f"a{i}", base.replace(seed=i + 1, operation__fiber_loading=5.0 + i))
    run_folder(tmp_path / "b" / "b0", base.replace(numerics=base.numerics.with_preset("fast"), seed=9))
    code = main(["train", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "model")])
    err = capsys.readouterr().err
    assert code == 2 and "got '1 runs of b (e.g. b0)'" in err and "numerics.timestep_safety 0.6 vs 0.3" in err
    assert "--accept-numerics" in err and "\n" not in err.strip()
    assert not list(tmp_path.glob("model*"))
    gathered = gather([tmp_path / "a", tmp_path / "b"], accept_numerics=True)
    assert len(gathered.table) == 4 and gathered.accepted_numerics[0].startswith("1 runs of b (e.g. b0)")


def test_gather_leaves_out_other_physics_naming_each_field_and_counts_a_shared_run_once(tmp_path):
    base = Scene().replace(numerics__preset="balanced", fiber__stiffness_calibration=59.5)
    for i in range(3):
        run_folder(tmp_path / "campaign" / "runs" / f"c{i}", base.replace(seed=i + 1, operation__fiber_loading=5.0 + i))
    dispersed = base.replace(operation__injection_mode="flocs", fluid__density=1000.0, seed=4)
    run_folder(tmp_path / "study" / "runs" / "d0", dispersed)
    run_folder(tmp_path / "study" / "runs" / "c0", base.replace(seed=1, operation__fiber_loading=5.0))  # shared
    gathered = gather([tmp_path / "campaign", tmp_path / "study"])
    assert sorted(gathered.table.run) == ["c0", "c1", "c2"]
    assert gathered.table.set_index("run").studies["c0"] == "campaign;study"
    assert gathered.left_out == ["1 runs of study (e.g. d0) left out: fluid.density 1000.0 vs 923.0; "
                                 "operation.injection_mode 'flocs' vs 'dispersed'"]


def test_a_run_with_the_bond_modulus_as_its_youngs_modulus_is_the_calibrated_bases_physics(tmp_path):
    """The simulation reads only E x stiffness_calibration (Fiber.bond_modulus): a study run at E = 220 MPa
    without calibration is the calibrated base's physics at E = 220/59.5 MPa (the Fig. 14 study)."""
    base = Scene().replace(numerics__preset="balanced", fiber__stiffness_calibration=59.5)
    run_folder(tmp_path / "campaign" / "c0", base.replace(seed=1))
    study = base.replace(fiber__youngs_modulus=220e6, fiber__stiffness_calibration=1.0, seed=2)
    run_folder(tmp_path / "study" / "s0", study)
    table = gather([tmp_path / "campaign", tmp_path / "study"]).table.set_index("run")
    assert table.stiffness["s0"] == pytest.approx(220e6 / 59.5, rel=1e-12)
    assert table.elastoviscous["s0"] == pytest.approx(
        gather([tmp_path / "study"]).table.elastoviscous.iloc[0], rel=1e-12)  # the same physics group


def test_the_envelope_leaves_points_beyond_the_laminar_flow_model_without_a_probability():
    import numpy as np

    from fiberdesign.groups import ANSWER_THROAT_REYNOLDS
    from fiberdesign.surrogate.envelope import envelope
    from fiberdesign.surrogate.features import throat_reynolds
    from fiberdesign.surrogate.model import resolve_fast

    table = resolve_fast(None)
    env = envelope(table, "loading", "rate", {"viscosity": 0.005}, n=20)
    re = throat_reynolds(env.y_values, 0.005, table.defaults["restriction_diameter"])  # per rate row
    beyond = re > ANSWER_THROAT_REYNOLDS
    assert beyond.any() and not beyond.all()
    assert np.isnan(env.probability[beyond]).all() and np.isfinite(env.probability[~beyond]).all()
    assert env.unanswered == beyond.sum() * len(env.x_values)
    assert all(re_y <= ANSWER_THROAT_REYNOLDS * 1.2 for segment in env.boundary
               for re_y in throat_reynolds(np.array([y for _, y in segment]), 0.005, 0.00635))
    assert envelope(table, "loading", "rate", {"viscosity": 0.06}, n=20).unanswered == 0


class _Linear:
    """A stand-in model: P = 0.2 + 0.4 u_loading - 0.2 u_rate on the unit axes of two variables."""

    ranges = {"loading": (2.0, 30.0), "rate": (0.1, 2.0)}

    def probability(self, values):
        from fiberdesign.surrogate.variables import VARIABLES

        u = {k: VARIABLES[k].to_unit(*self.ranges[k], values[k]) for k in self.ranges}
        return 0.2 + 0.4 * u["loading"] - 0.2 * u["rate"]


def test_sobol_indices_of_a_linear_response_are_its_variance_shares():
    """Reference: for P = a + sum b_j u_j with independent uniform u_j, S1_j = ST_j = b_j² / sum b_k²
    (Saltelli et al. 2008, Global Sensitivity Analysis, sec. 4.1): 0.8 and 0.2 here; tolerance 0.03."""
    from fiberdesign.surrogate.sensitivity import sobol_sensitivity

    table = sobol_sensitivity(_Linear(), n=2048).table.set_index("variable")
    assert table.S1["loading"] == pytest.approx(0.8, abs=0.03) and table.ST["loading"] == pytest.approx(0.8, abs=0.03)
    assert table.S1["rate"] == pytest.approx(0.2, abs=0.03) and table.ST["rate"] == pytest.approx(0.2, abs=0.03)
    assert table.mean_effect_per_5_percent["loading"] > 0 > table.mean_effect_per_5_percent["rate"]
    assert table.sign_agrees.all()


def test_sensitivity_of_the_shipped_model_agrees_with_every_table3_sign(tmp_path, capsys):
    out = tmp_path / "sobol"
    assert main(["sensitivity", "--out", str(out), "--n", "1024", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = {r["variable"]: r for r in result["indices"]}
    # Table 3's five, and the geometry's two (beta's signs) since the geometry batch
    assert set(rows) == {"loading", "stiffness", "rate", "viscosity", "cohesion", "fiber_length",
                         "restriction_diameter"}
    assert all(r["sign_agrees"] for r in rows.values()) and (out.with_suffix(".png")).is_file()
    assert all(0 <= r["ST"] + r["ST_conf"] and r["S1"] <= r["ST"] + r["ST_conf"] + r["S1_conf"] for r in rows.values())
    assert main(["sensitivity", "--out", str(out), "--n", "1024"]) == 2  # its files are there: not replaced
    assert "--overwrite" in capsys.readouterr().err


def test_sample_dry_run_estimates_the_cost_and_runs_nothing(tmp_path, capsys):
    """The estimate (fiberdesign.cost) against the shipped campaign's own cost: the runs that ran to their
    end (none, temporary) took 2.15 h; their "passing" estimate must be within 25 % of it."""
    import pandas as pd

    from fiberdesign.cost import run_cost

    root = Path(__file__).parents[2]
    data = pd.read_csv(root / "data" / "bridging_model.dataset.csv")
    ended = data[(data.study == "campaign") & data.outcome.isin(["none", "temporary"])]
    estimate = sum(run_cost(Scene.from_toml(root / folder / "scene.toml"))[0] for folder in ended.folder)
    assert estimate == pytest.approx(ended.wall_time_s.sum(), rel=0.25)
    out = tmp_path / "new"
    assert main(["sample", str(root / "data" / "campaign" / "plan.toml"), "--out", str(out), "--dry-run", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["to_run"] == summary["scenes"] == 128 and not out.exists()
    assert 0 < summary["core_hours_passing"] < summary["core_hours_held"]


def test_the_pumped_volume_scales_the_expected_plugs_and_needs_the_exposure_form(capsys):
    """Reference: with a constant hazard per fiber, plugs are Poisson over the n fibers pumped, n proportional
    to the volume; behind the shipped model's gate G only that part compounds: P_V = G (1 - (1 - P_V0/G)^(V/V0))
    (an ungated hazard has G = 1: P_V = 1 - (1 - P_V0)^(V/V0)). The table and the model each follow that law from
    their own P_V0 and G within 1e-9 (the table's gate is float32, so its G is the model's within the table's
    measured error, and the two P_V within 3 times it); `check --pumped-volume` answers the same from the table
    and the model (1e-6, JSON rounding)."""
    import numpy as np

    from fiberdesign import InputError
    from fiberdesign.surrogate.features import checked_volume
    from fiberdesign.surrogate.model import default_model_path, load_model, resolve_fast

    table = resolve_fast(None)
    model = load_model(default_model_path())
    point = {"loading": [12.0], "rate": [0.8], "viscosity": [0.06]}
    p0 = table.probability(point)[0]
    v0 = table.pumped_volume
    cap = 1 / (1 + np.exp(-model.gate_parts(point)[1][0])) if model.gated else 1.0
    law = cap * (1 - (1 - p0 / cap) ** 3)
    table_cap, model_p0 = table.cap(point)[0], model.probability(point)[0]
    assert table_cap == pytest.approx(cap, abs=table.error["max_abs"])  # the table's gate is the model's, tabulated
    assert table.probability(point, 3 * v0)[0] == pytest.approx(table_cap * (1 - (1 - p0 / table_cap) ** 3), abs=1e-9)
    assert model.probability(point, 3 * v0)[0] == pytest.approx(cap * (1 - (1 - model_p0 / cap) ** 3), abs=1e-9)
    assert table.probability(point, 3 * v0)[0] == pytest.approx(law, abs=3 * table.error["max_abs"])
    answers = {}
    for exact in ([], ["--exact"]):
        assert main(["check", "--loading", "12g/L", "--rate", "0.8kg/s", "--viscosity", "60cP", "--pumped-volume",
                     "2L", "--json", *exact]) == 0
        answers[bool(exact)] = json.loads(capsys.readouterr().out)
    assert answers[True]["probability"] == pytest.approx(cap * (1 - (1 - p0 / cap) ** (0.002 / v0)), abs=1e-6)
    assert answers[False]["probability"] == pytest.approx(answers[True]["probability"], abs=1e-6)
    assert answers[False]["interval_95"] == pytest.approx(answers[True]["interval_95"], abs=1e-6)
    exact = answers[True]
    assert exact["pumped_volume_m3"] == pytest.approx(0.002) and any("constant hazard" in w for w in exact["warnings"])
    with pytest.raises(InputError, match="pumped volume must be the training runs' 1.083 L for a model without"):
        checked_volume(0.002, v0, exposure=False)
    assert checked_volume(v0, v0, exposure=False) is None and np.isfinite(p0)


def test_train_refuses_labels_made_by_another_outcome_rule_naming_its_fields(tmp_path, capsys):
    """A label means what the rule new runs use says (issue 21, item 7): runs labelled by another rule
    (here the campaign's 0.1 s rule against today's defaults, or the other way round) are refused, naming
    the fields; runs that record the defaults are gathered; a run that records no rule (an old export) was
    labelled by the first rule; a record made before the quiet readings existed had them off."""
    from dataclasses import replace

    from fiberdesign.outcome import FIRST_RULE, OutcomeCriteria
    from fiberdesign.surrogate.dataset import rule_differences

    base = Scene().replace(numerics__preset="balanced")
    rule = OutcomeCriteria()
    other = replace(rule, confirm_time=rule.confirm_time + 0.2, quiet_end=not rule.quiet_end)
    for i in range(3):
        run_folder(tmp_path / "a" / f"a{i}", base.replace(seed=i + 1, operation__fiber_loading=5.0 + i),
                   criteria=rule.as_dict())
    run_folder(tmp_path / "b" / "b0", base.replace(seed=9), outcome="permanent", criteria=other.as_dict())
    assert len(gather([tmp_path / "a"]).table) == 3
    assert rule_differences(None) == rule_differences(FIRST_RULE.as_dict())
    old = {name: value for name, value in rule.as_dict().items() if not name.startswith("quiet")}  # before them
    assert OutcomeCriteria.from_record(old) == replace(rule, quiet_outlet=False, quiet_end=False)
    code = main(["train", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "model")])
    err = capsys.readouterr().err
    assert code == 2 and "labels made by the outcome rule new runs use" in err and "b b0" in err
    assert f"confirm_time {other.confirm_time!r} vs {rule.confirm_time!r}" in err
    assert f"quiet_end {other.quiet_end!r} vs {rule.quiet_end!r}" in err and "\n" not in err.strip()
    assert not list(tmp_path.glob("model*"))
    kept = gather([tmp_path / "a", tmp_path / "b"], leave_out_other_rules=True)  # asked for: left out, named
    assert sorted(kept.table.run) == ["a0", "a1", "a2"] and len(kept.left_out) == 1
    assert kept.left_out[0].startswith("1 runs of b (e.g. b0) left out: labelled by another outcome rule")
    assert f"confirm_time {other.confirm_time!r} vs {rule.confirm_time!r}" in kept.left_out[0]
    with pytest.raises(InputError, match="runs labelled by the outcome rule new runs use"):
        gather([tmp_path / "b"], leave_out_other_rules=True)  # nothing left
