"""Sampling plans (ranges, samplers, fixed pumped mass, Reynolds limit) and the physics features."""

import math

import numpy as np
import pytest

from fiberdesign import InputError, Scene
from fiberdesign.surrogate.features import EXPOSURES, GEOMETRY, MODEL_FEATURES, physics_features
from fiberdesign.surrogate.training import GEOMETRY_VARIABLES
from fiberdesign.surrogate.plan import SamplingPlan
from fiberdesign.surrogate.variables import VARIABLES

RANGES = {"loading": {"low": "2 g/L", "high": "30 g/L"}, "stiffness": {"low": "0.5 MPa", "high": "50 MPa"},
          "rate": {"low": "0.1 kg/s", "high": "2 kg/s"}, "viscosity": {"low": "1 cP", "high": "200 cP"},
          "cohesion": {"low": 0, "high": 100, "scale": "linear"}}


def _plan(**plan):
    return SamplingPlan.from_dict({"plan": {"points": 64, **plan}, "variables": RANGES})


@pytest.mark.parametrize("method", ["sobol", "lhs"])
def test_design_fills_the_ranges_on_their_scales(method):
    design = _plan(method=method).design()
    assert len(design) == 64
    for name, spec in RANGES.items():
        low, high = (VARIABLES[name].to_si(spec[k]) for k in ("low", "high"))
        assert low <= design[name].min() and design[name].max() <= high
    # log scale: the geometric middle splits the points in about half; linear: the arithmetic middle
    assert abs((design.loading < math.sqrt(2 * 30)).mean() - 0.5) < 0.1
    assert abs((design.cohesion < 50).mean() - 0.5) < 0.1


def test_fixed_pumped_mass_and_distinct_seeds():
    plan = _plan(seeds_per_point=2, first_seed=10)
    runs = plan.scenes()
    assert len(runs) == 128
    base = plan.base.operation
    for _, _, scene in runs:
        op = scene.operation
        assert op.mass_flow_rate * op.injection_time == pytest.approx(base.mass_flow_rate * base.injection_time)
    seeds = [scene.seed for _, _, scene in runs]
    assert sorted(seeds) == list(range(10, 138))
    assert runs[0][2].replace(seed=0) == runs[1][2].replace(seed=0)  # replicates differ by the seed only


def test_reynolds_limit_keeps_only_admissible_points():
    plan = _plan(max_throat_reynolds=15000)
    design = plan.design()
    re = physics_features(design, plan.base).reynolds_throat
    assert len(design) == 64 and re.max() <= 15000
    assert (physics_features(_plan().design(), plan.base).reynolds_throat > 15000).any()


def test_fixed_variable_and_bad_plans_name_the_parameter():
    fixed = SamplingPlan.from_dict({"plan": {"points": 4}, "variables": {**RANGES, "rate": {"low": 1, "high": 1}}})
    assert (fixed.design().rate == 1.0).all()
    with pytest.raises(InputError, match="variables.*ranges for loading, stiffness, rate, viscosity.*missing rate"):
        SamplingPlan.from_dict({"variables": {k: v for k, v in RANGES.items() if k != "rate"}})
    with pytest.raises(InputError, match="variables.cohesion.low.*> 0 on a log scale"):
        SamplingPlan.from_dict({"variables": {**RANGES, "cohesion": {"low": 0, "high": 100}}})
    with pytest.raises(InputError, match="variables.loading.high.*>= low"):
        SamplingPlan.from_dict({"variables": {**RANGES, "loading": {"low": "30 g/L", "high": "2 g/L"}}})
    with pytest.raises(InputError, match="variable.*one of loading"):
        SamplingPlan.from_dict({"variables": {**RANGES, "colour": {"low": 1, "high": 2}}})
    with pytest.raises(InputError, match="plan.method.*sobol, lhs"):
        _plan(method="grid")
    with pytest.raises(InputError, match=r"plan.points.*an integer in \[1, 100000\]"):
        _plan(points=0)


