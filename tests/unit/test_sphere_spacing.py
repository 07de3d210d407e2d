"""A fiber's chain keeps its sphere spacing as its length changes (Fiber.sphere_spacing; issue 25): a plan over
the fiber length sets it, the run folders' names of every other scene stay as they were, and runs of other
lengths share the base scene of the campaign they are trained beside."""

import pytest

from fiberdesign import InputError, Scene
from fiberdesign.batch import scene_key
from fiberdesign.scene import spheres_at_spacing
from fiberdesign.surrogate.dataset import base_scene, physics_differences
from fiberdesign.surrogate.plan import SamplingPlan

SPACING = (0.015 - 0.0016) / 9  # the Table 4 fiber's: ten 1.6 mm spheres over 15 mm


@pytest.mark.parametrize("length, spheres", [(0.015, 10), (0.006, 4), (0.0068, 4), (0.02, 13), (0.0017, 2)])
def test_spheres_at_a_spacing_round_the_bonds_to_the_nearest_whole(length, spheres):
    assert spheres_at_spacing(length, 0.0016, SPACING) == spheres
    fiber = Scene().replace(fiber__sphere_spacing=SPACING, fiber__length=length).fiber
    assert fiber.spheres == spheres
    assert abs(fiber.bond_length - SPACING) <= SPACING / (2 * (spheres - 1)) + 1e-15 or spheres == 2


def test_a_spacing_survives_the_toml_and_a_negative_one_is_refused(tmp_path):
    scene = Scene().replace(fiber__sphere_spacing="1.5 mm", fiber__length="6 mm")
    scene.to_toml(tmp_path / "s.toml")
    again = Scene.from_toml(tmp_path / "s.toml")
    assert again == scene and again.fiber.spheres == 4 and again.fiber.sphere_spacing == pytest.approx(1.5e-3)
    with pytest.raises(InputError, match="Fiber.sphere_spacing"):
        Scene().replace(fiber__sphere_spacing=-1e-3)


def test_the_run_names_of_scenes_without_a_spacing_are_unchanged():
    # the default scene's key, as it was before the field existed (every shipped run folder is named so)
    assert scene_key(Scene()) == "643ac1ec874b"
    assert scene_key(Scene().replace(fiber__sphere_spacing=SPACING)) != scene_key(Scene())


def test_a_plan_over_the_fiber_length_keeps_the_chain_spacing_and_its_runs_share_the_base(tmp_path):
    base = Scene().replace(fiber__stiffness_calibration=59.5)
    base.to_toml(tmp_path / "base.toml")
    variables = {"loading": {"low": "10 g/L", "high": "20 g/L"}, "stiffness": {"low": "3 MPa", "high": "4 MPa"},
                 "rate": {"low": "1 kg/s", "high": "1 kg/s"}, "viscosity": {"low": "60 cP", "high": "60 cP"},
                 "fiber_length": {"low": "6 mm", "high": "20 mm"}}
    plan = SamplingPlan.from_dict({"plan": {"base": "base.toml", "points": 16}, "variables": variables},
                                  root=tmp_path)
    scenes = [scene for _, _, scene in plan.scenes()]
    assert [s.fiber.sphere_spacing for s in scenes] == pytest.approx([SPACING] * len(scenes))
    assert min(s.fiber.spheres for s in scenes) <= 5 and max(s.fiber.spheres for s in scenes) >= 12
    for scene in scenes:  # each is the base apart from its design values: trained beside the base's runs
        assert physics_differences(scene, base) == []
        assert base_scene(scene)["fiber"]["spheres"] == 10
    # a fiber of another length with the base's ten spheres is another chain: not the base's physics
    assert "fiber.spheres" in " ".join(physics_differences(base.replace(fiber__length=0.006), base))
    fixed = {**variables, "fiber_length": {"low": "15 mm", "high": "15 mm"}}
    assert SamplingPlan.from_dict({"plan": {"base": "base.toml", "points": 4}, "variables": {
        k: v for k, v in fixed.items() if k != "fiber_length"}}, root=tmp_path).base.fiber.sphere_spacing == 0