def test_physics_features_at_table4_match_the_scene_and_the_readme():
    """Table 4 (17 g/L, 1 kg/s, 60 cP, E 3.7 MPa): the scene's eq. 8 numbers, throat Re 3342, S = 2.7."""
    scene = Scene()
    f = physics_features({"loading": [17.0]}, scene).iloc[0]
    assert f.crowding_number == pytest.approx(scene.crowding_number, rel=1e-12)
    assert f.floc_diameter_m == pytest.approx(scene.floc_diameter, rel=1e-12)
    assert f.beta == pytest.approx(scene.floc_diameter / 0.25 / 0.0254, rel=1e-12)
    assert f.reynolds_throat == pytest.approx(4 * 1.0 / (math.pi * 0.00635 * 0.06), rel=1e-12)
    assert f.elastoviscous == pytest.approx(2.7, abs=0.05)  # README, "Calibration": S = 2.7 at Table 4
    assert f.fibers_pumped == pytest.approx(scene.fiber_injection_rate * 1.0, rel=1e-12)
    # drag viscosity (reference: Schiller & Naumann 1933 at the pipe speed): Re_p = rho U d / mu = 52.6 for a
    # 1.6 mm sphere at 1 kg/s in a 1 in pipe, 60 cP; mu_d = mu (1 + 0.15 Re_p^0.687) = 3.3 mu (tolerance 1e-12)
    re_p = f.reynolds_pipe * 1.6e-3 / 0.0254
    assert re_p == pytest.approx(52.6, abs=0.05)
    assert f.drag_viscosity == pytest.approx(0.06 * (1 + 0.15 * re_p**0.687), rel=1e-12)
    assert math.exp(f.log_drag_viscosity) == pytest.approx(f.drag_viscosity, rel=1e-12)
    calibrated = physics_features({"loading": [17.0]}, scene.replace(fiber__stiffness_calibration=10.0))
    assert calibrated.elastoviscous[0] == pytest.approx(10 * f.elastoviscous)


def test_model_features_move_the_way_table3_says():
    """Each model feature, as each design variable grows, moves with the sign it is constrained to: the Table 3
    variables in every set, the geometry (fiber length, restriction diameter; beta's signs) in the sets made
    for it (``+geometry``)."""
    scene = Scene().replace(fiber__cohesion=50.0)
    base = {"loading": 10.0, "stiffness": 5e6, "rate": 0.5, "viscosity": 0.02, "cohesion": 50.0,
            "fiber_length": 0.012, "restriction_diameter": 0.008}
    at = physics_features({k: [v] for k, v in base.items()}, scene).iloc[0]
    checked = 0
    for name, var in VARIABLES.items():
        if var.sign == 0:
            continue
        moved = physics_features({k: [v * 1.5 if k == name else v] for k, v in base.items()}, scene).iloc[0]
        for set_name, feature_set in MODEL_FEATURES.items():
            if name in GEOMETRY_VARIABLES and GEOMETRY not in set_name:
                continue
            for feature, sign in feature_set.items():
                sign = 1 if feature in EXPOSURES else sign  # the exposure enters with weight +1, not a fitted slope
                change = np.sign(moved[feature] - at[feature])
                assert change in (0, sign * var.sign), (name, set_name, feature)
                checked += change != 0
    assert checked > 50


def test_the_geometry_groups_and_the_fiber_volume_pumped():
    """ln(L/D_t), ln(L/d), ln(D_t/d) and the fibers' volume pumped, phi V (reference: their definitions, features.py;
    tolerance 1e-12): 15 mm over 0.25 in is 2.362; at 15 g/L of 1400 kg/m³ fibers in 1.083 L, 11.6 cm³."""
    scene = Scene()
    f = physics_features({"loading": [15.0], "fiber_length": [0.015], "restriction_diameter": [0.00635]},
                         scene).iloc[0]
    assert math.exp(f.log_length_ratio) == pytest.approx(0.015 / 0.00635, rel=1e-12)
    assert math.exp(f.log_hole_ratio) == pytest.approx(0.00635 / scene.fiber.diameter, rel=1e-12)
    assert math.exp(f.log_aspect_ratio) == pytest.approx(0.015 / scene.fiber.diameter, rel=1e-12)
    volume = scene.operation.injection_time * scene.operation.mass_flow_rate / scene.fluid.density
    assert math.exp(f.log_fiber_volume_pumped) == pytest.approx(15.0 / scene.fiber.density * volume, rel=1e-12)
    # at one fiber length the fiber volume and the fiber count differ by the fiber's volume alone
    longer = physics_features({"loading": [15.0], "fiber_length": [0.02]}, scene).iloc[0]
    assert longer.log_fiber_volume_pumped == pytest.approx(f.log_fiber_volume_pumped, rel=1e-12)
    assert longer.log_fibers_pumped < f.log_fibers_pumped


def test_unit_scale_round_trips_on_each_variables_axis():
    """Variable.to_unit inverts from_unit: log-spaced for the loading (2-30 g/L: 7.746 g/L, the geometric
    mean, is halfway), linear for the cohesion (0-100 J/m²: 25 is a quarter); beyond the range it leaves 0-1."""
    u = np.array([0.0, 0.25, 0.5, 1.0])
    for name, (low, high) in {"loading": (2.0, 30.0), "cohesion": (0.0, 100.0)}.items():
        var = VARIABLES[name]
        assert var.to_unit(low, high, var.from_unit(low, high, u)) == pytest.approx(u)
    assert VARIABLES["loading"].to_unit(2.0, 30.0, math.sqrt(60.0)) == pytest.approx(0.5)
    assert VARIABLES["cohesion"].to_unit(0.0, 100.0, 25.0) == pytest.approx(0.25)
    assert VARIABLES["loading"].to_unit(2.0, 30.0, 60.0) > 1 and VARIABLES["cohesion"].to_unit(0.0, 100.0, -5) < 0


def test_runs_named_by_a_preset_share_the_base_scene_of_runs_with_its_values():
    from fiberdesign import Scene
    from fiberdesign.scene import PRESETS
    from fiberdesign.surrogate.dataset import base_scene

    custom = Scene().replace(**{f"numerics__{k}": v for k, v in PRESETS["balanced"].items()})
    named = Scene().replace(numerics=Scene().numerics.with_preset("balanced"))
    assert named.numerics.preset == "balanced" and custom.numerics.preset == "custom"
    assert base_scene(named) == base_scene(custom)
    assert base_scene(named) != base_scene(Scene().replace(numerics=Scene().numerics.with_preset("fast")))


def test_campaign_runs_use_the_campaign_preset_unless_the_plan_names_another():
    from fiberdesign import InputError, Scene
    from fiberdesign.scene import PRESETS
    from fiberdesign.surrogate.plan import CAMPAIGN_PRESET

    assert _plan().base.numerics.preset == CAMPAIGN_PRESET
    for knob, value in PRESETS[CAMPAIGN_PRESET].items():
        assert getattr(_plan().base.numerics, knob) == value
    assert _plan(preset="accurate").base.numerics.timestep_safety == PRESETS["accurate"]["timestep_safety"]
    assert _plan(preset="custom").base.numerics == Scene().numerics  # the base scene's numerics as written
    with pytest.raises(InputError, match="plan.preset.*one of custom, accurate, balanced, fast"):
        _plan(preset="quick")


def test_feature_bounds_span_the_design_boxs_corners_beyond_the_runs_own_features():
    """training.feature_bounds: two runs at (0.5 kg/s, 300 cP) and (2 kg/s, 12 cP) span a box whose corner
    (2 kg/s, 300 cP) has a larger drag viscosity than either run (reference: features.drag_viscosity there,
    tolerance 1e-12), and ln loading's bounds are the runs' own."""
    import pandas as pd

    from fiberdesign.surrogate.features import drag_viscosity, physics_features
    from fiberdesign.surrogate.training import feature_bounds

    scene = Scene()
    table = pd.DataFrame({"loading": [7.5, 30.0], "rate": [0.5, 2.0], "viscosity": [0.3, 0.012]})
    runs = physics_features({k: table[k].to_numpy() for k in table}, scene)
    bounds = feature_bounds(table, scene)
    corner = math.log(float(drag_viscosity(2.0, 0.3, scene)))
    assert bounds["log_drag_viscosity"][1] == pytest.approx(corner, rel=1e-12)
    assert corner > runs.log_drag_viscosity.max() + 0.3
    assert bounds["log_loading"] == pytest.approx((math.log(7.5), math.log(30.0)), rel=1e-12)
